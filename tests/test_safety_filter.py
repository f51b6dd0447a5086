"""Tests of robust_oco_cert.safety_filter: feasibility by construction (property test), the
saturation corollary, minimality against the cvxpy LP, when the two forms coincide, l2."""

from __future__ import annotations

import math

import hypothesis.extra.numpy as hnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robust_oco_cert import InputError, max_beta
from robust_oco_cert.examples import lai_seiler
from robust_oco_cert.learners import RLSController
from robust_oco_cert.oco import OCOController
from robust_oco_cert.safety_filter import SafetyFilter
from robust_oco_cert.simulate import simulate

#: Feasibility of a filtered row: rounding in the l1 projection, relative to beta.
FEAS_RTOL = 1e-12
#: The applied coefficients reproduce the filtered command up to rounding.
COMMAND_RTOL = 1e-12
#: Optimal value of the filter problem, ours vs Clarabel's (LP, tight tolerances).
OBJECTIVE_TOL = 1e-9

PROFILE = settings(max_examples=150, derandomize=True, deadline=None,
                   suppress_health_check=[HealthCheck.too_slow])


@st.composite
def proposals(draw):
    nu = draw(st.integers(1, 4))
    H = draw(st.integers(1, 5))
    nx = draw(st.integers(1, 3))
    nw = nx * H
    elems = st.floats(-50, 50, allow_nan=False, allow_infinity=False)
    M = draw(hnp.arrays(float, (nu, nw), elements=elems))
    W = draw(hnp.arrays(float, (nw,), elements=elems))
    beta = draw(st.sampled_from([0.0, 1e-3, 0.3, 1.0, 7.5]))
    return M, W, beta, H


@PROFILE
@given(proposals(), st.sampled_from(["explicit", "saturation"]))
def test_filtered_gains_are_always_safe_and_give_the_saturated_command(case, form):
    M, W, beta, H = case
    f = SafetyFilter(beta, H, form=form)
    s = f.filter(M, W)
    assert np.all(np.abs(s.gains).sum(axis=1) <= beta * (1 + FEAS_RTOL))
    r = beta * np.abs(W).max()
    np.testing.assert_array_equal(s.command, np.clip(M @ W, -r, r))  # the saturation
    scale = max(1.0, np.abs(M).sum() * np.abs(W).max())
    np.testing.assert_allclose(s.gains @ W, s.command, rtol=0, atol=COMMAND_RTOL * scale)
    if form == "explicit" and np.all(np.abs(M).sum(axis=1) <= beta):
        np.testing.assert_array_equal(s.gains, M)  # a safe proposal is not touched
        assert not s.active


@pytest.mark.parametrize("seed", range(12))
def test_minimal_change_against_cvxpy(seed):
    rng = np.random.default_rng(seed)
    nu, nw = rng.integers(1, 4), rng.integers(1, 9)
    M = rng.standard_normal((nu, nw)) * rng.choice([0.3, 3.0])
    W = rng.standard_normal(nw)
    beta = float(rng.choice([0.2, 1.0, 2.0]))
    ours = SafetyFilter(beta, 1, form="explicit").filter(M, W)
    ref = SafetyFilter(beta, 1, form="cvxpy").filter(M, W)
    assert np.all(np.abs(ref.gains).sum(axis=1) <= beta * (1 + 1e-7))
    scale = max(1.0, np.abs(M @ W).max())
    assert ours.change == pytest.approx(ref.change, abs=OBJECTIVE_TOL * scale)
    # optimal value in closed form: max_i max(0, |u_hat_i| - beta ||W||_inf)
    r = beta * np.abs(W).max()
    assert ours.change == pytest.approx(max(0.0, np.abs(M @ W).max() - r), abs=1e-12 * scale)


def test_forms_coincide_for_one_coefficient_and_differ_otherwise():
    f_e, f_s = SafetyFilter(1.5, 1), SafetyFilter(1.5, 1, form="saturation")
    for m, w in [(4.0, 2.0), (-3.0, 0.5), (0.7, -1.0), (-9.0, -3.0)]:
        a, b = f_e.filter([[m]], [w]), f_s.filter([[m]], [w])
        assert a.gains[0, 0] == b.gains[0, 0] == max(-1.5, min(1.5, m))
        assert a.command[0] == b.command[0]
    # nx H = 2: same command (the unique minimiser), different coefficients
    M, W = np.array([[0.5, 0.25]]), np.array([1.0, 2.0])
    a, b = SafetyFilter(1.0, 2).filter(M, W), SafetyFilter(1.0, 2, form="saturation").filter(M, W)
    assert a.command[0] == b.command[0] == 1.0
    np.testing.assert_array_equal(a.gains, M)  # safe: kept
    np.testing.assert_array_equal(b.gains, [[0.0, 0.5]])  # single tap on the largest estimate
    # w_hat = 0: any coefficients give the command 0; the forms then differ even for nx H = 1
    assert f_e.filter([[4.0]], [0.0]).gains[0, 0] == 1.5
    assert f_s.filter([[4.0]], [0.0]).gains[0, 0] == 0.0


def test_l2_filter_keeps_the_spectral_ball_and_limits_radially():
    rng = np.random.default_rng(2)
    f = SafetyFilter(0.5, 2, norm="l2")
    for _ in range(30):
        M, W = rng.standard_normal((3, 4)) * 2, rng.standard_normal(4)
        s = f.filter(M, W)
        assert np.linalg.norm(s.gains, 2) <= 0.5 * (1 + 1e-12)
        rho, uh = 0.5 * np.linalg.norm(W), M @ W
        expect = uh * min(1.0, rho / np.linalg.norm(uh))
        np.testing.assert_allclose(s.command, expect, rtol=1e-12)
        np.testing.assert_allclose(s.gains @ W, s.command, rtol=1e-12, atol=1e-12)
    with pytest.raises(InputError, match="l-inf filter only"):
        SafetyFilter(0.5, 2, norm="l2", form="cvxpy")


def test_from_certificate_both_norms():

    from robust_oco_cert import build_lft, certify

    lft = build_lft((0.9, 0.1), 0.15)
    f = SafetyFilter.from_certificate(certify(lft, delta=7.33, beta=0.05), H=3)
    assert (f.beta, f.H, f.norm) == (0.05, 3, "linf")
    l2 = max_beta(lft, 5.3, norm="l2", H=4, rtol=1e-2)
    g = SafetyFilter.from_certificate(l2, H=4)
    assert (g.H, g.norm) == (4, "l2") and g.beta == pytest.approx(l2.beta / 2, rel=1e-15)
    with pytest.raises(InputError, match="pass H"):
        SafetyFilter.from_certificate(l2)
    with pytest.raises(InputError, match="H is required"):
        SafetyFilter.from_certificate(certify(lft, delta=7.33, beta=0.05))


@pytest.mark.parametrize("form", ["explicit", "saturation"])
def test_every_applied_gain_in_a_run_is_safe(form):
    ex = lai_seiler(realization="scaled")
    rls = RLSController(ex.plant, ex.K, H=3, forgetting=0.99)
    tr = simulate(SafetyFilter(0.3, 3, form=form).wrap(rls), uncertainty=ex.Delta, T=300)
    assert not tr.diverged and tr.projection_steps > 0
    assert np.abs(tr.gains).sum(axis=2).max() <= 0.3 * (1 + FEAS_RTOL)
    assert math.isclose(tr.beta, 0.3)


def test_filter_input_errors():
    with pytest.raises(InputError, match="form"):
        SafetyFilter(1.0, 1, form="clip")
    with pytest.raises(InputError, match="beta"):
        SafetyFilter(-1.0, 1)
    from robust_oco_cert import DimensionError

    with pytest.raises(DimensionError, match="M must have shape"):
        SafetyFilter(1.0, 2).filter(np.ones((1, 3)), np.ones(3))


# ---------------------------------------------------------------------------------------------
# the certificate must be for the wrapped controller's plant


def test_a_certificate_for_another_plant_is_refused_at_wrap():
    from robust_oco_cert import certify_margin

    ex = lai_seiler("output")
    rep = certify_margin(ex.plant, ex.K, uncertainty=ex.Delta)
    A = np.array([[0.6, 0.2, 0.0], [0.0, 0.5, 0.3], [0.1, 0.0, 0.4]])
    B = 0.3 * np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]])
    other = RLSController((A, B), np.zeros((2, 3)), H=3)
    for cert in (rep.certificate, rep):  # the certificate, and a report that holds one
        with pytest.raises(InputError, match="cert does not hold for this plant"):
            SafetyFilter.from_certificate(cert, H=3).wrap(other)
    with pytest.raises(InputError, match="uncertainty must be nu x nu = 2 x 2"):
        SafetyFilter.from_certificate(rep.known_delta, H=3).wrap(other)
    # the plant it was computed for is accepted, and a copy with another form keeps the check
    own = RLSController(ex.plant, ex.K, H=3)
    f = SafetyFilter.from_certificate(rep.certificate, H=3)
    assert f.wrap(own).beta == rep.beta
    assert f.replace(form="saturation").certificate is rep.certificate
    assert f.replace(beta=1.0).certificate is None  # another beta: no longer the certificate's


def test_a_certificate_whose_claim_fails_for_the_plant_is_refused():
    from robust_oco_cert import certify_margin

    # same sizes, different plant: the claim (delta, beta) is checked for the controller's P11
    a = certify_margin((0.9, 0.1), 0.15, delta=1.0)
    assert a.certified
    other = RLSController((0.99, 0.1), 0.15, H=2)  # closer to instability: smaller margin
    bad = certify_margin((0.99, 0.1), 0.15, delta=1.0)
    assert bad.beta < a.beta
    with pytest.raises(InputError, match="recomputed from your P11"):
        SafetyFilter.from_certificate(a.certificate, H=2).wrap(other)


def test_non_finite_proposals_and_windows_are_refused():
    f = SafetyFilter(0.5, H=2)
    with pytest.raises(InputError, match="M \\(the proposed coefficients\\) has a NaN"):
        f.filter(np.array([[np.nan, 1.0]]), np.array([1.0, 1.0]))
    with pytest.raises(InputError, match="W \\(the window\\) has a NaN or infinite"):
        f.filter(np.array([[0.1, 0.1]]), np.array([np.inf, 1.0]))


def test_a_weighted_certificate_is_checked_with_its_weight():
    """A weighted certificate holds for weighted_P11(lft, W): its weight is needed to check it
    against the controller's plant (with sizes only, a flipped weighted flag licensed any plant
    of the same sizes)."""
    import dataclasses

    from robust_oco_cert import certify_margin

    ex = lai_seiler()
    W = ([[0.5]], [[1.0]], [[0.5]], [[2.0]])
    r = max_beta(ex.lft(), 1.0, weight=W)
    assert r.certified and r.certificate.weighted
    with pytest.raises(InputError, match="pass its weight="):
        SafetyFilter.from_certificate(r, H=2)
    f = SafetyFilter.from_certificate(r, H=2, weight=W)
    assert f.wrap(RLSController(ex.plant, ex.K, H=2)).beta == r.beta
    A = np.array([[0.6, 0.2, 0.0], [0.0, 0.5, 0.3], [0.1, 0.0, 0.4]])
    B = 0.3 * np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]])
    with pytest.raises(InputError, match="weight must be nu x nu = 2 x 2"):
        f.wrap(RLSController((A, B), np.zeros((2, 3)), H=2))  # another plant: refused
    with pytest.raises(InputError, match="cert does not hold for this plant"):
        f.wrap(RLSController((0.99, 0.1), 0.05, H=2))
    # a certificate of a benign plant with its flag flipped: checked, and refused
    benign = certify_margin((0.5, 0.1), 0.0, delta=0.1).certificate
    flipped = dataclasses.replace(benign, weighted=True)
    g = SafetyFilter.from_certificate(flipped, H=1, weight=([[0.0]], [[0.0]], [[0.0]], [[1.0]]))
    with pytest.raises(InputError, match="cert does not hold for this plant"):
        g.wrap(RLSController((0.9, 0.1), 0.15, H=1))


def test_only_results_that_can_be_checked_license_a_filter():
    from types import SimpleNamespace as NS

    with pytest.raises(InputError, match="For a bound you vouch for yourself, pass beta directly"):
        SafetyFilter.from_certificate(NS(certified=True, beta=1e9, norm="linf"), H=1)


def test_oco_from_certificate_checks_the_certificate_against_its_plant():
    from robust_oco_cert import certify_margin

    ex, sc = lai_seiler("output"), lai_seiler("scaled")
    rep = certify_margin(ex.plant, ex.K, uncertainty=ex.Delta)
    kw = {"H": 1, "eta": 1e-3, "Q": 1.0, "R": 0.1}
    assert OCOController.from_certificate(rep.certificate, ex.plant, ex.K, **kw).beta == rep.beta
    with pytest.raises(InputError, match="cert does not hold for this plant"):
        OCOController.from_certificate(rep.certificate, (0.99, 0.1), 0.05, **kw)
    with pytest.raises(InputError, match="does not hold for this loop with its uncertainty"):
        OCOController.from_certificate(rep.known_delta, sc.plant, sc.K, **kw)


@pytest.mark.parametrize("norm", ["linf", "l2"])
@pytest.mark.parametrize("form", ["explicit", "saturation"])
def test_a_runaway_proposal_whose_command_overflows_is_saturated(norm, form):
    """Finite coefficients whose product M W overflows are what a filter must stop: the command
    is saturated (on a scale that does not overflow) with the true signs, within the limit."""
    rng = np.random.default_rng(3)
    f = SafetyFilter(0.7, 2, norm=norm, form=form)
    for _ in range(20):
        M, W = rng.standard_normal((2, 2)) * 1e256, rng.standard_normal(2) * 1e100
        with np.errstate(over="ignore", invalid="ignore"):
            st = f.filter(M, W)
        r, true_dir = f.limit(W), np.ldexp(M, -900) @ W  # M W / 2^900, exactly signed
        assert np.all(np.isfinite(st.command)) and np.all(np.isfinite(st.gains))
        if norm == "linf":
            assert np.array_equal(st.command, np.sign(true_dir) * r)
            assert np.abs(st.gains).sum(axis=1).max() <= 0.7 * (1 + 1e-12)
        else:
            assert np.linalg.norm(st.command) == pytest.approx(r, rel=1e-12)
            assert np.allclose(st.command / r, true_dir / np.linalg.norm(true_dir), rtol=1e-9)
            assert np.linalg.norm(st.gains, 2) <= 0.7 * (1 + 1e-12)
        np.testing.assert_allclose(st.gains @ W, st.command, rtol=1e-9)


def test_an_overflow_that_scaling_cannot_avoid_is_refused():
    with np.errstate(over="ignore"), pytest.raises(InputError, match="overflows even scaled"):
        SafetyFilter(0.5, H=1).filter(np.array([[1e300, 1e300]]), np.array([1.7e308, 1.7e308]))
    with np.errstate(over="ignore"), pytest.raises(InputError, match="M W overflows"):
        SafetyFilter(0.5, H=1, form="cvxpy").filter(np.array([[1e300, 1e300]]),
                                                     np.array([1e300, 1e300]))


def test_known_delta_and_boundary_licences_hold_for_their_own_loop_only():
    """A known-Delta result or a stability boundary licenses the loop it was computed for: a
    learner on another plant of the same sizes, or gains of another FIR length, are refused
    (each of these let an admissible gain sequence destabilise the filtered loop)."""
    from robust_oco_cert import build_lft, known_delta_beta, stability_boundary

    ex, sc = lai_seiler("output"), lai_seiler("scaled")
    kd = known_delta_beta(build_lft(ex.plant, ex.K), ex.Delta)
    f = SafetyFilter.from_certificate(kd, H=1)
    f.wrap(RLSController(ex.plant, ex.K, H=1))  # its own plant
    with pytest.raises(InputError, match="does not hold for this loop with its uncertainty"):
        f.wrap(RLSController(sc.plant, sc.K, H=1))  # same sizes, boundary 0.5528 < kd.beta
    sb = stability_boundary(ex.plant, ex.K, ex.Delta, lift=1, n_constant=0, T=10)
    SafetyFilter.from_certificate(sb, H=1).wrap(RLSController(ex.plant, ex.K, H=1))
    with pytest.raises(InputError, match="FIR length H = 1; it does not license H = 2"):
        SafetyFilter.from_certificate(sb, H=2)
    with pytest.raises(InputError, match="does not hold for this loop with its uncertainty"):
        SafetyFilter.from_certificate(sb, H=1).wrap(RLSController(sc.plant, sc.K, H=1))


def test_a_certificate_that_does_not_verify_is_refused_at_once():
    import dataclasses

    from robust_oco_cert import certify_margin

    ex = lai_seiler("output")
    cert = certify_margin(ex.plant, ex.K, uncertainty=ex.Delta).certificate
    with pytest.raises(InputError, match="the certificate does not verify"):
        SafetyFilter.from_certificate(dataclasses.replace(cert, beta=5.0), H=1)


def test_the_cvxpy_form_applies_gains_within_beta():
    """Clarabel meets the row-sum constraint only to its tolerance (1.0021 beta was found on
    large proposals): the rows above beta are projected onto the l1 ball."""
    rng = np.random.default_rng(7)
    f = SafetyFilter(0.052996, 4, form="cvxpy")
    for _ in range(10):
        M = rng.standard_normal((2, 4)) * 1e9 * 0.053
        W = rng.standard_normal(4)
        assert np.abs(f.filter(M, W).gains).sum(axis=1).max() <= 0.052996


def test_l2_filter_on_windows_whose_squares_overflow_or_underflow():
    f = SafetyFilter(6.775, 2, norm="l2")
    W = np.array([1e155, 1e155])  # W @ W overflows; the command M W does not
    st = f.filter(np.array([[100.0, 100.0]]), W)
    assert np.all(np.isfinite(st.gains)) and np.linalg.norm(st.gains, 2) <= 6.775 * (1 + 1e-15)
    assert abs(st.command[0]) <= f.limit(W) * (1 + 1e-15)
    tiny = np.array([1e-170, 0.0])  # its square underflows to 0
    assert f.saturate(np.array([1e-165]), tiny)[0] <= f.limit(tiny)
