"""Tests of the l2, structured and weighted scaled small-gain certificates (l2cert)."""

from __future__ import annotations

import dataclasses
import itertools
import math

import cvxpy as cp
import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar
from scipy.signal import cont2discrete

from robust_oco_cert import build_lft, lai_seiler, max_beta
from robust_oco_cert.exceptions import (
    DimensionError,
    InputError,
    NumericalError,
    SolverError,
    UnstableSystemError,
)
from robust_oco_cert.fir import fir_ltv_l2_bound
from robust_oco_cert.hinf import control_hinf_norm, frequency_response_sigma, hinf_norm
from robust_oco_cert.kyp import HINF_AGREEMENT_RTOL
from robust_oco_cert.kyp_search import lmi_beta_search, scaled_norm_l2
from robust_oco_cert.lft import closed_loop_with_delta
from robust_oco_cert.norms import linf_induced_norm
from robust_oco_cert.structure import block_diagonal, weighted_P11
from robust_oco_cert.structured_linf import structured_beta
from robust_oco_cert.systems import DiscreteSystem
from robust_oco_cert.validate import validate_certificate
from robust_oco_cert.weights import fit_uncertainty_weight

#: Agreement of SDP answers with the independent H-infinity checks (the issue's 1e-6).
AGREE = 1e-6
#: Bisection width of lmi_beta_search in these tests.
BETA_RTOL = 1e-6
#: Relative step above the certified beta at which no constant D-scale may pass.
ABOVE = 1e-4


# --------------------------------------------------------------------------------- helpers


def scaled_P11(P11: DiscreteSystem, delta: float, beta: float, ratio: float) -> DiscreteSystem:
    """Paper eq. (P11til) for SISO blocks (nu = nx = 1): d1 = ratio, d2 = 1."""
    Dout = np.diag([1.0 / ratio, 1.0])
    Din = np.diag([ratio * delta, beta])
    return DiscreteSystem(P11.A, P11.B @ Din, Dout @ P11.C, Dout @ P11.D @ Din)


def best_ratio_norm(P11: DiscreteSystem, delta: float, beta: float) -> float:
    """Brute force, no SDP: min over the D-scale ratio of the certified H-inf lower bound."""
    def f(logr: float) -> float:
        return hinf_norm(scaled_P11(P11, delta, beta, math.exp(logr)), rtol=1e-8).lower

    grid = np.linspace(-4, 4, 17)
    i = int(np.argmin([f(g) for g in grid]))
    res = minimize_scalar(f, bounds=(grid[max(i - 1, 0)], grid[min(i + 1, 16)]),
                          method="bounded", options={"xatol": 1e-9})
    return float(res.fun)


def two_mass_spring(r: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lightly damped 4-state 2-input plant (two masses, springs, damping 0.02), ZOH at 0.1 s,
    with a stabilising discrete LQR gain (Q = I, R = r I)."""
    c = 0.02
    Ac = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [-2, 1, -c, c], [1, -1, c, -c]], float)
    Bc = np.array([[0, 0], [0, 0], [1, 0], [0, 1]], float)
    A, B, *_ = cont2discrete((Ac, Bc, np.eye(4), np.zeros((4, 2))), 0.1)
    X = sla.solve_discrete_are(A, B, np.eye(4), r * np.eye(2))
    K = np.linalg.solve(r * np.eye(2) + B.T @ X @ B, B.T @ X @ A)
    return A, B, K


def actuator_delta(p: float, g: float) -> DiscreteSystem:
    """Delta = F - 1 with F = g (1 - p) z / (z - p) (unit-DC-gain lag times g)."""
    return DiscreteSystem([[p]], [[1.0]], [[g * (1 - p) * p]], [[g * (1 - p) - 1.0]])


@pytest.fixture(scope="module")
def paper():
    ex = lai_seiler("output")
    delta = hinf_norm(ex.Delta).upper
    return ex, delta, lmi_beta_search(ex.lft(), delta, rtol=BETA_RTOL)


@pytest.fixture(scope="module")
def paper_weight():
    return fit_uncertainty_weight(lai_seiler("output").Delta, norm="l2")


@pytest.fixture(scope="module")
def mimo():
    A, B, K = two_mass_spring()
    lft = build_lft((A, B), K)
    deltas = [actuator_delta(0.2, 1.0), actuator_delta(0.3, 0.9)]
    return lft, deltas


# ------------------------------------------------------------------ the paper's example


def test_paper_l2_certificate_is_verified_independently(paper):
    ex, delta, cert = paper
    assert cert.certified and cert.norm == "l2"
    # reference value of this implementation, confirmed by the brute-force test below
    assert cert.beta == pytest.approx(0.668618, rel=1e-5)
    assert cert.beta_step == cert.beta  # H = 1
    assert cert.lmi_check is not None and cert.lmi_check.certified
    assert cert.scaled_hinf is not None and cert.scaled_hinf.upper < 1.0
    assert cert.scaled_hinf_control is not None and cert.scaled_hinf_control < 1.0
    assert cert.independent_agree
    assert abs(cert.scaled_hinf_control - cert.scaled_hinf.lower) <= AGREE
    assert cert.beta <= cert.beta_infeasible <= cert.beta * (1 + 2 * BETA_RTOL)
    assert cert.verify()


def test_paper_l2_beta_matches_brute_force_over_the_d_ratio(paper):
    ex, delta, cert = paper
    P11 = ex.lft().P11
    # at the certified beta the best constant D-scale reaches ||P~11|| just below 1 ...
    at = best_ratio_norm(P11, delta, cert.beta)
    assert 1 - 1e-5 < at < 1.0
    # ... and slightly above it no D-scale passes: the SDP found the optimum, not a weak point
    assert best_ratio_norm(P11, delta, cert.beta * (1 + ABOVE)) > 1.0


def test_scaled_norm_sdp_agrees_with_hinf_and_python_control(paper):
    ex, delta, _ = paper
    res = scaled_norm_l2(ex.lft(), delta, 0.3)
    hb = res.scaled_hinf
    assert hb.upper <= res.gamma * (1 + 1e-12)
    assert (res.gamma - hb.lower) <= AGREE * res.gamma
    assert abs(res.scaled_hinf_control - hb.lower) <= AGREE * hb.lower
    assert res.gamma_infeasible <= hb.upper
    # the optimum over the single ratio d1/d2, found without any SDP
    assert best_ratio_norm(ex.lft().P11, delta, 0.3) == pytest.approx(res.gamma, rel=AGREE)
    assert res.to_dict()["gamma"] == res.gamma and "ScaledNormL2(" in repr(res)


def test_l2_beats_linf_on_the_paper_example(paper):
    ex, _, cert = paper
    lin = max_beta(ex.lft(), linf_induced_norm(ex.Delta).upper)
    assert lin.beta == pytest.approx(0.053437, rel=1e-4)  # certify.max_beta doctest value
    assert cert.beta > 10 * lin.beta


def test_not_certified_is_a_result(paper):
    # "scaled" realization: delta ||P_pq||_inf = 1.446 > 1 already for M_LTV = 0
    ex = lai_seiler("scaled")
    cert = lmi_beta_search(ex.lft(), hinf_norm(ex.Delta).upper)
    assert not cert.certified and cert.beta == 0.0
    assert "uncertainty loop alone" in cert.reason and "1.44" in cert.reason
    assert not cert.verify()
    assert cert.to_dict()["status"] == "not certified"
    assert "not certified" in repr(cert)


def test_monotone_in_delta(paper):
    ex, delta, cert = paper
    assert lmi_beta_search(ex.lft(), 0.9 * delta, rtol=1e-4).beta > cert.beta
    assert lmi_beta_search(ex.lft(), 1.1 * delta, rtol=1e-4).beta < cert.beta


def test_H_only_rescales_the_per_step_bound(paper):
    ex, delta, cert = paper
    c4 = lmi_beta_search(ex.lft(), delta, H=4, rtol=BETA_RTOL)
    assert c4.beta == pytest.approx(cert.beta, rel=1e-9)
    assert c4.beta_step == pytest.approx(cert.beta / 2.0, rel=1e-12)


def test_to_dict_is_json_ready(paper):
    import json

    d = paper[2].to_dict()
    json.dumps(d)
    assert d["norm"] == "l2" and d["lmi_check"]["lmi_certified"]


# ------------------------------------------------------------------------ weights


def test_minimum_phase_weight_is_certified_and_tight(paper_weight):
    Delta = lai_seiler().Delta
    w = paper_weight
    assert w.bound <= 1.0 and w.grid_ratio_max <= 1.0
    # |W| = |Delta| on the circle up to the certification slack of the all-pass ratio
    assert w.grid_ratio_max > 0.99
    W = w.weight
    assert W.spectral_radius < 1
    Winv_poles = np.linalg.eigvals(W.A - W.B @ np.linalg.solve(W.D, W.C))
    assert np.max(np.abs(Winv_poles)) < 1  # minimum phase
    # independent: ||Delta W^-1||_inf <= 1 on a dense grid
    grid = np.linspace(0, np.pi, 20_001)
    ratio = frequency_response_sigma(Delta, grid) / frequency_response_sigma(W, grid)
    assert ratio.max() <= 1.0


def test_flat_weight_equals_unweighted(paper):
    ex, delta, cert = paper
    w = fit_uncertainty_weight(ex.Delta, kind="flat")
    # both are certified upper bounds of ||Delta||_inf: the weight's is computed at rtol 1e-6,
    # delta at the default (1e-9), so they agree to the wider of the two brackets
    assert w.weight.D.item() == pytest.approx(delta, rel=1e-6)
    assert w.weight.D.item() >= hinf_norm(ex.Delta).lower
    cw = lmi_beta_search(ex.lft(), 1.0, weight=w, rtol=BETA_RTOL)
    assert cw.beta == pytest.approx(cert.beta, rel=1e-5) and cw.weighted


def test_weight_gains_on_the_paper_example(paper, paper_weight):
    ex, _, cert = paper
    w2 = paper_weight
    cw = lmi_beta_search(ex.lft(), 1.0, weight=w2, rtol=1e-5)
    assert cw.certified and cw.verify() and cw.beta > 2.0 * cert.beta
    # never above the known-Delta bound 1/||T||_inf: the class contains the true Delta
    T = closed_loop_with_delta(ex.lft(), ex.Delta).T
    assert cw.beta <= 1.0 / hinf_norm(T).lower
    wi = fit_uncertainty_weight(ex.Delta, norm="linf")
    ci = max_beta(ex.lft(), 1.0, weight=wi)
    flat = max_beta(ex.lft(), linf_induced_norm(ex.Delta).upper, blocks=[1])
    assert ci.certified and ci.certificate.verify() and ci.beta > flat.beta


def test_first_order_weight_is_valid():
    ex = lai_seiler()
    w = fit_uncertainty_weight(ex.Delta, kind="first_order", loop=ex.lft().block("p", "q"))
    assert w.weight.nstates == 1 and w.bound <= 1.0 and w.grid_ratio_max <= 1.0


def test_weighted_P11_is_a_series_connection(paper_weight):
    ex = lai_seiler()
    w = paper_weight
    P = weighted_P11(ex.lft(), w.weight)
    P11 = ex.lft().P11
    wgrid = np.array([0.1, 1.0, 2.5])
    for om in wgrid:
        z = np.exp(1j * om)

        def tf(S, z=z):
            return S.C @ np.linalg.solve(z * np.eye(S.nstates) - S.A, S.B) + S.D

        expect = np.diag([tf(w.weight)[0, 0], 1.0]) @ tf(P11)
        np.testing.assert_allclose(tf(P), expect, rtol=1e-10, atol=1e-12)


def test_weight_errors():
    ex = lai_seiler()
    with pytest.raises(DimensionError, match="uncertainty must be SISO"):
        fit_uncertainty_weight(np.eye(2))
    with pytest.raises(UnstableSystemError, match="Delta is not stable"):
        fit_uncertainty_weight(DiscreteSystem([[1.2]], [[1.0]], [[1.0]], [[0.0]]))
    with pytest.raises(InputError, match="kind must be one of"):
        fit_uncertainty_weight(ex.Delta, kind="cubic")
    A, B, K = two_mass_spring()
    with pytest.raises(InputError, match="several uncertainty blocks"):
        A, B, K = two_mass_spring()
        lmi_beta_search(build_lft((A, B), K), 1.0, blocks=[1, 1], weight=np.eye(2))


# --------------------------------------------------------------------- structured, MIMO


def test_structured_l2_is_at_least_unstructured(mimo):
    lft, deltas = mimo
    D = block_diagonal(deltas)
    d_full = hinf_norm(D).upper
    d_blocks = [hinf_norm(d).upper for d in deltas]
    un = lmi_beta_search(lft, d_full, rtol=1e-5)
    same = lmi_beta_search(lft, [d_full, d_full], blocks=[1, 1], rtol=1e-5)
    own = lmi_beta_search(lft, d_blocks, blocks=[1, 1], rtol=1e-5)
    assert un.certified and same.certified and own.certified
    assert same.beta >= un.beta * (1 - 1e-5)  # one more scaling can only help
    assert own.beta >= same.beta * (1 - 1e-5)  # smaller block bounds can only help
    for c in (un, own):
        assert c.verify() and c.independent_agree
        assert abs(c.scaled_hinf_control - c.scaled_hinf.lower) <= HINF_AGREEMENT_RTOL
    assert own.d_scales.shape == (3,) and own.d_scales[-1] == 1.0


def test_structured_weighted_l2_below_known_delta(mimo):
    lft, deltas = mimo
    ws = [fit_uncertainty_weight(d) for d in deltas]
    cw = lmi_beta_search(lft, 1.0, blocks=[1, 1], weight=ws, rtol=1e-5)
    T = closed_loop_with_delta(lft, block_diagonal(deltas)).T
    assert cw.certified and cw.verify()
    assert cw.beta <= 1.0 / hinf_norm(T).lower


def test_structured_linf_from_lft_against_lp_and_lead(mimo):
    lft, deltas = mimo
    di = [linf_induced_norm(d).upper for d in deltas]
    per = max_beta(lft, di, blocks=[1, 1])
    lp = max_beta(lft, di, blocks=[1, 1], method="lp")
    assert per.certified and per.certificate.verify()
    assert lp.beta == pytest.approx(per.beta, rel=1e-6)
    assert per.beta_upper >= per.beta
    # one full block: the same answer as the lead's two-block Theorem 2
    ex = lai_seiler()
    mine = max_beta(ex.lft(), linf_induced_norm(ex.Delta).upper, blocks=[1])
    lead = max_beta(ex.lft(), linf_induced_norm(ex.Delta).upper)
    assert mine.beta == pytest.approx(lead.beta, rel=1e-7)


# ------------------------------------------------------------ l_inf structured, from N


def test_linf_siso_closed_form():
    # the Perron closed form of Theorem 2: beta* = (1 - delta a) / (e (1 - delta a) + delta b c)
    a, b, c, e, delta = 0.3, 1.0, 0.5, 0.2, 2.0
    N = np.array([[a, b], [c, e]])
    r = structured_beta(N, [[0], [1]], [[0], [1]], [delta])
    expect = (1 - delta * a) / (e * (1 - delta * a) + delta * b * c)
    assert r.beta_sup == pytest.approx(expect, rel=1e-13)
    assert r.beta <= r.beta_sup and r.verify() and r.margin > 0
    # the optimal d-ratio of SPEC: d_Delta/d_M = (rho - delta a)/(beta b) at rho = 1 ... inverse
    assert r.d_scales[-1] == 1.0
    assert r.to_dict()["norm"] == "linf" and "StructuredLinfSearch(" in repr(r)


def brute_force_beta(N, rb, cb, s, grid):
    """Largest beta on a grid with some D on a grid making the scaled norm < 1 (k = 2 only)."""
    best = 0.0
    for beta in grid:
        for r in np.geomspace(1e-3, 1e3, 601):
            d = np.array([r, 1.0])
            col = np.empty(N.shape[1])
            row = np.empty(N.shape[0])
            for b in range(2):
                col[cb[b]] = ([*s, beta][b]) * d[b]
                row[rb[b]] = d[b]
            if np.max((N @ col) / row) < 1:
                best = max(best, beta)
                break
    return best


def test_linf_mimo_blocks_against_lp_and_brute_force():
    rng = np.random.default_rng(5)
    for _ in range(6):
        N = rng.uniform(0, 1, size=(5, 4)) ** 2
        rb, cb = [[0, 1], [2, 3, 4]], [[0, 1], [2, 3]]
        delta = float(rng.uniform(0.1, 0.6))
        per = structured_beta(N, rb, cb, [delta])
        if not per.certified:
            continue
        lp = structured_beta(N, rb, cb, [delta], method="lp")
        assert lp.beta_sup == pytest.approx(per.beta_sup, rel=1e-6)
        # SPEC: the largest 2x2 Perron root over row pairs (one row from each block)
        a = np.stack([N[:, [0, 1]].sum(1), N[:, [2, 3]].sum(1)], axis=1)
        pair = min((1 - delta * a[i, 0]) / (a[j, 1] * (1 - delta * a[i, 0])
                                            + delta * a[i, 1] * a[j, 0])
                   for i in rb[0] for j in rb[1])
        assert per.beta_sup == pytest.approx(pair, rel=1e-12)
        grid = np.linspace(0, 1.2 * per.beta_sup, 61)
        bf = brute_force_beta(N, rb, cb, [delta], grid)
        assert bf <= per.beta_sup and bf >= per.beta_sup - 1.3 * (grid[1] - grid[0])
        assert per.verify()


def test_linf_three_blocks_against_lp():
    rng = np.random.default_rng(9)
    for _ in range(8):
        N = rng.uniform(0, 1, size=(6, 5)) ** 3
        rb, cb = [[0], [1, 2], [3, 4, 5]], [[0, 1], [2], [3, 4]]
        s = rng.uniform(0.05, 0.5, size=2)
        per = structured_beta(N, rb, cb, s)
        lp = structured_beta(N, rb, cb, s, method="lp")
        assert lp.beta_sup == pytest.approx(per.beta_sup, rel=1e-6, abs=1e-9)
        if per.certified:
            assert per.verify() and per.scaled_norm < 1


def test_linf_not_certified_when_uncertainty_loop_fails():
    N = np.array([[0.6, 1.0], [1.0, 0.0]])
    r = structured_beta(N, [[0], [1]], [[0], [1]], [2.0])
    assert not r.certified and "uncertainty blocks alone" in r.reason and not r.verify()


def test_linf_structured_bad_input():
    N = np.ones((2, 2))
    with pytest.raises(DimensionError, match="must partition the indices 0..1"):
        structured_beta(N, [[0], [0]], [[0], [1]], [1.0])
    with pytest.raises(DimensionError, match="scales needs k - 1 = 1 bounds"):
        structured_beta(N, [[0], [1]], [[0], [1]], [1.0, 2.0])
    with pytest.raises(InputError, match="entrywise nonnegative"):
        structured_beta(-N, [[0], [1]], [[0], [1]], [1.0])
    with pytest.raises(InputError, match="method must be one of"):
        structured_beta(N, [[0], [1]], [[0], [1]], [1.0], method="simplex")
    with pytest.raises(InputError, match="N_lower must not exceed"):
        structured_beta(N, [[0], [1]], [[0], [1]], [1.0], N_lower=2 * N)


# ------------------------------------------------------------------- the FIR operator


def fir_operator(gains: np.ndarray, nx: int, H: int) -> np.ndarray:
    """Finite-horizon matrix of u_t = sum_i M_t^[i] w_{t-i} (w_s = 0 for s < 0)."""
    T, nu, _ = gains.shape
    Op = np.zeros((T * nu, T * nx))
    for t in range(T):
        for i in range(H):
            s = t - i
            if s >= 0:
                Op[t * nu:(t + 1) * nu, s * nx:(s + 1) * nx] = gains[t, :, i * nx:(i + 1) * nx]
    return Op


@pytest.mark.parametrize("nu, nx, H", [(1, 1, 1), (1, 1, 4), (2, 3, 2), (3, 2, 5)])
def test_fir_ltv_bound_holds_for_random_gains_and_inputs(nu, nx, H):
    rng = np.random.default_rng(nu * 100 + nx * 10 + H)
    T = 60
    gains = rng.normal(size=(T, nu, nx * H)) * rng.uniform(0.1, 2.0, size=(T, 1, 1))
    bound = fir_ltv_l2_bound(gains, H)
    Op = fir_operator(gains, nx, H)
    assert np.linalg.norm(Op, 2) <= bound * (1 + 1e-12)
    for _ in range(20):
        w = rng.normal(size=T * nx)
        assert np.linalg.norm(Op @ w) <= bound * np.linalg.norm(w) * (1 + 1e-12)


def test_fir_ltv_bound_is_tight_for_equal_taps():
    # nu = nx = 1, constant taps m: the LTI filter m sum_i z^-i has gain m H = sqrt(H) ||M||_2
    # (a finite section of the Toeplitz operator approaches its symbol's peak like 1/T^2)
    H, T = 4, 400
    gains = np.full((T, 1, H), 0.5)
    smax = np.linalg.norm(fir_operator(gains, 1, H), 2)
    assert smax <= fir_ltv_l2_bound(gains, H)
    assert smax == pytest.approx(fir_ltv_l2_bound(gains, H), rel=1e-3)


def test_fir_ltv_bound_bad_input():
    with pytest.raises(DimensionError, match="divisible by H = 2"):
        fir_ltv_l2_bound(np.ones((3, 1, 3)), 2)
    with pytest.raises(InputError, match="H must be an integer >= 1"):
        fir_ltv_l2_bound(np.ones((3, 1, 3)), 0)


# ---------------------------------------------------------------------------- soundness


def switching_unstable(loop, beta: float, max_len: int = 6) -> bool:
    """Some periodic switching of m_t in {-beta, +beta} has rho(product) >= 1 (nu = nx = 1)."""
    S = loop.system
    Bu = S.B[:, loop.input_slices["u_oco"]]
    Cw = S.C[loop.output_slices["w_hat"], :]
    mats = [S.A + beta * Bu @ Cw, S.A - beta * Bu @ Cw]
    for k in range(1, max_len + 1):
        for seq in itertools.product((0, 1), repeat=k):
            P = np.eye(S.A.shape[0])
            for j in seq:
                P = mats[j] @ P
            if max(abs(np.linalg.eigvals(P))) >= 1.0:
                return True
    return False


def away_from_zero(lo: float, hi: float) -> st.SearchStrategy[float]:
    # exactly nilpotent loops (a = pole = p = 0) trip norms.linf_induced_norm's tail bound
    # inside validate_certificate (reported); they are not what this property is about
    return st.floats(lo, hi).filter(lambda v: abs(v) > 1e-2)


@settings(max_examples=8, deadline=None)
@given(
    a=away_from_zero(-0.9, 0.97), b=st.floats(0.05, 1.0), pole=away_from_zero(-0.7, 0.8),
    p=away_from_zero(-0.8, 0.9), eps=st.floats(0.02, 0.6), c=st.floats(-1.0, 1.0),
)
def test_l2_certificate_survives_adversarial_gains(a, b, pole, p, eps, c):
    """Property: the l2-certified beta never exceeds the adversarial stability boundary."""
    K = (a - pole) / b
    lft = build_lft((a, b), K)
    raw = DiscreteSystem([[p]], [[1.0]], [[c]], [[1.0]])
    scale = eps / hinf_norm(raw).upper
    Delta = DiscreteSystem([[p]], [[1.0]], [[c * scale]], [[scale]])
    try:
        loop = closed_loop_with_delta(lft, Delta)
    except UnstableSystemError:
        return  # the baseline does not stabilise this true plant: nothing to certify
    cert = lmi_beta_search(lft, hinf_norm(Delta).upper, rtol=1e-4)
    if not cert.certified or cert.beta == 0.0:
        return
    beta = cert.beta
    assert not switching_unstable(loop, beta)  # memoryless switching, exact periodic test
    v = validate_certificate(lft, beta=beta, uncertainty=Delta, T=400, search_above=False,
                             n_random=6, n_periodic=4, max_products=256)
    assert v.passed


@pytest.mark.slow
def test_paper_certificates_below_simulated_boundaries():
    """Every certificate lies below the adversarial boundary and the OPGD simulator's one."""
    from robust_oco_cert import OCOController, beta_sweep

    for real in ("output", "scaled"):
        ex = lai_seiler(real)
        lft = ex.lft()
        loop = closed_loop_with_delta(lft, ex.Delta)
        w = fit_uncertainty_weight(ex.Delta)
        cert = lmi_beta_search(lft, 1.0, weight=w, rtol=1e-5)
        assert cert.certified
        assert not switching_unstable(loop, cert.beta, max_len=8)
        c = OCOController(ex.plant, ex.K, H=1, eta=ex.eta, Q=ex.Q, R=ex.R)
        sw = beta_sweep(c, [cert.beta], plants={"imperfect": ex.Delta}, T=3000)
        assert not sw.diverged.any()


# ---------------------------------------------------------------------------- bad input


def test_max_beta_l2_bad_input(paper):
    ex, delta, _ = paper
    lft = ex.lft()
    with pytest.raises(InputError, match="lft must be an Interconnection"):
        lmi_beta_search(ex, delta)
    with pytest.raises(InputError, match="delta_l2 must be nonnegative"):
        lmi_beta_search(lft, -1.0)
    with pytest.raises(DimensionError, match="blocks must be positive sizes that sum to nu = 1"):
        lmi_beta_search(lft, delta, blocks=[1, 1])
    with pytest.raises(DimensionError, match="one bound per block"):
        lmi_beta_search(lft, [1.0, 2.0])
    with pytest.raises(InputError, match="H must be an integer >= 1"):
        lmi_beta_search(lft, delta, H=0)
    with pytest.raises(InputError, match="solver must be one of"):
        lmi_beta_search(lft, delta, solver="MOSEK")
    with pytest.raises(DimensionError, match="weight must be nu x nu = 1 x 1"):
        lmi_beta_search(lft, 1.0, weight=np.eye(2))
    with pytest.raises(UnstableSystemError, match="weight W_Delta is not stable"):
        lmi_beta_search(lft, 1.0, weight=DiscreteSystem([[1.5]], [[1.0]], [[1.0]], [[1.0]]))
    with pytest.raises(InputError, match="beta must be positive"):
        scaled_norm_l2(lft, delta, 0.0)


def test_known_delta_l2_is_small_gain_on_T(paper):
    from robust_oco_cert import known_delta_beta

    ex, _, cert = paper
    kd = known_delta_beta(ex.lft(), ex.Delta, norm="l2")
    T = closed_loop_with_delta(ex.lft(), ex.Delta).T
    assert kd.beta * control_hinf_norm(T) < 1 <= kd.beta_upper * control_hinf_norm(T) * (1 + AGREE)
    assert cert.beta < kd.beta  # the norm-bounded class contains the true Delta
    assert kd.to_dict()["norm"] == "l2"
    with pytest.raises(UnstableSystemError, match="does not stabilise the true plant"):
        known_delta_beta(lai_seiler("unit").lft(), lai_seiler("unit").Delta, norm="l2")


def test_l2_certificates_are_thread_safe():
    # the KYP problem is cached per structure and shared between calls: threads solving it
    # with different scales must get the serial answers (regression, code review)
    from concurrent.futures import ThreadPoolExecutor

    lft = build_lft((0.9, 0.1), 0.15)
    deltas = [0.5, 1.0, 2.0, 3.0, 4.0, 5.0]
    serial = [lmi_beta_search(lft, d).beta for d in deltas]
    with ThreadPoolExecutor(3) as ex:
        threaded = list(ex.map(lambda d: lmi_beta_search(lft, d).beta, deltas))
    assert threaded == pytest.approx(serial, rel=1e-6)


# --------------------------------------------------------------------------------------------
# a failing SDP solver is our SolverError, never "not certified"; an infeasible status stays
# "no certificate here", and a "not certified" states only what hinf_norm proves


def _crashing_solve(self, *args, **kwargs):
    raise cp.error.SolverError("injected SDP crash")


def _l2_calls():
    lft = build_lft((0.9, 0.1), 0.15)
    return (lambda: lmi_beta_search(lft, 5.3),
            lambda: scaled_norm_l2(lft, 5.3, 0.5, rtol=1e-3))


def test_l2_solver_crash_is_our_error_not_not_certified(monkeypatch):
    calls = _l2_calls()
    monkeypatch.setattr(cp.Problem, "solve", _crashing_solve)
    for call in calls:
        with pytest.raises(SolverError, match="CLARABEL.*solver=") as info:
            call()
        assert isinstance(info.value.__cause__, cp.error.SolverError)


@pytest.mark.parametrize("status", [cp.SOLVER_ERROR, cp.USER_LIMIT, cp.UNBOUNDED, cp.INFEASIBLE])
def test_l2_unusable_or_false_status_is_our_error(status, monkeypatch, injectable_cvxpy_status):
    calls = _l2_calls()

    def fake(self, *args, **kwargs):
        self.injected_status = status

    monkeypatch.setattr(cp.Problem, "solve", fake)
    for call in calls:  # INFEASIBLE: delta ||P_pq||_inf = 0.69 < 1 is certified, D = I works
        with pytest.raises(SolverError, match="solver="):
            call()


def test_genuine_l2_not_certified_states_what_is_proven():
    ex = lai_seiler("scaled")  # delta ||P_pq||_inf = 1.446 >= 1
    cert = lmi_beta_search(ex.lft(), hinf_norm(ex.Delta).upper)
    assert not cert.certified and "certified lower bound" in cert.reason
    assert "1.44625" in cert.reason


# the certified hinf_norm bracket of the scaled system must have its lower end below the gamma
# the LMI check passed; a contradiction is a NumericalError, not a returned bracket
def test_scaled_norm_l2_checks_the_independent_bracket(monkeypatch):
    from robust_oco_cert import kyp as l2cert
    lft = build_lft((0.9, 0.1), 0.15)
    sn = scaled_norm_l2(lft, 5.3, 0.5, rtol=1e-3)
    assert sn.scaled_hinf.lower < sn.gamma and sn.independent_agree
    real = l2cert._hinf_loose

    def contradicting(S):  # as if the LMI check had passed a system of norm 1.5 gamma
        hb = real(S)
        return dataclasses.replace(hb, lower=1.5 * hb.lower, upper=1.5 * hb.upper)

    monkeypatch.setattr(l2cert, "_hinf_loose", contradicting)
    with pytest.raises(NumericalError, match="hinf_norm finds"):
        scaled_norm_l2(lft, 5.3, 0.5, rtol=1e-3)


# --------------------------------------------------------------------------------------------
# the structured l-inf LP: any status but optimal, a negative or NaN optimum is a SolverError


@pytest.mark.parametrize("status, value", [(cp.INFEASIBLE, None), (cp.OPTIMAL, -1.0)])
def test_structured_lp_status_other_than_optimal_is_a_solver_error(
        monkeypatch, injectable_cvxpy_status, status, value):
    def broken(self, *args, **kwargs):
        self.injected_status = status
        if value is not None:
            for v in self.variables():
                v.save_value(np.full(v.shape, value))

    monkeypatch.setattr(cp.Problem, "solve", broken)
    N = np.array([[0.1, 1.0], [1.0, 0.0]])
    with pytest.raises(SolverError, match="use method='perron'"):
        structured_beta(N, [[0], [1]], [[0], [1]], [1.0], method="lp")


def test_structured_lp_solver_name_is_checked_and_passed_on():
    N = np.array([[0.1, 1.0], [1.0, 0.0]])
    with pytest.raises(InputError, match="not installed"):
        structured_beta(N, [[0], [1]], [[0], [1]], [1.0], method="lp", solver="NOPE")
    with pytest.raises(InputError, match="solver must be"):
        structured_beta(N, [[0], [1]], [[0], [1]], [1.0], solver=3)
    lft = build_lft((0.9, 0.1), 0.15)
    r = max_beta(lft, 7.33, blocks=[1], method="lp", solver="clarabel")
    assert r.status == "certified" and r.certificate.verify()
    assert r.beta == pytest.approx(max_beta(lft, 7.33, blocks=[1]).beta, rel=1e-8)
