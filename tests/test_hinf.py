"""Tests of the certified H-infinity norm (robust_oco_cert.hinf)."""

from __future__ import annotations

import dataclasses
import warnings
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from robust_oco_cert import lai_seiler
from robust_oco_cert.exceptions import InputError, NumericalError, UnstableSystemError
from robust_oco_cert.hinf import (
    HinfBound,
    control_hinf_norm,
    frequency_response_sigma,
    hinf_norm,
    kyp_lmi_check,
    unimodular_frequencies,
)
from robust_oco_cert.systems import DiscreteSystem

#: Agreement with python-control required by the issue.
CONTROL_RTOL = 1e-6
#: Gap the default (rtol=None) reaches on well-conditioned systems (it aims at 1e-9).
RTOL = 1e-6
#: Relative accuracy of python-control's bisection value (tol=1e-10) used as a reference.
REF_SLACK = 1e-9
#: Gap certifiable on the lightly damped resonance below.
LIGHT_RTOL = 1e-6
#: Points of the dense check grid.
DENSE = 20_001


def first_order(a: float, cb: float) -> DiscreteSystem:
    return DiscreteSystem([[a]], [[1.0]], [[cb]], [[0.0]])


def random_stable(rng: np.random.Generator, n: int, m: int, p: int, radius: float,
                  feedthrough: bool) -> DiscreteSystem:
    A = rng.normal(size=(n, n))
    A *= radius / max(abs(np.linalg.eigvals(A)))
    D = rng.normal(size=(p, m)) if feedthrough else np.zeros((p, m))
    return DiscreteSystem(A, rng.normal(size=(n, m)), rng.normal(size=(p, n)), D)


def assert_bracket(hb: HinfBound, truth: float, rtol: float = RTOL, slack: float = 1e-12) -> None:
    # a certificate must be safe: never below the truth (slack: accuracy of the reference)
    assert hb.upper >= truth * (1 - slack)
    assert hb.lower <= truth * (1 + slack)
    assert hb.upper - hb.lower <= rtol * hb.upper


# ------------------------------------------------------------------------- closed forms


@pytest.mark.parametrize("a, cb", [(0.9, 0.1), (0.5, 1.0), (-0.7, 2.0), (0.99, -0.3)])
def test_first_order_closed_form(a, cb):
    # |cb / (e^{jw} - a)| peaks at w = 0 (a > 0) or w = pi (a < 0): |cb| / (1 - |a|)
    hb = hinf_norm(first_order(a, cb))
    assert_bracket(hb, abs(cb) / (1 - abs(a)))
    assert hb.peak_frequency == pytest.approx(0.0 if a > 0 else np.pi, abs=1e-6)
    assert hb.verify()


def test_paper_G_is_exactly_one():
    # the l-inf norm reference values: 0.1/(z - 0.9) has l1 norm 1 and, with a positive pole,
    # H-inf norm 1
    assert_bracket(hinf_norm(([[0.9]], [[0.1]], [[1.0]], [[0.0]])), 1.0)


def test_paper_F_reference_value():
    # the l-inf norm reference values: ||F||_inf ~= 4.974 (F(z) = (0.1185 z + 0.1145)/(z^2 - 1.672
    # z + 0.9048))
    hb = hinf_norm(lai_seiler().F)
    assert hb.lower == pytest.approx(4.974, abs=5e-4)
    ref = control_hinf_norm(lai_seiler().F)
    assert abs(ref - hb.lower) <= CONTROL_RTOL * ref
    assert_bracket(hb, ref, rtol=RTOL, slack=REF_SLACK)


def test_static_gain_is_largest_singular_value():
    D = np.array([[1.0, 2.0], [0.0, -1.0], [3.0, 0.5]])
    hb = hinf_norm(D)
    s = np.linalg.svd(D, compute_uv=False)[0]
    assert hb.lower <= s <= hb.upper and hb.gap < 1e-13 * s
    assert hb.certificate.shape == (0, 0) and hb.check is None and hb.verify()


def test_zero_input_matrix_is_static():
    hb = hinf_norm(DiscreteSystem([[0.5]], [[0.0]], [[1.0]], [[0.25]]))
    assert hb.lower <= 0.25 <= hb.upper


# ------------------------------------------------------------------- independent checks


def test_random_systems_against_python_control_and_dense_grid():
    rng = np.random.default_rng(7)
    w = np.linspace(0, np.pi, DENSE)
    for _ in range(12):
        n, m, p = (int(v) for v in rng.integers(1, 6, 3))
        G = random_stable(rng, n, m, p, float(rng.uniform(0.2, 0.995)), bool(rng.integers(2)))
        hb = hinf_norm(G)
        ref = control_hinf_norm(G)
        assert abs(ref - hb.lower) <= CONTROL_RTOL * ref
        assert hb.lower <= ref * (1 + 1e-9) and ref <= hb.upper * (1 + 1e-9)
        assert float(frequency_response_sigma(G, w).max()) <= hb.upper
        assert hb.check is not None and hb.check.certified and hb.verify()


def test_lightly_damped_resonance():
    # poles 0.9999 e^{+-j 0.3}: a peak of width ~1e-4 that a uniform grid would miss
    r, th = 0.9999, 0.3
    A = np.array([[2 * r * np.cos(th), -r * r], [1.0, 0.0]])
    G = DiscreteSystem(A, [[1.0], [0.0]], [[0.0, 1.0]], [[0.0]])
    hb = hinf_norm(G)  # default: the tightest certifiable bracket, whatever it is
    ref = control_hinf_norm(G)
    assert abs(ref - hb.lower) <= CONTROL_RTOL * ref
    assert_bracket(hb, ref, rtol=LIGHT_RTOL, slack=REF_SLACK)
    assert hb.rtol is None and hb.achieved_rtol == pytest.approx(hb.gap / hb.upper)
    assert hinf_norm(G, rtol=LIGHT_RTOL).upper - ref <= LIGHT_RTOL * ref
    # an explicit rtol below what can be certified raises and names the achievable value
    with pytest.raises(NumericalError, match=r"use rtol >= .* or rtol=None"):
        hinf_norm(G, rtol=1e-11)
    coarse = frequency_response_sigma(G, np.linspace(0, np.pi, 512)).max()
    assert coarse < 0.5 * hb.lower  # the peak search found what the grid did not


# ------------------------------------------------------- repeated and clustered poles
#: Pole of the repeated-pole reference cases (exactly representable).
POLE = 0.978515625


def _f(x: float) -> Fraction:
    return Fraction(float(x))


def jordan(a: float, n: int, g: float) -> DiscreteSystem:
    """``g / (z - a)^n`` as one Jordan block: ``B = g e_n``, ``C = e_1``."""
    A = a * np.eye(n) + np.diag(np.ones(n - 1), 1)
    B = np.zeros((n, 1))
    B[-1, 0] = g
    C = np.zeros((1, n))
    C[0, 0] = 1.0
    return DiscreteSystem(A, B, C, [[0.0]])


def check_reference(G: DiscreteSystem, truth: float, rtol: float, slack: float = 1e-12) -> None:
    hb = hinf_norm(G)  # default rtol: must not raise
    assert_bracket(hb, truth, rtol=rtol, slack=slack)
    assert hb.check is not None and hb.check.certified and hb.verify()
    w = np.linspace(0, np.pi, DENSE)
    assert float(frequency_response_sigma(G, w).max()) <= hb.upper


@pytest.mark.parametrize("a, n, rtol", [
    (POLE, 2, 1e-9), (-POLE, 2, 1e-9), (POLE, 3, 1e-8), (POLE, 4, 1e-6), (0.5, 5, 1e-9),
])
def test_repeated_real_pole_closed_form(a, n, rtol):
    # |g / (e^{jw} - a)^n| peaks at w = 0 (a > 0) or pi (a < 0): g / (1 - |a|)^n, exact in
    # rationals from the floats passed; n = 2, g = 10 is the case that made hinf_norm raise at
    # its default; rtol: the gap the default certifies (the Jordan block's conditioning)
    truth = float(_f(10.0) / (1 - abs(_f(a))) ** n)
    G = jordan(a, n, 10.0)
    check_reference(G, truth, rtol)
    assert abs(control_hinf_norm(G) - truth) <= CONTROL_RTOL * truth


@pytest.mark.parametrize("d", [1e-4, 1e-8, 1e-12, 2.0**-40])
def test_clustered_real_poles_closed_form(d):
    # G = 10 / ((z - a)(z - b)), 0 < a < b close: peak at w = 0, 10 / ((1 - a)(1 - b)) exactly
    b = POLE + d
    A = np.array([[POLE, 1.0], [0.0, b]])
    G = DiscreteSystem(A, [[0.0], [10.0]], [[1.0, 0.0]], [[0.0]])
    truth = float(_f(10.0) / ((1 - _f(POLE)) * (1 - _f(b))))
    check_reference(G, truth, 1e-9)
    assert abs(control_hinf_norm(G) - truth) <= CONTROL_RTOL * truth


def test_repeated_pole_mimo_diagonal():
    # G = I / (z - a) (three inputs, three outputs, pole of multiplicity 3): 1 / (1 - a)
    a = POLE
    G = DiscreteSystem(a * np.eye(3), np.eye(3), np.eye(3), np.zeros((3, 3)))
    check_reference(G, float(1 / (1 - _f(a))), 1e-9)


#: ``max_w |e_1' (e^{jw} I - R)^{-2} e_1|`` for ``R = 0.999 rot(0.3)`` (the double complex pole
#: pair below), by mpmath at 30 digits: 2 x 2 inverse squared, golden-section search on
#: ``[w* - 5e-6, w* + 5e-6]`` around the best of 2001 points on ``[0.295, 0.305]``; maximiser
#: ``w* = 0.300000001630256590``. python-control 0.10's ``system_norm`` returns 497389.316 here
#: (0.5 % low: its bisection misses the sharp double peak), so it is not used as the reference.
DOUBLE_RESONANCE_PEAK = 499998.820129153909864


def test_repeated_complex_pole_pair_mpmath():
    r, th = 0.999, 0.3
    R = r * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    A = np.block([[R, np.eye(2)], [np.zeros((2, 2)), R]])
    B = np.array([[0.0], [0.0], [1.0], [0.0]])
    G = DiscreteSystem(A, B, [[1.0, 0.0, 0.0, 0.0]], [[0.0]])
    check_reference(G, DOUBLE_RESONANCE_PEAK, 1e-6, slack=1e-15)


def test_pole_at_origin_and_non_square_feedthrough():
    # P11 of the paper example has the estimator's pole at z = 0 and a 2 x 2 D; a 3 x 2 system
    P11 = lai_seiler().lft().P11
    hb = hinf_norm(P11)
    assert abs(control_hinf_norm(P11) - hb.lower) <= CONTROL_RTOL * hb.lower
    G = DiscreteSystem(np.diag([0.0, 0.5]), np.ones((2, 2)), np.ones((3, 2)), np.ones((3, 2)))
    hb = hinf_norm(G)
    assert abs(control_hinf_norm(G) - hb.lower) <= CONTROL_RTOL * hb.lower


@settings(max_examples=25)
@given(
    a=st.floats(-0.98, 0.98), b=st.floats(-0.98, 0.98), g=st.floats(0.1, 10.0),
    d=st.floats(-2.0, 2.0),
)
@example(a=POLE, b=POLE, g=10.0, d=0.0)  # a repeated pole: raised at the default rtol
def test_second_order_bracket_contains_dense_grid_max(a, b, g, d):
    # G = g / ((z - a)(z - b)) + d: the certified upper bound dominates every grid value
    A = np.array([[a, 1.0], [0.0, b]])
    G = DiscreteSystem(A, [[0.0], [g]], [[1.0, 0.0]], [[d]])
    hb = hinf_norm(G)
    w = np.linspace(0, np.pi, 4001)
    assert frequency_response_sigma(G, w).max() <= hb.upper
    assert hb.upper - hb.lower <= RTOL * hb.upper


# ------------------------------------------------------------------------ certificate


def test_certificate_is_a_lyapunov_and_bounded_real_certificate():
    G = DiscreteSystem([[0.5, 0.2], [0.0, -0.3]], [[1.0], [1.0]], [[1.0, 1.0]], [[0.1]])
    hb = hinf_norm(G)
    X = hb.certificate
    assert np.all(np.linalg.eigvalsh(X) > 0)
    L = (np.hstack([G.A, G.B]).T @ X @ np.hstack([G.A, G.B])
         + np.hstack([G.C, G.D]).T @ np.hstack([G.C, G.D])
         - np.block([[X, np.zeros((2, 1))], [np.zeros((1, 2)), hb.upper**2 * np.eye(1)]]))
    assert np.linalg.eigvalsh(L).max() < 0


def test_verify_rejects_a_too_small_upper_bound():
    hb = hinf_norm(lai_seiler().F)
    forged = dataclasses.replace(hb, upper=hb.lower * (1 - 1e-3))
    assert not forged.verify()


def test_kyp_lmi_check_closed_form():
    # ||1/(z - 0.5)||_inf = 2; X = 4/3 solves the Riccati equation at gamma^2 = 4.1
    ok = kyp_lmi_check([[0.5]], [[1.0]], [[1.0]], [[0.0]], [[2.0]], [[1.0]], [[4.1]])
    assert ok.certified and ok.margin > 0
    bad = kyp_lmi_check([[0.5]], [[1.0]], [[1.0]], [[0.0]], [[2.0]], [[1.0]], [[3.9]])
    assert not bad.lmi_certified
    neg = kyp_lmi_check([[0.5]], [[1.0]], [[1.0]], [[0.0]], [[-1.0]], [[1.0]], [[4.1]])
    assert not neg.x_positive and not neg.certified


def test_kyp_lmi_check_shapes():
    with pytest.raises(InputError, match="X has the wrong number of rows; expected 1 instead of 2"):
        kyp_lmi_check([[0.5]], [[1.0]], [[1.0]], [[0.0]], np.eye(2), [[1.0]], [[1.0]])


def test_unimodular_frequencies_closed_form():
    # |e^{jw} - 0.5|^2 = 1.25 - cos w = 1  <=>  cos w = 0.25
    w = unimodular_frequencies(first_order(0.5, 1.0), 1.0)
    np.testing.assert_allclose(w, [np.arccos(0.25)], atol=1e-9)
    assert unimodular_frequencies(first_order(0.5, 1.0), 2.5).size == 0


def test_to_dict_and_repr():
    hb = hinf_norm(first_order(0.5, 1.0))
    d = hb.to_dict()
    assert d["upper"] == hb.upper and d["check"]["lmi_certified"]
    assert "HinfBound(lower=" in repr(hb)


# ------------------------------------------------------------------------ error paths


def test_unstable_system_raises():
    with pytest.raises(UnstableSystemError, match="not stable: eigenvalue 1.1"):
        hinf_norm(first_order(1.1, 1.0))
    with pytest.raises(UnstableSystemError, match="not stable"):
        hinf_norm(first_order(1.0, 1.0))  # marginally stable: no finite l2 gain


@pytest.mark.parametrize("rtol", [0.0, -1.0, 1.0, float("nan")])
def test_bad_rtol_raises(rtol):
    with pytest.raises(InputError, match="rtol"):
        hinf_norm(first_order(0.5, 1.0), rtol=rtol)


def test_bad_gamma_raises():
    with pytest.raises(InputError, match="gamma must be positive"):
        unimodular_frequencies(first_order(0.5, 1.0), 0.0)


def test_control_wrapper_warns_nothing_for_stable_systems():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert control_hinf_norm(first_order(0.5, 1.0)) == pytest.approx(2.0, rel=1e-8)


def test_frequency_response_at_a_pole_is_inf():
    s = frequency_response_sigma(first_order(1.0, 1.0), [0.0, np.pi])
    assert np.isinf(s[0]) and s[1] == pytest.approx(0.5)


# ------------------------------------------------------------------------- large systems


def test_frequency_response_in_chunks_equals_the_response_at_once(monkeypatch):
    import robust_oco_cert.hinf as hinf

    G = random_stable(np.random.default_rng(7), 6, 2, 3, 0.9, True)
    w = np.linspace(0.0, np.pi, 101)
    whole = frequency_response_sigma(G, w)
    monkeypatch.setattr(hinf, "_SIGMA_CHUNK_ENTRIES", 36 * 7)  # 7 frequencies per chunk
    np.testing.assert_array_equal(frequency_response_sigma(G, w), whole)
    # reference: the largest singular value of C (zI - A)^-1 B + D, one frequency at a time
    ref = [np.linalg.svd(G.C @ np.linalg.solve(np.exp(1j * x) * np.eye(6) - G.A, G.B) + G.D,
                         compute_uv=False)[0] for x in w]
    np.testing.assert_allclose(whole, ref, rtol=1e-12)


def test_above_the_sdp_size_the_riccati_certificate_is_kept(monkeypatch):
    import robust_oco_cert.hinf as hinf

    # a lightly damped system whose first Riccati certificate needs a wider gap, so that the
    # SDP candidate would be tried at the smaller gaps (seed 0: once)
    G = random_stable(np.random.default_rng(0), 6, 1, 1, 0.999, False)
    monkeypatch.setattr(hinf, "SDP_MAX_STATES", 5)

    def no_sdp(*args, **kwargs):
        raise AssertionError("the SDP candidate was tried above SDP_MAX_STATES")

    monkeypatch.setattr(hinf, "sdp_candidate", no_sdp)
    hb = hinf_norm(G)
    assert "Riccati" in hb.method and hb.lower <= control_hinf_norm(G) * (1 + REF_SLACK) \
        <= hb.upper * (1 + 2 * REF_SLACK)
