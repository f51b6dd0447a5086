"""Tests of robust_oco_cert.certify: certificates (Theorems 1-3), largest beta, known Delta.

Certificates are checked to be *safe*: the certified beta is never above the value computed from
an independent long-horizon truth of ``N`` (``test_dscales.truth_N``, impulse response of
``P11`` summed to ``rho^n < 1e-18``; ``test_dscales.beta_star``, bisection written afresh), and
the certificate's claim holds for the true ``N``. Reference values and their sources:

``PAPER_T_NORM``
    ``||T_{w_hat <- u_oco}||`` for the paper's example (Section V, ``output`` realization) from a
    hand-written simulation of the loop with the true plant ``G F`` (:func:`simulate_T`).
``static Delta``
    For ``x+ = a x + b (1 + c) p``, ``p = -k x + u_oco`` and the one-step estimator,
    ``w_hat_t = b c u_{t-1}`` and ``u = (1 - a z^-1) / (1 - lam z^-1) u_oco`` with
    ``lam = a - k b (1 + c)``, so ``||T|| = |b c| (1 + |k b (1 + c)| / (1 - |lam|))``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from fractions import Fraction

import cvxpy
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.signal import tf2ss
from test_dscales import (
    PAPER_DELTA,
    SETTINGS,
    beta_star,
    random_interconnection,
    scaled_norm_by_definition,
    truth_N,
)

from robust_oco_cert import (
    DimensionError,
    InputError,
    NotStabilizingError,
    SolverError,
    UnstableSystemError,
    build_lft,
    certify,
    certify_margin,
    known_delta_beta,
    lai_seiler,
    linf_induced_norm,
    markov,
    max_beta,
    small_gain,
)
from robust_oco_cert.certificate import CERTIFIED, NOT_CERTIFIED, Certificate
from robust_oco_cert.dscales import DEFAULT_STRICTNESS, DSCALE_METHODS, block_sums
from robust_oco_cert.exceptions import CertificateFormatError, HorizonError
from robust_oco_cert.fir import fir_induced_norm, fir_worst_case_input
from robust_oco_cert.search import BETA_CAP

#: Slack for comparing quantities computed along different floating-point paths.
FP_RTOL = 1e-12
#: Simulation horizon for the known-Delta truth (true loop rho = 0.9587: 0.9587^2000 ~ 1e-37).
SIM_STEPS = 2000


def simulate_T(A, B, K, Delta, n=SIM_STEPS) -> np.ndarray:
    """``sum_t |w_hat_t|`` for a unit impulse in each ``u_oco`` channel: entrywise ``||T||_1``.

    The loop written out: ``u = -K x + u_oco``, ``p = u`` (``d = 0``), ``q = Delta p``,
    ``x+ = A x + B (p + q)``, ``w_hat_t = x_t - A x_{t-1} - B u_{t-1}`` (eq. what).
    ``Delta = (Ad, Bd, Cd, Dd)``.
    """
    A, B, K = (np.atleast_2d(np.asarray(M, float)) for M in (A, B, K))
    Ad, Bd, Cd, Dd = (np.atleast_2d(np.asarray(M, float)) for M in Delta)
    nx, nu = B.shape
    out = np.zeros((nx, nu))
    for j in range(nu):
        x, xd = np.zeros(nx), np.zeros(Ad.shape[0])
        x_prev, u_prev = np.zeros(nx), np.zeros(nu)
        for t in range(n):
            w_hat = x - A @ x_prev - B @ u_prev
            out[:, j] += np.abs(w_hat)
            u = -K @ x + (np.eye(nu)[j] if t == 0 else 0.0)
            q = Cd @ xd + Dd @ u if Ad.size else Dd @ u
            if Ad.size:
                xd = Ad @ xd + Bd @ u
            x_prev, u_prev = x, u
            x = A @ x + B @ (u + q)
    return out


def _paper():
    ex = lai_seiler()
    return ex, ex.lft()


def _paper_delta_tuple(ex):
    Af, Bf, Cf, Df = tf2ss((0.1185, 0.1145), (1.0, -1.672, 0.9048))  # F(z), Section V
    return Af, Bf, Cf, Df - 1.0  # Delta = F - 1


# ---------------------------------------------------------------------------------------------
# soundness against an independent truth


@settings(SETTINGS, max_examples=15)
@given(seed=st.integers(0, 2**32 - 1), nx=st.integers(2, 4), nu=st.integers(2, 3),
       frac=st.floats(0.05, 0.95))
def test_certified_beta_never_exceeds_the_long_horizon_truth(seed, nx, nu, frac):
    lft = random_interconnection(seed, nx, nu)
    assume(lft is not None)
    Nt = truth_N(lft)
    delta = frac / Nt[:nu, :nu].sum(axis=1).max()
    truth = beta_star(Nt, nu, delta)  # strict "< 1", true N: the real sup of this certificate
    truth_eps = beta_star(Nt, nu, delta, DEFAULT_STRICTNESS)
    res = max_beta(lft, delta)
    assert res.status == CERTIFIED
    assert res.beta <= truth * (1 + FP_RTOL)
    assert res.beta <= res.beta_upper * (1 + FP_RTOL)
    assert res.beta_upper >= truth * (1 - FP_RTOL)  # the bracket contains the strict sup
    assert res.beta == pytest.approx(truth_eps, rel=1e-6)
    # the claim holds for the true N at the certificate's own scale
    s = res.d_scales[0] / res.d_scales[1]
    rows = Nt @ np.r_[np.full(nu, delta * s), np.full(nu, res.beta)] / np.r_[
        np.full(nu, s), np.ones(nx)]
    assert rows.max() < 1
    assert res.certificate.verify()


def test_paper_certificate_holds_for_the_true_impulse_response():
    ex, lft = _paper()
    res = max_beta(lft, PAPER_DELTA)
    h = markov(lft.P11, 400)  # rho(A - BK) = 0.885: 0.885^400 ~ 1e-21
    s = res.d_scales[0] / res.d_scales[1]
    assert scaled_norm_by_definition(h, 1, PAPER_DELTA, res.beta, s) < 1
    assert scaled_norm_by_definition(h, 1, PAPER_DELTA, res.beta_upper * 1.001, s) > 1
    # the top of the bracket is above the strict sup of the closed form (the Perron closed form of
    # Theorem 2)
    from test_dscales import PAPER_BETA

    assert res.beta < PAPER_BETA <= res.beta_upper
    # a verifiable certificate exists just below that sup (above 1 - strictness): the top of the
    # bracket must not be below it
    near = certify(lft, PAPER_DELTA, PAPER_BETA * (1 - 1e-9))
    assert near.certified and near.verify() and near.beta <= res.beta_upper


# ---------------------------------------------------------------------------------------------
# structure of N via the LFT (the LFT of paper Section III-A)


@settings(SETTINGS, max_examples=15)
@given(seed=st.integers(0, 2**32 - 1), nx=st.integers(1, 4), nu=st.integers(1, 3))
def test_N_structure_of_the_one_step_estimator(seed, nx, nu):
    lft = random_interconnection(seed, nx, nu)
    assume(lft is not None)
    nb = linf_induced_norm(lft.P11)
    R2, C1, C2 = lft.R2, lft.C1, lft.C2
    # w_hat <- u_oco is identically zero, structurally: both bounds exactly 0, no margin
    assert np.all(nb.entrywise_lower[np.ix_(R2, C2)] == 0)
    assert np.all(nb.entrywise_upper[np.ix_(R2, C2)] == 0)
    assert np.all(nb.fp_margin[np.ix_(R2, C2)] == 0)
    # w_hat <- q = B z^-1: N = |B| entrywise
    np.testing.assert_allclose(nb.entrywise_upper[np.ix_(R2, C1)], np.abs(lft.B),
                               rtol=1e-9, atol=1e-9 * nb.upper)
    assert np.all(nb.entrywise_lower[np.ix_(R2, C1)] <= np.abs(lft.B))
    # p <- u_oco has the identity feedthrough: diagonal >= 1
    assert np.all(np.diag(nb.entrywise_upper[np.ix_(lft.R1, C2)]) >= 1)


# ---------------------------------------------------------------------------------------------
# Theorems 1 and 2 at fixed (delta, beta)


def test_small_gain_theorem1_boundary():
    ex, lft = _paper()
    nb = linf_induced_norm(lft.P11)
    g = nb.upper  # ||P11|| = 1.2608695... (= 1 + 0.015/0.115 + 0.1 -> row p: a + b)
    assert g == pytest.approx(1 + 2 * 0.015 / 0.115, rel=1e-9)
    ok = small_gain(lft, 0.5 / g, 0.99 / g, norm_bound=nb)
    assert ok.certified and ok.theorem == "theorem1" and ok.verify()
    bad = small_gain(lft, 0.5 / g, 1.01 / g, norm_bound=nb)
    assert not bad.certified and "is not < 1" in bad.reason
    assert not bad.verify() and "claims nothing" in bad.verify().reason
    assert not small_gain(lft, 0.5 / g, math.inf, norm_bound=nb).certified


@settings(SETTINGS, max_examples=15)
@given(seed=st.integers(0, 2**32 - 1), nx=st.integers(1, 3), nu=st.integers(1, 3),
       fd=st.floats(0.0, 1.0), fb=st.floats(0.0, 1.0))
def test_theorem2_certifies_whatever_theorem1_does(seed, nx, nu, fd, fb):
    lft = random_interconnection(seed, nx, nu)
    assume(lft is not None)
    nb = linf_induced_norm(lft.P11)
    delta, beta = fd / nb.upper, fb / nb.upper
    if small_gain(lft, delta, beta, norm_bound=nb).certified:
        assert certify(lft, delta, beta, norm_bound=nb).certified


@pytest.mark.parametrize("method", DSCALE_METHODS)
def test_certify_is_consistent_with_max_beta(method):
    ex, lft = _paper()
    res = max_beta(lft, PAPER_DELTA)
    inside = certify(lft, PAPER_DELTA, res.beta * (1 - 1e-6), method=method)
    assert inside.certified and inside.verify() and inside.method == method
    outside = certify(lft, PAPER_DELTA, res.beta_upper * (1 + 1e-6), method=method)
    assert outside.status == NOT_CERTIFIED
    assert "not < 1" in outside.reason and "largest row" in outside.reason
    assert not outside.verify()
    assert certify(lft, PAPER_DELTA, 0.0, method=method).certified  # beta = 0: baseline only
    assert not certify(lft, PAPER_DELTA, math.inf, method=method).certified


# ---------------------------------------------------------------------------------------------
# certificates: JSON, digest, tampering


def _paper_certificate() -> Certificate:
    ex, lft = _paper()
    return max_beta(lft, PAPER_DELTA).certificate


def test_certificate_json_roundtrip():
    cert = _paper_certificate()
    text = cert.to_json()
    back = Certificate.from_json(text)
    for f in dataclasses.fields(Certificate):
        a, b = getattr(cert, f.name), getattr(back, f.name)
        if f.name == "P11":
            for k in "ABCD":
                np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
        elif isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b)
        else:
            assert a == b, f.name
    assert back.verify() and back.verify().scaled_norm_upper < 1
    assert json.loads(text)["sha256"] and "0.05343" in repr(back)
    assert back.to_json() == text


def _numeric_paths(obj, path=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _numeric_paths(v, (*path, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _numeric_paths(v, (*path, i))
    elif isinstance(obj, int | float) and not isinstance(obj, bool):
        yield path


def _set(obj, path, value):
    for p in path[:-1]:
        obj = obj[p]
    obj[path[-1]] = value


def test_altering_any_number_of_a_stored_certificate_is_detected():
    body = json.loads(_paper_certificate().to_json())
    paths = [p for p in _numeric_paths(body)]
    assert len(paths) > 20  # delta, beta, scales, bounds, N_upper, the matrices of P11
    for path in paths:
        tampered = json.loads(json.dumps(body))
        old = tampered
        for p in path:
            old = old[p]
        _set(tampered, path, old * (1 + 1e-9) + 1e-12)
        with pytest.raises(CertificateFormatError, match="sha256 digest"):
            Certificate.from_json(json.dumps(tampered))
    with pytest.raises(CertificateFormatError, match="not valid JSON"):
        Certificate.from_json("{not json")
    with pytest.raises(CertificateFormatError, match="not a certificate"):
        Certificate.from_json(json.dumps({"format": "something else"}))


def test_tampering_with_a_recomputed_digest_is_caught_by_verify():
    # the digest detects corruption, not forgery: recompute it after raising beta
    from robust_oco_cert.certificate import content_digest as _digest

    body = json.loads(_paper_certificate().to_json())
    body.pop("sha256")
    body["beta"] *= 1.01
    body["sha256"] = _digest(body)
    forged = Certificate.from_json(json.dumps(body))
    v = forged.verify()
    assert not v and "stored data give" in v.reason


def test_replaced_fields_make_verify_fail():
    cert = _paper_certificate()
    assert cert.verify()
    bigger = dataclasses.replace(cert, beta=cert.beta * 1.01)
    assert not bigger.verify(recompute_norms=False)
    assert not bigger.verify()
    # a smaller N_upper with a larger beta passes on the stored numbers alone; recomputing the
    # bounds from the stored P11 catches it
    tampered = dataclasses.replace(cert, N_upper=cert.N_upper * 0.5, beta=cert.beta * 1.5)
    assert tampered.verify(recompute_norms=False)
    v = tampered.verify()
    assert not v and "bounds on N recomputed from the stored P11" in v.reason
    # scales moved away from the optimum
    moved = dataclasses.replace(cert, d_scales=(cert.d_scales[0] * 2, 1.0))
    assert not moved.verify()


@pytest.mark.parametrize("change,reason", [
    ({"beta": -1.0}, "must be nonnegative numbers"),  # a negative beta makes every row smaller
    ({"beta": math.nan}, "must be nonnegative numbers"),
    ({"delta": -1.0}, "must be nonnegative numbers"),
    ({"d_scales": (-1.0, 1.0)}, "must be positive and finite"),
    ({"d_scales": (math.inf, 1.0)}, "must be positive and finite"),
    ({"nu": 2}, "N_upper has shape"),
])
def test_verify_rejects_claims_outside_theorem2(change, reason):
    v = dataclasses.replace(_paper_certificate(), **change).verify(recompute_norms=False)
    assert not v and reason in v.reason


def test_verify_against_your_plant():
    # a certificate proves something only about the P11 it is checked against: one issued for
    # an easier plant (or a forged file carrying a consistent but different P11) verifies on
    # its own, and fails against the plant it is claimed for
    paper = build_lft((0.9, 0.1), 0.15)
    cert = max_beta(paper, 7.32732).certificate
    assert cert.verify(against=paper) and cert.verify(against=paper.P11)
    easy = build_lft((0.5, 0.1), 0.15)
    issued_elsewhere = max_beta(easy, 7.32732).certificate
    assert issued_elsewhere.beta > cert.beta and issued_elsewhere.verify()
    v = issued_elsewhere.verify(against=paper)
    assert not v and "recomputed from your P11" in v.reason
    assert issued_elsewhere.verify(against=easy)
    # the stored P11 is not needed when your plant is given
    assert dataclasses.replace(cert, P11=None).verify(against=paper)
    mimo = build_lft((np.diag([0.9, 0.5]), np.eye(2) * 0.1), np.eye(2) * 0.15)
    v = cert.verify(against=mimo)
    assert not v and "yours has 4 and 4" in v.reason
    with pytest.raises(InputError):
        cert.verify(against="the paper's plant")


def test_verify_without_P11():
    cert = dataclasses.replace(_paper_certificate(), P11=None)
    assert cert.verify(recompute_norms=False)
    v = cert.verify()
    assert not v and "no P11 stored" in v.reason


def test_from_json_rejects_malformed_content():
    from robust_oco_cert.certificate import content_digest as _digest

    body = json.loads(_paper_certificate().to_json())
    body.pop("sha256")
    for key, value, pattern in [
        ("status", "maybe", "status must be one of"),
        ("theorem", "theorem9", "theorem must be one of"),
        ("delta", -1.0, "delta must be nonnegative"),
        ("d_scales", [0.0, 1.0], "d1 must be positive"),
        ("N_upper", [[1.0, float("nan")], [0.0, 0.0]], "finite"),
    ]:
        b = json.loads(json.dumps(body))
        b[key] = value
        b["sha256"] = _digest(b)
        with pytest.raises(CertificateFormatError, match=pattern):
            Certificate.from_json(json.dumps(b, allow_nan=True))
    b = json.loads(json.dumps(body))
    del b["nu"]
    b["sha256"] = _digest(b)
    with pytest.raises(CertificateFormatError, match="malformed certificate"):
        Certificate.from_json(json.dumps(b))


# ---------------------------------------------------------------------------------------------
# Theorem 3


def _row_sum_sup(M: np.ndarray) -> float:
    best = 0.0
    for t in range(M.shape[0]):
        for i in range(M.shape[1]):
            best = max(best, sum(abs(float(v)) for v in M[t, i]))
    return best


def _u_at(M: np.ndarray, w: np.ndarray, t: int, nx: int) -> np.ndarray:
    """``u_oco[t] = M_t W_t`` with ``W_t = [w_t; ...; w_{t-H+1}]`` (zero before time 0)."""
    H = M.shape[2] // nx
    W = np.concatenate([w[t - lag] if 0 <= t - lag < len(w) else np.zeros(nx)
                        for lag in range(H)])
    return M[t] @ W


def _reachable_sup(M: np.ndarray, nx: int) -> float:
    """Largest ``|u_t|_inf`` over inputs with ``|w|_inf <= 1`` that start at time 0 (loops)."""
    H = M.shape[2] // nx
    best = 0.0
    for t in range(M.shape[0]):
        for i in range(M.shape[1]):
            taps = range(min(H, t + 1))  # w_{t - lag} exists only for t - lag >= 0
            best = max(best, sum(abs(float(M[t, i, lag * nx + j])) for lag in taps
                                 for j in range(nx)))
    return best


@settings(SETTINGS, max_examples=30)
@given(seed=st.integers(0, 2**32 - 1), T=st.integers(1, 6), nu=st.integers(1, 3),
       nx=st.integers(1, 3), H=st.integers(1, 4), constant=st.booleans())
def test_theorem3_norm_and_worst_case_input(seed, T, nu, nx, H, constant):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(T, nu, nx * H))
    if constant:
        M = np.broadcast_to(M[:1], M.shape).copy()
    norm = fir_induced_norm(M)
    assert norm == pytest.approx(_row_sum_sup(M), rel=FP_RTOL)
    w, t0 = fir_worst_case_input(M, nx)
    assert w.shape == (t0 + 1, nx) and np.abs(w).max() == 1.0
    peak = np.abs(_u_at(M, w, t0, nx)).max()
    # the input attains the best any input starting at t = 0 can do ...
    assert peak == pytest.approx(_reachable_sup(M, nx), rel=FP_RTOL)
    # ... which is Theorem 3's sup_t ||M_t|| whenever that is attained at some t >= H - 1
    # (always for a constant gain once T >= H)
    if T >= H and _row_sum_sup(M[H - 1:]) == pytest.approx(norm, rel=FP_RTOL):
        assert peak == pytest.approx(norm, rel=FP_RTOL)
    if constant and T >= H:
        assert t0 >= H - 1
    # direction (A): no input does better, e.g. random ones
    for _ in range(5):
        x = rng.uniform(-1, 1, size=(T, nx))
        worst = max(np.abs(_u_at(M, x, t, nx)).max() for t in range(T))
        assert worst <= norm * np.abs(x).max() * (1 + FP_RTOL)


def test_theorem3_sup_only_before_all_taps_are_reachable():
    # H = 2, nx = nu = 1: the big second tap at t = 0 multiplies w_{-1} = 0 and cannot be seen;
    # the input attains the largest value any input starting at t = 0 can produce.
    M = np.array([[[0.5, 10.0]], [[1.0, 1.0]], [[0.2, 0.1]]])
    assert fir_induced_norm(M) == 10.5  # Theorem 3's sup_t ||M_t||
    w, t0 = fir_worst_case_input(M, 1)
    assert t0 == 1 and abs(_u_at(M, w, t0, 1)[0]) == 2.0
    # a single stacked gain and a zero gain
    assert fir_induced_norm(np.array([[1.0, -2.0], [0.5, 0.5]])) == 3.0
    w, t0 = fir_worst_case_input(np.zeros((1, 2, 2)), 2)
    assert t0 == 0 and np.abs(w).max() == 1.0


def test_theorem3_bad_input():
    with pytest.raises(DimensionError, match="not a multiple of nx = 2"):
        fir_worst_case_input(np.ones((2, 1, 3)), 2)
    with pytest.raises(InputError, match="nx must be a positive integer"):
        fir_worst_case_input(np.ones((2, 1, 3)), 0)
    with pytest.raises(DimensionError, match=r"shape \(T, nu, nx\*H\)"):
        fir_induced_norm(np.ones((2, 2, 2, 2)))
    with pytest.raises(InputError, match="finite"):
        fir_induced_norm([[np.nan]])


# ---------------------------------------------------------------------------------------------
# known Delta


def test_known_delta_paper_example_against_simulation():
    ex, lft = _paper()
    T = simulate_T(ex.A, ex.B, ex.K, _paper_delta_tuple(ex))
    kd = known_delta_beta(lft, ex.Delta)
    nb = kd.norm_bound
    assert nb.lower <= T[0, 0] * (1 + FP_RTOL) and T[0, 0] <= nb.upper * (1 + FP_RTOL)
    assert kd.beta <= 1 / T[0, 0] * (1 + FP_RTOL) <= kd.beta_upper * (1 + 2 * FP_RTOL)
    assert kd.beta == pytest.approx(1 / T[0, 0], rel=1e-8)
    assert round(kd.beta, 4) == 1.1789  # docs
    assert kd.loop_spectral_radius == pytest.approx(0.958656, abs=1e-6)  # examples.py table
    # the robust certificate is far more conservative than the known-Delta one
    assert max_beta(lft, PAPER_DELTA).beta < kd.beta / 20


@settings(SETTINGS, max_examples=25)
@given(a=st.floats(-1.2, 1.2), b=st.floats(0.1, 2.0), k=st.floats(-3.0, 3.0),
       c=st.floats(-0.9, 2.0))
def test_known_static_delta_closed_form(a, b, k, c):
    lam = a - k * b * (1 + c)
    assume(abs(a - k * b) < 0.95 and abs(lam) < 0.95 and abs(c) > 1e-3)
    lft = build_lft((a, b), k)
    kd = known_delta_beta(lft, c)  # a static gain Delta = c
    T = abs(b * c) * (1 + abs(k * b * (1 + c)) / (1 - abs(lam)))
    assert kd.norm_bound.lower <= T * (1 + FP_RTOL) and T <= kd.norm_bound.upper * (1 + FP_RTOL)
    assert kd.beta == pytest.approx(1 / T, rel=1e-8)
    assert kd.beta <= 1 / T * (1 + FP_RTOL)


def test_known_static_delta_mimo_against_simulation():
    lft = random_interconnection(4, 3, 2)
    Dg = np.array([[0.2, -0.1], [0.05, 0.3]])
    kd = known_delta_beta(lft, Dg)
    T = simulate_T(lft.A, lft.B, lft.baseline.gain, (np.zeros((0, 0)), np.zeros((0, 2)),
                                                     np.zeros((2, 0)), Dg))
    norm = T.sum(axis=1).max()
    nb = kd.norm_bound
    assert nb.lower <= norm * (1 + FP_RTOL) and norm <= nb.upper * (1 + FP_RTOL)
    assert kd.beta == pytest.approx(1 / norm, rel=1e-8)


def test_known_delta_zero_gives_an_infinite_certified_beta():
    # Delta = 0 (the perfect model): w_hat <- u_oco of the loop vanishes identically, and in the
    # one-step realization of P it is a structural zero, so the bracket is exactly [0, 0] and
    # every beta is certified
    ex, lft = _paper()
    kd = known_delta_beta(lft, 0.0)
    assert kd.norm_bound.lower == 0 and kd.norm_bound.upper == 0
    assert kd.beta == math.inf and kd.beta_upper == math.inf


def test_known_delta_that_destabilises_raises():
    ex = lai_seiler("unit")
    with pytest.raises(UnstableSystemError, match="does not stabilise the true plant"):
        known_delta_beta(ex.lft(), ex.Delta)


# ---------------------------------------------------------------------------------------------
# certify_margin


def test_certify_margin_paper_example_report():
    ex = lai_seiler()
    rep = certify_margin(ex.plant, ex.K, uncertainty=ex.Delta)
    assert rep.certified and rep.delta_source.startswith("certified upper bound")
    assert rep.delta == pytest.approx(PAPER_DELTA, rel=1e-9)
    assert rep.beta == pytest.approx(max_beta(ex.lft(), rep.delta).beta, rel=FP_RTOL)
    assert rep.beta <= rep.beta_upper and math.isnan(rep.theorem1_beta)  # delta ||P11|| > 1
    assert rep.known_delta is not None and rep.known_delta.beta > rep.beta
    text = str(rep)
    for needle in ("certified beta (Theorem 2)  : 0.0534369",
                   "known-Delta beta            : 1.17888",
                   "binding rows                : p[0], w_hat[0]", "D-scales"):
        assert needle in text
    # the certificate's repr: beta rounded down, the norm bound up, delta exactly
    r = repr(rep.certificate)
    assert "beta=0.0534369," in r and "||P~11|| <= 0.999999999," in r
    assert f"delta={rep.delta!r}," in r and rep.certificate.beta > 0.0534369
    # delta is printed exactly: it is a bound on ||Delta|| and the radius of the guarantee
    line = next(s for s in text.splitlines() if "uncertainty bound delta" in s)
    assert float(line.split(":")[1].split()[0]) == rep.delta
    d = rep.to_dict()
    assert d["status"] == CERTIFIED and d["certificate"]["format"].startswith("robust_oco_cert")
    assert Certificate.from_json(rep.certificate.to_json()).verify()


def test_certify_margin_with_delta_and_methods():
    ex = lai_seiler()
    reps = {m: certify_margin(ex.plant, ex.K, delta=0.5, method=m) for m in DSCALE_METHODS}
    for r in reps.values():
        assert r.beta == pytest.approx(reps["perron"].beta, rel=1e-8)
        assert r.known_delta is None and r.delta_source == "given"
        assert r.theorem1_beta == pytest.approx((1 - DEFAULT_STRICTNESS) / r.norm_bound.upper)
    # a delta that is a valid bound on the given Delta is used as given
    r = certify_margin(ex.plant, ex.K, delta=8.0, uncertainty=ex.Delta)
    assert r.delta == 8.0 and r.delta_source.startswith("given (checked")
    assert r.status == NOT_CERTIFIED and "no beta >= 0" in r.reason and "n/a" in str(r)


def test_certify_margin_mimo_and_lti_baseline():
    lft = random_interconnection(7, 4, 2)
    nb = linf_induced_norm(lft.P11)
    delta = 0.5 / block_sums(nb.entrywise_upper, 2).a1.max()
    rep = certify_margin((lft.A, lft.B), lft.baseline.gain, delta=delta)
    assert rep.certified and rep.beta == pytest.approx(max_beta(lft, delta).beta, rel=FP_RTOL)
    # an LTI K(z) with the same DC gain and one state: a different, still certifiable loop
    K = lft.baseline.gain
    Kz = (np.array([[0.2]]), np.ones((1, 4)) * 0.0, np.zeros((2, 1)), K)
    rep2 = certify_margin((lft.A, lft.B), Kz, delta=delta)
    assert rep2.beta == pytest.approx(rep.beta, rel=1e-9)  # K(z) = K: controller state unused


# ---------------------------------------------------------------------------------------------
# bad input


def test_bad_input_errors():
    ex, lft = _paper()
    with pytest.raises(DimensionError, match="B has the wrong number of rows"):
        certify_margin((np.eye(2) * 0.5, np.ones((3, 1))), np.ones((1, 2)), delta=0.1)
    with pytest.raises(DimensionError, match="K must map the nx = 1 plant states"):
        certify_margin((0.9, 0.1), np.ones((1, 2)), delta=0.1)
    with pytest.raises(NotStabilizingError, match="eigenvalue .* of A - B K"):
        certify_margin((0.9, 0.1), -5.0, delta=0.1)
    with pytest.raises(InputError, match="delta must be nonnegative"):
        certify(lft, -0.1, 0.1)
    with pytest.raises(InputError, match="beta must be nonnegative"):
        certify(lft, 0.1, -0.1)
    with pytest.raises(InputError, match="beta must be nonnegative"):
        small_gain(lft, 0.1, -1.0)
    with pytest.raises(InputError, match="delta must be nonnegative"):
        max_beta(lft, -1.0)
    with pytest.raises(InputError, match="delta must be a real number; found NaN"):
        max_beta(lft, math.nan)
    with pytest.raises(InputError, match="delta must be finite"):
        max_beta(lft, math.inf)
    with pytest.raises(InputError, match="A must contain only finite values"):
        certify_margin((np.nan, 0.1), 0.15, delta=0.1)
    with pytest.raises(InputError, match="method must be one of"):
        max_beta(lft, 1.0, method="simplex")
    with pytest.raises(InputError, match="method must be one of"):
        certify_margin((0.9, 0.1), 0.15, delta=1.0, method="simplex")
    with pytest.raises(InputError, match="solver 'NOPE' is not installed for cvxpy"):
        max_beta(lft, 1.0, method="lp", solver="NOPE")
    with pytest.raises(InputError, match="solver 'NOPE' is not installed for cvxpy"):
        certify(lft, 1.0, 1.0, method="lp", solver="NOPE")
    with pytest.raises(InputError, match="lft must be an Interconnection"):
        max_beta((0.9, 0.1, 0.15), 1.0)
    with pytest.raises(InputError, match="give delta .* or uncertainty"):
        certify_margin((0.9, 0.1), 0.15)
    with pytest.raises(InputError, match="violates the stated bound"):
        certify_margin(ex.plant, ex.K, delta=1.0, uncertainty=ex.Delta)
    with pytest.raises(InputError, match="delta_lower .* exceeds delta"):
        max_beta(lft, 1.0, delta_lower=2.0)
    with pytest.raises(InputError, match="strictness must be positive"):
        max_beta(lft, 1.0, strictness=0.0)
    other = linf_induced_norm(random_interconnection(3, 4, 2).P11)
    with pytest.raises(DimensionError, match="norm_bound has shape"):
        max_beta(lft, 1.0, norm_bound=other)


@pytest.mark.parametrize("call", ["max_beta", "certify"])
def test_solver_failure_is_our_error_from_cvxpy(monkeypatch, call):
    ex, lft = _paper()

    def boom(self, *args, **kwargs):
        raise cvxpy.error.SolverError("injected failure")

    monkeypatch.setattr(cvxpy.Problem, "solve", boom)
    with pytest.raises(SolverError,
                       match="cvxpy solver CLARABEL failed on .*: injected failure") as exc:
        if call == "max_beta":
            max_beta(lft, 1.0, method="lp")
        else:
            certify(lft, 1.0, 1.0, method="lp")
    assert isinstance(exc.value.__cause__, cvxpy.error.SolverError)
    assert isinstance(exc.value, RuntimeError)  # and a builtin a caller would catch
    # the solver-free methods are unaffected
    assert max_beta(lft, 1.0).status == CERTIFIED


def test_solver_bad_status_is_our_error(monkeypatch, injectable_cvxpy_status):
    ex, lft = _paper()

    def infeasible(self, *args, **kwargs):
        self.injected_status = cvxpy.INFEASIBLE
        return None

    monkeypatch.setattr(cvxpy.Problem, "solve", infeasible)
    with pytest.raises(SolverError, match="returned status 'infeasible'"):
        max_beta(lft, 1.0, method="lp")


# --------------------------------------------------------------------------------------------
# the plant object


@pytest.mark.parametrize("norm", ["linf", "l2"])
def test_certify_margin_takes_a_state_space_plant(norm):
    """A python-control StateSpace plant with C = I, D = 0 gives the same report as (A, B)."""
    import control

    A = np.array([[0.9, 0.1], [0.0, 0.7]])
    B = np.array([[0.1], [0.2]])
    K = np.array([[0.5, 0.3]])
    ref = certify_margin((A, B), K, delta=0.4, norm=norm)
    rep = certify_margin(control.ss(A, B, np.eye(2), 0, dt=1), K, delta=0.4, norm=norm)
    assert ref.certified and rep.certified
    assert rep.beta == ref.beta and rep.beta_upper == pytest.approx(ref.beta_upper, nan_ok=True)
    assert rep.d_scales == ref.d_scales


def test_plant_whose_output_is_not_its_state_is_refused():
    import control

    with pytest.raises(InputError, match="plant's output must be its state"):
        certify_margin(control.ss([[0.9]], [[0.1]], [[2.0]], 0, dt=1), 0.15, delta=1.0)


def test_huge_input_scaling_certifies_the_closed_form():
    # B = 1e150, K = 0.8e-150: A - BK = 0.1, p <- q = 8/9, p <- u_oco = 17/9, w_hat <- q = 1e150,
    # w_hat <- u_oco = 0 (structural). Closed form (the LP of Theorem 2): the w_hat rows give
    # s <= 1 / (delta 1e150) = 10, the p rows beta <= s (1 - delta 8/9) / (17/9): beta* = 90/17.
    rep = certify_margin((0.9, 1e150), 0.8e-150, delta=1e-151)
    assert rep.certified
    assert rep.beta <= 90 / 17 <= rep.beta_upper
    assert rep.beta == pytest.approx(90 / 17, rel=1e-8)


# --------------------------------------------------------------------------------------------
# edge cases of the search: the pole near the circle, delta = 0, beta = 0 or inf, B = 0


def test_pole_near_unit_circle_in_the_closed_loop_is_declined_cleanly():
    # A - B K = 1 - 1e-7: rtol = 1e-9 needs ~2e8 samples. An explicit rtol is a clean
    # HorizonError; the default returns the bracket reached at max_horizon, says how wide it is,
    # and answers from it (here: not certified, delta * ||p <- q|| >= 1 already on the lower side)
    B, K = 0.1, 0.15
    with pytest.raises(HorizonError, match="horizon needed"):
        certify_margin((1 - 1e-7 + B * K, B), K, delta=0.1, rtol=1e-9)
    rep = certify_margin((1 - 1e-7 + B * K, B), K, delta=0.1)
    nb = rep.norm_bound
    assert not rep.certified and nb.rtol is None and nb.achieved_rtol > 1e-3
    a = Fraction(rep.lft.P.A[0, 0])  # the float A - B K; ||p <- q|| = K B / (1 - a) (closed form)
    exact = Fraction(K) * Fraction(B) / (1 - a)
    assert Fraction(nb.entrywise_lower[0, 0]) <= exact <= Fraction(nb.entrywise_upper[0, 0])


def test_delta_zero_beta_zero_beta_inf():
    lft = build_lft((0.9, 0.1), 0.15)
    c00 = certify(lft, 0.0, 0.0)
    assert c00.certified and c00.scaled_norm_upper == 0.0 and c00.verify()
    c_inf = certify(lft, 1.0, math.inf)  # p <- u_oco = I: infinite gain cannot pass
    assert not c_inf.certified and c_inf.reason and not c_inf.verify()
    s_inf = small_gain(lft, 0.1, math.inf)
    assert not s_inf.certified and not s_inf.verify()
    b0 = max_beta(lft, 0.0)
    assert b0.status == "certified" and math.isinf(b0.beta_upper) and b0.certificate.verify()
    with pytest.raises(InputError, match="delta"):
        max_beta(lft, math.inf)


def test_plant_with_B_zero_is_certified_at_the_cap():
    # u never reaches x: p <- u_oco is the identity D and nothing feeds back, so beta / s -> 0
    # as s -> inf: every finite beta passes Theorem 2, beta = inf only in the limit. One
    # certificate cannot cover inf; max_beta certifies the cap BETA_CAP and says why
    rep = certify_margin((0.9, 0.0), 0.15, delta=0.1)
    assert rep.status == "certified" and rep.beta == BETA_CAP and rep.beta_upper == math.inf
    assert "every finite beta passes" in rep.reason and rep.certificate.verify()
    assert rep.certificate.verify(against=build_lft((0.9, 0.0), 0.15))
    assert not rep.certificate.verify(against=build_lft((0.9, 0.1), 0.15))
    for beta in (1.0, 1e6):
        c = certify(build_lft((0.9, 0.0), 0.15), 0.1, beta)
        assert c.certified and c.verify()


# --------------------------------------------------------------------------------------------
# forged and tampered certificates


def _forged_json(cert: Certificate, **changes) -> str:
    """A certificate file edited by hand with a recomputed digest (the digest is integrity,
    not authenticity: anyone can recompute it)."""
    from robust_oco_cert.certificate import content_digest

    body = cert.to_dict()
    body.update(changes)
    body["sha256"] = content_digest(body)
    return json.dumps(body)


@pytest.mark.parametrize("changes", [
    {"d_scales": (-1e-9, 1.0)},
    {"d_scales": (1.0, -1.0)},
    {"d_scales": (0.0, 1.0)},
    {"d_scales": (math.inf, 1.0)},
    {"beta": -5.0},
    {"delta": -100.0},
    {"beta": 100.0, "d_scales": (-1e-9, 1.0)},
    {"nu": 2},
    {"theorem": "theorem3"},
])
def test_verify_with_recomputed_norms_rejects_claims_outside_theorem2(changes):
    # with s < 0 the scaled row sums delta a + beta b / s are negative: nothing may pass
    forged = dataclasses.replace(_paper_certificate(), **changes)
    v = forged.verify()
    assert not v and v.reason


def test_a_file_without_P11_and_scaled_down_N_does_not_verify(tmp_path, capsys):
    from robust_oco_cert.cli import main

    cert = _paper_certificate()
    text = _forged_json(cert, P11=None, beta=100.0,
                        N_upper=(np.asarray(cert.N_upper) * 0.01).tolist())
    forged = Certificate.from_json(text)
    assert forged.verify(recompute_norms=False)  # the stored numbers are consistent ...
    v = forged.verify()
    assert not v and "no P11" in v.reason  # ... but nothing ties them to a system
    path = tmp_path / "forged.json"
    path.write_text(text)
    assert main(["verify", str(path)]) == 1
    assert "NOT verified" in capsys.readouterr().out


def test_from_json_refuses_deep_nesting_and_a_non_integer_nu():
    with pytest.raises(CertificateFormatError, match="nested"):
        Certificate.from_json("[" * 100_000 + "]" * 100_000)
    for nu in (1.7, "1", True, 0):
        with pytest.raises(CertificateFormatError, match="nu"):
            Certificate.from_json(_forged_json(_paper_certificate(), nu=nu))


# --------------------------------------------------------------------------------------------
# injected solver failures: an error of ours, or a result that is still true


def _broken_solve(mode: str):
    real = cvxpy.Problem.solve

    def solve(self, *args, **kwargs):
        if mode == "raise":
            raise cvxpy.error.SolverError("injected solver crash")
        if mode in ("infeasible", "unbounded", "solver_error"):
            self.injected_status = {"infeasible": cvxpy.INFEASIBLE, "unbounded": cvxpy.UNBOUNDED,
                            "solver_error": cvxpy.SOLVER_ERROR}[mode]
            return None
        result = real(self, *args, **kwargs)
        for v in self.variables():
            if mode == "none":
                v.save_value(None)
            elif v.value is not None:
                bad = {"nan": np.nan, "negative": -1.0, "huge": 1e12, "tiny": 1e-300,
                       "inaccurate": None}[mode]
                v.save_value(np.full(v.shape, bad) if bad is not None else v.value * 1.5)
        if mode == "inaccurate":
            self.injected_status = cvxpy.OPTIMAL_INACCURATE
        return result

    return solve


SOLVER_MODES = ["raise", "infeasible", "unbounded", "solver_error", "nan", "negative", "huge",
                "tiny", "none", "inaccurate"]


@pytest.mark.parametrize("mode", SOLVER_MODES)
@pytest.mark.parametrize("what", ["max_beta", "certify_low", "certify_high", "certify_margin"])
def test_injected_solver_failure_never_returns_a_false_certificate(
        what, mode, monkeypatch, injectable_cvxpy_status):
    lft = build_lft((0.9, 0.1), 0.15)
    ref = max_beta(lft, 1.0)  # beta certified without any injection, and its bracket top
    monkeypatch.setattr(cvxpy.Problem, "solve", _broken_solve(mode))
    try:
        if what == "max_beta":
            cert = max_beta(lft, 1.0, method="lp").certificate
        elif what == "certify_margin":
            cert = certify_margin((0.9, 0.1), 0.15, delta=1.0, method="lp").certificate
        else:
            beta = 0.5 * ref.beta if what == "certify_low" else 10 * ref.beta_upper
            cert = certify(lft, 1.0, beta, method="lp")
    except SolverError:
        return
    if cert is not None and cert.certified:
        # whatever the solver said, a certificate that is returned is true
        assert 0 <= cert.beta <= ref.beta_upper * (1 + 1e-12)
        assert all(d > 0 for d in cert.d_scales)
        assert cert.verify()


def test_a_solver_returning_a_negative_scale_is_a_solver_error(monkeypatch):
    # a scale s < 0 would make the scaled row sums negative and "certify" any beta
    real = cvxpy.Problem.solve

    def broken(self, *args, **kwargs):
        real(self, *args, **kwargs)
        for v in self.variables():
            v.save_value(np.array(-1.0))  # bypasses cvxpy's sign check, like a buggy solver

    monkeypatch.setattr(cvxpy.Problem, "solve", broken)
    lft = build_lft((0.9, 0.1), 0.15)
    with pytest.raises(SolverError, match="scale s = -1.0"):
        certify(lft, 1.0, 100.0, method="lp")
    with pytest.raises(SolverError, match="variables are nonnegative"):
        max_beta(lft, 1.0, method="lp")
