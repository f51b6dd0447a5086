"""Tests of robust_oco_cert.dscales: optimal D-scales and the largest beta, three ways (SPEC 4).

The three methods (Perron closed form, cvxpy LP/GP, bisection over the interval test) are each
other's tests; on top of that every answer is checked against references that share no code
with the module:

``closed form``
    The Perron closed form of Theorem 2: for SISO blocks ``N = [[a, b], [c, e]]``,
    ``beta* = (1 - delta a) / (e (1 - delta a) + delta b c)``. For the one-step estimator and a
    first-order plant ``a = |K B| / (1 - |A - B K|)``, ``b = 1 + a``, ``c = |B|``, ``e = 0``
    (impulse responses of ``p <- q = -K B z^-1 / (1 - (A - BK) z^-1)``, ``p <- u_oco = 1 +``
    that, ``w_hat <- q = B z^-1`` and ``w_hat <- u_oco = 0``).
``long horizon``
    ``N`` summed from the impulse response of ``P11`` over a horizon with ``rho^n < 1e-18``
    (:func:`truth_N`), not from :mod:`robust_oco_cert.norms`.
``definition / grid``
    The scaled norm of eq. (P11til) formed literally (``diag(I/d1, I/d2) h[k] diag(d1 delta I,
    d2 beta I)``, absolute values summed over ``k``, max row sum) and minimised over a log grid
    of ``s = d1/d2``; the largest beta on a beta grid (:func:`grid_beta`).
``bisection afresh``
    :func:`beta_star`: the largest beta for a given ``N`` by bisection, written here from the
    definition of the scaled row sums (not the module's interval code).
"""

from __future__ import annotations

import math

import control
import cvxpy
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from robust_oco_cert import (
    InputError,
    SolverError,
    build_lft,
    certify,
    lai_seiler,
    linf_induced_norm,
    markov,
    max_beta,
)
from robust_oco_cert.certificate import CERTIFIED, NOT_CERTIFIED
from robust_oco_cert.dscales import (
    DEFAULT_STRICTNESS,
    DSCALE_METHODS,
    best_scale,
    block_sums,
    largest_beta_from_sums,
    scaled_norm,
    scaled_row_sums,
)
from robust_oco_cert.exceptions import NumericalError
from robust_oco_cert.search import BETA_CAP
from robust_oco_cert.selfcheck import theorem2_beta

#: Agreement of the three methods (the issue's requirement).
AGREE_RTOL = 1e-8
#: Slack for floating-point comparisons of quantities computed along different paths.
FP_RTOL = 1e-12
#: The paper's ||Delta||_1 = ||F - 1||_1 = 1 + ||F||_1 (F strictly proper; the l-inf norm
#: reference values).
PAPER_DELTA = 7.3273234326
#: The Perron closed form of Theorem 2 with a = 0.015/0.115, b = 1 + a, c = 0.1, e = 0
#: (strict "< 1").
PAPER_BETA = (1 - PAPER_DELTA * 0.015 / 0.115) / (PAPER_DELTA * (1 + 0.015 / 0.115) * 0.1)
#: The same with the default strictness, rows <= one = 1 - eps: beta* = one (one - delta a) /
#: (delta b c); eps shifts it by eps / (1 - delta a) = 2.3e-8 relative here.
ONE = 1 - DEFAULT_STRICTNESS
PAPER_BETA_EPS = ONE * (ONE - PAPER_DELTA * 0.015 / 0.115) / (
    PAPER_DELTA * (1 + 0.015 / 0.115) * 0.1)

SETTINGS = settings(max_examples=25, deadline=None,
                    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
#: For properties that call the cvxpy LP/GP on every example (about 30-100 ms each).
SOLVER_SETTINGS = settings(SETTINGS, max_examples=12)


# ---------------------------------------------------------------------------------------------
# independent references (shared with test_certify.py)


def random_interconnection(seed: int, nx: int, nu: int, *, zero_column: bool = False,
                           rho_max: float = 0.97):
    """Random plant, LQR baseline from python-control, one-step estimator; ``None`` if rejected.

    ``zero_column`` zeroes the last column of ``B`` (an input with no effect: ``N`` then has zero
    columns, the Perron matrix is reducible); ``A`` is then made stable so ``(A, B)`` stays
    stabilisable.
    """
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(nx, nx))
    radius = rng.uniform(0.2, 0.9) if zero_column else rng.uniform(0.3, 1.3)
    A *= radius / max(float(np.max(np.abs(np.linalg.eigvals(A)))), 1e-3)
    B = rng.normal(size=(nx, nu))
    if zero_column:
        B[:, -1] = 0.0
    try:
        K, _, _ = control.dlqr(A, B, np.eye(nx), np.eye(nu))
    except Exception:  # python-control raises several types for non-stabilisable data
        return None
    lft = build_lft((A, B), np.asarray(K))
    if lft.spectral_radius > rho_max:
        return None
    return lft


def truth_N(lft) -> np.ndarray:
    """``N_ij = sum_k |h_ij[k]|`` of ``P11`` over a horizon with ``rho^n <= 1e-18``."""
    rho = max(lft.spectral_radius, 1e-3)
    n = int(math.ceil(math.log(1e-18) / math.log(rho))) + 400
    h = markov(lft.P11, n)
    assert np.abs(h[-50:]).max() <= 1e-16 * max(np.abs(h).max(), 1.0)  # tail is negligible
    return np.abs(h).sum(axis=0)


def beta_star(N: np.ndarray, nu: int, delta: float, eps: float = 0.0) -> float:
    """Largest beta with ``min_s max_i (scaled row i) <= 1 - eps``, by bisection (written afresh).

    Row ``i`` of ``p`` is ``delta a_i + beta b_i / s``, row ``k`` of ``w_hat`` is
    ``delta a_k s + beta b_k`` (``a``, ``b`` the row sums over the q / u_oco columns): ``s`` must
    be at least every ``beta b_i / (one - delta a_i)`` and at most every
    ``(one - beta b_k) / (delta a_k)``.
    """
    one = 1.0 - eps
    a, b = N[:, :nu].sum(axis=1), N[:, nu:].sum(axis=1)
    if np.any(delta * a[:nu] >= one):
        return math.nan

    def ok(beta: float) -> bool:
        if np.any(beta * b[nu:] > one):
            return False
        lo = max(beta * b[i] / (one - delta * a[i]) for i in range(nu))
        his = [(one - beta * b[k]) / (delta * a[k]) for k in range(nu, len(a))
               if delta * a[k] > 0]
        return lo <= min(his, default=math.inf)

    hi = 1.0
    while ok(hi):
        hi *= 2
        if hi > 1e300:
            return math.inf
    lo = 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def scaled_norm_by_definition(h: np.ndarray, nu: int, delta: float, beta: float,
                              s: float) -> float:
    """Eq. (P11til) literally: scale every Markov parameter ``h[k]`` of ``P11``, sum, max row."""
    ny = h.shape[1]
    d1, d2 = s, 1.0
    left = np.diag(np.r_[np.full(nu, 1 / d1), np.full(ny - nu, 1 / d2)])
    right = np.diag(np.r_[np.full(nu, d1 * delta), np.full(nu, d2 * beta)])
    scaled = left @ h @ right  # broadcast over k
    return float(np.abs(scaled).sum(axis=0).sum(axis=1).max())


def _grid_norms(Nt: np.ndarray, nu: int, delta: float, beta: float,
                s: np.ndarray) -> np.ndarray:
    """Scaled norms for every ``s`` in a grid, from ``Nt = sum_k |h[k]|``.

    ``sum_k |L h[k] R| = L (sum_k |h[k]|) R`` for positive diagonal ``L, R``, so this is the
    definition evaluated for a whole grid at once (:func:`scaled_norm_by_definition` is checked
    against it).
    """
    ny = Nt.shape[0]
    left = np.where(np.arange(ny) < nu, 1.0, 0.0)[None, :] / s[:, None] \
        + np.where(np.arange(ny) < nu, 0.0, 1.0)[None, :]
    right = np.where(np.arange(2 * nu) < nu, delta, 0.0)[None, :] * s[:, None] \
        + np.where(np.arange(2 * nu) < nu, 0.0, beta)[None, :]
    return (left[:, :, None] * Nt[None] * right[:, None, :]).sum(axis=2).max(axis=1)


def grid_min_norm(Nt: np.ndarray, nu: int, delta: float, beta: float) -> tuple[float, float]:
    """``min`` of the scaled norm over a log grid of ``s`` (4001 points, then 2001 around the best).

    The scaled norm is quasi-convex in ``log s`` (max of monotone functions), so refining around
    the best coarse point is valid; the fine grid ratio is about ``1 + 1.4e-5``.
    """
    coarse = np.logspace(-6, 6, 4001)
    k = int(np.argmin(_grid_norms(Nt, nu, delta, beta, coarse)))
    fine = np.logspace(math.log10(coarse[max(k - 2, 0)]),
                       math.log10(coarse[min(k + 2, coarse.size - 1)]), 2001)
    v = _grid_norms(Nt, nu, delta, beta, fine)
    j = int(np.argmin(v))
    return float(v[j]), float(fine[j])


def grid_beta(Nt: np.ndarray, nu: int, delta: float, beta_max: float,
              n: int = 400) -> tuple[float, float]:
    """Largest beta on ``linspace(0, beta_max, n + 1)`` with grid-min scaled norm ``< 1``.

    Every scaled row is nondecreasing in beta, so "passes" is monotone along the beta grid and a
    binary search over the grid indices finds the same point as scanning all of them.
    """
    betas = np.linspace(0.0, beta_max, n + 1)
    lo, hi = -1, n + 1  # invariant: betas[lo] passes (lo = -1: none known), betas[hi] fails
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if grid_min_norm(Nt, nu, delta, betas[mid])[0] < 1.0:
            lo = mid
        else:
            hi = mid
    return (float(betas[lo]) if lo >= 0 else math.nan), beta_max / n


def closed_form_siso(N: np.ndarray, delta: float, eps: float = 0.0) -> float:
    """The Perron closed form of Theorem 2.

    ``beta* = (1 - delta a) / (e (1 - delta a) + delta b c)``.

    With rows ``<= one = 1 - eps`` instead of ``< 1`` (the module's ``strictness``) the same
    derivation gives ``one (one - delta a) / (e (one - delta a) + delta b c)``.
    """
    (a, b), (c, e) = N
    one = 1.0 - eps
    return one * (one - delta * a) / (e * (one - delta * a) + delta * b * c)


def _all_methods(lft, delta, **kw):
    return {m: max_beta(lft, delta, method=m, **kw) for m in DSCALE_METHODS}


def _assert_agree(results, rtol=AGREE_RTOL):
    ref = results["perron"]
    for m, r in results.items():
        assert r.status == ref.status, (m, r.status, r.reason, ref.status, ref.reason)
        if ref.status == CERTIFIED:
            assert r.beta == pytest.approx(ref.beta, rel=rtol), m
            assert r.certificate is not None and r.certificate.verify(recompute_norms=False)
        else:
            assert math.isnan(r.beta) and r.certificate is None


# ---------------------------------------------------------------------------------------------
# the paper's example


def test_paper_example_three_methods_agree_with_closed_form():
    lft = lai_seiler().lft()
    res = _all_methods(lft, PAPER_DELTA)
    _assert_agree(res)
    for r in res.values():
        assert r.status == CERTIFIED and r.reason == ""
        # certified from upper bounds: at most the closed form, and within the norm rtol of it
        assert r.beta <= PAPER_BETA_EPS * (1 + FP_RTOL) < PAPER_BETA
        assert r.beta == pytest.approx(PAPER_BETA_EPS, rel=1e-9)
        assert r.beta < PAPER_BETA <= r.beta_upper  # the bracket holds the strict sup
        assert set(r.binding_rows) == {"p[0]", "w_hat[0]"}
    assert round(res["perron"].beta, 6) == 0.053437  # the number in the docs


def test_paper_example_closed_form_with_the_bounds_used():
    """The SPEC 2x2 formula applied to N_upper is what max_beta returns (to the 1e-9 strictness)."""
    lft = lai_seiler().lft()
    nb = linf_induced_norm(lft.P11)
    want = closed_form_siso(nb.entrywise_upper, PAPER_DELTA, DEFAULT_STRICTNESS)
    for m in DSCALE_METHODS:
        got = max_beta(lft, PAPER_DELTA, method=m, norm_bound=nb).beta
        assert got == pytest.approx(want, rel=1e-10)
        assert got <= want * (1 + FP_RTOL)


@pytest.mark.parametrize("realization", ["scaled", "unit"])
def test_paper_realizations_with_no_certifiable_beta(realization):
    # delta a = 7.327 * K B / (1 - (A - B K)) = 1.998 (scaled), 4.40 (unit): >= 1
    lft = lai_seiler(realization).lft()
    for r in _all_methods(lft, PAPER_DELTA).values():
        assert r.status == NOT_CERTIFIED
        assert "no beta >= 0 is certifiable" in r.reason and "p[0]" in r.reason
        assert math.isnan(r.beta) and r.certificate is None


# ---------------------------------------------------------------------------------------------
# SISO closed form


@SOLVER_SETTINGS
@given(a=st.floats(-1.5, 1.5), b=st.floats(0.05, 2.0), k=st.floats(-3.0, 3.0),
       frac=st.floats(0.05, 0.99))
def test_siso_closed_form_matches_max_beta(a, b, k, frac):
    acl = a - b * k
    assume(abs(acl) < 0.95)
    lft = build_lft((a, b), k)
    kb = abs(k * b) / (1 - abs(acl))
    exact = np.array([[kb, 1 + kb], [abs(b), 0.0]])  # closed form of the module docstring
    assume(kb > 1e-3)
    delta = frac / kb
    want = closed_form_siso(exact, delta)  # exact N, strict "< 1": the true sup
    want_eps = closed_form_siso(exact, delta, DEFAULT_STRICTNESS)
    nb = linf_induced_norm(lft.P11)
    np.testing.assert_allclose(nb.entrywise_upper, exact, rtol=1e-8, atol=1e-9 * exact.max())
    res = _all_methods(lft, delta, norm_bound=nb)
    _assert_agree(res)
    for r in res.values():
        assert r.beta <= want * (1 + FP_RTOL)  # sound: never above the exact closed form
        # the norm rtol 1e-9 on a becomes 1e-9 / (1 - delta a) on beta
        assert r.beta == pytest.approx(want_eps, rel=max(1e-8, 3e-9 / (1 - frac)))
        assert r.beta == pytest.approx(
            closed_form_siso(nb.entrywise_upper, delta, DEFAULT_STRICTNESS), rel=1e-10)


# ---------------------------------------------------------------------------------------------
# random MIMO interconnections


@SOLVER_SETTINGS
@given(seed=st.integers(0, 2**32 - 1), nx=st.integers(2, 5), nu=st.integers(2, 3),
       frac=st.floats(0.0, 1.3), zero_column=st.booleans())
def test_random_mimo_three_methods_agree(seed, nx, nu, frac, zero_column):
    lft = random_interconnection(seed, nx, nu, zero_column=zero_column)
    assume(lft is not None)
    nb = linf_induced_norm(lft.P11)
    bs = block_sums(nb.entrywise_upper, nu)
    delta = frac / float(bs.a1.max())  # frac >= 1: nothing certifiable
    res = _all_methods(lft, delta, norm_bound=nb)
    _assert_agree(res)
    if frac >= 1:
        assert res["perron"].status == NOT_CERTIFIED
        assert "no beta >= 0 is certifiable" in res["perron"].reason
        return
    for r in res.values():
        assert r.status == CERTIFIED and r.beta > 0
        assert r.beta <= r.beta_upper * (1 + FP_RTOL)
        s = r.d_scales[0] / r.d_scales[1]
        assert scaled_norm(bs, delta, r.beta, s) <= 1 - DEFAULT_STRICTNESS + FP_RTOL
        assert r.binding_rows  # some row is at the optimum


def test_zero_column_of_B_gives_zero_columns_in_N():
    lft = None
    seed = 0
    while lft is None:
        seed += 1
        lft = random_interconnection(seed, 3, 2, zero_column=True)
    N = linf_induced_norm(lft.P11).entrywise_upper
    nu = 2
    # the q column of the dead input reaches nothing; its u_oco column reaches only p[1] (= I)
    assert np.all(N[:, nu - 1] <= 1e-12)
    assert N[nu - 1, 2 * nu - 1] == pytest.approx(1.0, rel=1e-9)
    assert np.all(np.delete(N[:, 2 * nu - 1], nu - 1) <= 1e-12)
    delta = 0.5 / float(block_sums(N, nu).a1.max())
    _assert_agree(_all_methods(lft, delta))


@pytest.mark.parametrize("case", ["paper", "mimo"])
def test_delta_zero_is_reducible_and_methods_agree(case):
    # delta = 0: the q columns drop out of the scaled matrix (reducible); beta* = 1 / max b2,
    # with b2 the upper bound of the w_hat <- u_oco block. With the one-step estimator that block
    # is a structural zero, certified exactly 0, so beta* = inf and the cap BETA_CAP is
    # certified; the top of the bracket (lower bounds, b2 = 0) is infinite.
    lft = lai_seiler().lft() if case == "paper" else random_interconnection(3, 4, 2)
    nb = linf_induced_norm(lft.P11)
    res = _all_methods(lft, 0.0, norm_bound=nb)
    _assert_agree(res)
    b2max = block_sums(nb.entrywise_upper, lft.nu).b2.max()
    assert b2max == 0.0
    for r in res.values():
        assert r.status == CERTIFIED
        assert r.beta == BETA_CAP
        assert r.beta_upper == math.inf
        assert r.certificate.verify()


def test_nothing_certifiable_is_a_result_not_an_exception():
    lft = lai_seiler().lft()
    a = float(linf_induced_norm(lft.P11).entrywise_upper[0, 0])
    for delta in (1 / a, 1 / a * (1 + 1e-6), 100.0):
        for r in _all_methods(lft, delta).values():
            assert r.status == NOT_CERTIFIED and math.isnan(r.beta)
            assert "delta * a = " in r.reason and "gain of P11 from q" in r.reason
            assert "to p[0] (the plant input)" in r.reason
            assert r.to_dict()["certificate"] is None
    # just below the threshold something (small) is certified
    assert max_beta(lft, 0.999 / a).status == CERTIFIED


# ---------------------------------------------------------------------------------------------
# raw N (reducible patterns the interconnection cannot produce)


@st.composite
def raw_N(draw):
    nu = draw(st.integers(1, 3))
    nx = draw(st.integers(1, 3))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    N = rng.uniform(0, 2, size=(nu + nx, 2 * nu)) * (rng.uniform(size=(nu + nx, 2 * nu)) < 0.6)
    pattern = draw(st.sampled_from(["none", "b2=0", "b1=0", "tiny b2", "a2=0"]))
    if pattern == "b2=0":
        N[nu:, nu:] = 0
    elif pattern == "b1=0":
        N[:nu, nu:] = 0
    elif pattern == "tiny b2":
        N[nu:, nu:] *= 1e-12
    elif pattern == "a2=0":
        N[nu:, :nu] = 0
    return N, nu


@SETTINGS
@given(case=raw_N(), frac=st.just(0.0) | st.floats(1e-9, 0.99), zero_delta=st.booleans())
def test_raw_N_largest_beta_agrees_and_is_optimal(case, frac, zero_delta):
    N, nu = case
    bs = block_sums(N, nu)
    delta = 0.0 if zero_delta else frac / max(float(bs.a1.max()), 1e-9)
    out = {m: largest_beta_from_sums(bs, delta, method=m) for m in DSCALE_METHODS}
    want = beta_star(N, nu, delta, DEFAULT_STRICTNESS)
    for _m, (beta, s, reason) in out.items():
        if want == math.inf:
            assert beta == math.inf and "every beta" in reason
            continue
        assert beta == pytest.approx(out["perron"][0], rel=AGREE_RTOL)
        assert beta <= want * (1 + FP_RTOL)
        assert beta == pytest.approx(want, rel=1e-9)
        assert 0 < s < math.inf
        assert scaled_norm(bs, delta, beta, s) <= 1 - DEFAULT_STRICTNESS + FP_RTOL


@SETTINGS
@given(case=raw_N(), delta=st.just(0.0) | st.floats(1e-6, 2.0),
       beta=st.just(0.0) | st.floats(1e-6, 3.0))  # subnormal delta, beta: not meaningful
def test_raw_N_best_scale_agrees_with_a_grid(case, delta, beta):
    N, nu = case
    bs = block_sums(N, nu)
    grid, _ = grid_min_norm(N, nu, delta, beta)
    at_one = scaled_norm(bs, delta, beta, 1.0)
    for m in ("perron", "bisection"):
        s, val = best_scale(bs, delta, beta, method=m)
        assert 0 < s < math.inf
        assert val == scaled_norm(bs, delta, beta, s)  # recomputed, not a solver's claim
        assert val <= grid * (1 + 1e-9) + 1e-12 * at_one  # at least as good as the grid


@SOLVER_SETTINGS
@given(seed=st.integers(0, 2**32 - 1), nx=st.integers(2, 4), nu=st.integers(2, 3),
       frac=st.floats(0.0, 0.99), beta=st.floats(0.0, 5.0))
def test_best_scale_three_methods_agree_on_interconnections(seed, nx, nu, frac, beta):
    lft = random_interconnection(seed, nx, nu)
    assume(lft is not None)
    bs = block_sums(linf_induced_norm(lft.P11).entrywise_upper, nu)
    delta = frac / float(bs.a1.max())
    vals = {m: best_scale(bs, delta, beta, method=m) for m in DSCALE_METHODS}
    ref = vals["perron"][1]
    for m, (s, val) in vals.items():
        assert val == pytest.approx(ref, rel=AGREE_RTOL), m
        assert val == pytest.approx(scaled_norm(bs, delta, beta, s), rel=0)
    # the Perron value really is the infimum: a grid does not beat it
    grid, _ = grid_min_norm(linf_induced_norm(lft.P11).entrywise_upper, nu, delta, beta)
    assert ref <= grid * (1 + 1e-12)


def test_best_scale_when_the_infimum_is_not_attained():
    # b2 = 0 and delta = 0: every row is beta b1 / s -> 0 as s -> inf (infimum 0, not attained)
    N = np.array([[0.3, 1.5], [0.2, 0.0]])
    bs = block_sums(N, 1)
    # the geometric program keeps s in [1e-100, 1e100] (it used to run off to s = inf, or
    # report "unbounded"), so it answers like the solver-free methods
    for m in DSCALE_METHODS:
        s, val = best_scale(bs, 0.0, 2.0, method=m)
        assert math.isfinite(s) and 0 <= val <= 1e-12 * scaled_norm(bs, 0.0, 2.0, 1.0)
    # no row depends on s at all (beta = 0, no w_hat <- q): any s is best, s = 1 is returned
    N0 = np.array([[0.3, 1.5], [0.0, 0.0]])
    for m in DSCALE_METHODS:
        s, val = best_scale(block_sums(N0, 1), 1.0, 0.0, method=m)
        assert val == pytest.approx(0.3) and 0 < s < math.inf


def test_delta_zero_certifies_every_beta_up_to_the_cap():
    # delta = 0 and N_{w_hat, u} = 0 (the one-step estimator): the infimum over s is 0 for every
    # beta, so certify() at any beta below max_beta's cap agrees with it; it used to aim at
    # 1e-12 times the norm at s = 1, above 1 once beta N_pu > 1e12 (found by the soundness
    # campaign, flexible structure field#8, beta = 5.06e11)
    lft = lai_seiler().lft()
    nb = linf_induced_norm(lft.P11)
    bs = block_sums(nb.entrywise_upper, 1)
    for beta in (1.0, 5.06e11, 1e12):
        for m in ("perron", "bisection"):
            s, val = best_scale(bs, 0.0, beta, method=m)
            assert 0 < s < math.inf and val <= 1e-12
        assert certify(lft, 0.0, beta, norm_bound=nb).certified


def test_best_scale_with_subnormal_beta_is_finite():
    # delta = 0, beta = 5e-324: the interval endpoints underflow; the scale must stay in (0, inf)
    nb = linf_induced_norm(lai_seiler().lft().P11)
    bs = block_sums(nb.entrywise_upper, 1)
    for m in ("perron", "bisection"):
        s, val = best_scale(bs, 0.0, 5e-324, method=m)
        assert 0 < s < math.inf and val < 1e-300


# ---------------------------------------------------------------------------------------------
# independent brute force over s and beta


def _grid_case(case):
    if case == "paper":
        return lai_seiler().lft(), PAPER_DELTA
    seed, nx, nu, frac = case
    lft = random_interconnection(seed, nx, nu)
    assert lft is not None
    a1 = linf_induced_norm(lft.P11).entrywise_upper[:nu, :nu].sum(axis=1).max()
    return lft, frac / a1


@pytest.mark.parametrize("case", ["paper", (11, 2, 1, 0.6), (5, 3, 2, 0.4), (8, 2, 2, 0.85)])
def test_max_beta_against_brute_force_grid(case):
    lft, delta = _grid_case(case)
    nu = lft.nu
    rho = max(lft.spectral_radius, 1e-3)
    h = markov(lft.P11, int(math.ceil(math.log(1e-18) / math.log(rho))) + 400)
    Nt = np.abs(h).sum(axis=0)
    res = max_beta(lft, delta)
    assert res.status == CERTIFIED
    # the grid evaluation is the definition (checked at a few scales)
    for s in (0.01, 1.0, res.d_scales[0], 250.0):
        assert _grid_norms(Nt, nu, delta, res.beta, np.array([s]))[0] == pytest.approx(
            scaled_norm_by_definition(h, nu, delta, res.beta, s), rel=FP_RTOL)
    # (a) the certified beta is certified by some s on the grid, up to the grid resolution
    best, _ = grid_min_norm(Nt, nu, delta, res.beta)
    assert best <= 1 + 2e-5
    # ... and at the returned scale exactly, from the definition, with the true N
    assert scaled_norm_by_definition(h, nu, delta, res.beta, res.d_scales[0]) < 1
    # (b) the grid optimum does not exceed it by more than the grid resolution
    b_grid, step = grid_beta(Nt, nu, delta, 2 * res.beta)
    assert b_grid <= res.beta * (1 + 1e-6)
    assert b_grid >= res.beta - 2 * step


# ---------------------------------------------------------------------------------------------
# options and edge cases


def test_tiny_strictness_still_certifies():
    # strictness 1e-300 gives one = 1.0 exactly: the rounding margin of the check fails at the
    # optimum and max_beta must step back (by at least 2 ulp per step, not by 1e-300)
    lft = lai_seiler().lft()
    r = max_beta(lft, PAPER_DELTA, strictness=1e-300)
    assert r.status == CERTIFIED and r.beta > 0
    assert r.beta == pytest.approx(PAPER_BETA, rel=1e-9)
    assert r.certificate.verify()


def test_large_strictness_is_respected():
    lft = lai_seiler().lft()
    r = max_beta(lft, 1.0, strictness=0.5)
    assert r.certificate.scaled_norm_upper <= 0.5 * (1 + 1e-12)
    assert r.beta < max_beta(lft, 1.0).beta


def test_scaled_row_sums_layout_and_inf_convention():
    N = np.array([[0.1, 1.1], [0.2, 0.0]])  # rows p, w_hat; columns q, u_oco
    bs = block_sums(N, 1)
    np.testing.assert_allclose(scaled_row_sums(bs, 2.0, 3.0, 4.0), [0.2 + 3.3 / 4, 0.4 * 4])
    assert scaled_row_sums(bs, 2.0, math.inf, 4.0)[1] == pytest.approx(1.6)  # 0 * inf = 0


def test_block_sums_rejects_bad_N():
    with pytest.raises(InputError, match=r"shape \(nu \+ nx, 2 nu\)"):
        block_sums(np.ones((2, 3)), 1)
    with pytest.raises(InputError, match=r"shape \(nu \+ nx, 2 nu\)"):
        block_sums(np.ones((1, 2)), 1)  # no w_hat row
    with pytest.raises(InputError, match="nonnegative"):
        block_sums(-np.ones((2, 2)), 1)
    with pytest.raises(InputError, match="finite"):
        block_sums(np.array([[np.nan, 1.0], [0.0, 0.0]]), 1)


def test_dscales_bad_options():
    bs = block_sums(np.array([[0.1, 1.1], [0.2, 0.0]]), 1)
    with pytest.raises(InputError, match="method must be one of"):
        largest_beta_from_sums(bs, 1.0, method="simplex")
    with pytest.raises(InputError, match="method must be one of"):
        best_scale(bs, 1.0, 1.0, method="simplex")
    with pytest.raises(InputError, match="delta must be nonnegative"):
        largest_beta_from_sums(bs, -1.0)
    with pytest.raises(InputError, match="beta must be nonnegative"):
        best_scale(bs, 1.0, -1.0)
    with pytest.raises(InputError, match="delta must be a real number; found NaN"):
        best_scale(bs, math.nan, 1.0)
    with pytest.raises(InputError, match="solver 'NOPE' is not installed"):
        largest_beta_from_sums(bs, 1.0, method="lp", solver="NOPE")
    with pytest.raises(InputError, match="solver must be a cvxpy solver name or None"):
        largest_beta_from_sums(bs, 1.0, method="lp", solver=3)
    # solver names are case-insensitive, like cvxpy's own
    assert largest_beta_from_sums(bs, 1.0, method="lp", solver="clarabel")[0] == pytest.approx(
        largest_beta_from_sums(bs, 1.0)[0], rel=AGREE_RTOL)


def test_unverifiable_method_answer_raises(monkeypatch):
    import robust_oco_cert.dscales as ds

    bs = block_sums(np.array([[0.1, 1.1], [0.2, 0.0]]), 1)
    monkeypatch.setattr(ds, "_lp_beta", lambda *a: 2 * ds.perron_beta(*a[:3]))
    with pytest.raises(SolverError, match="fails the exact Theorem 2 interval test"):
        largest_beta_from_sums(bs, 1.0, method="lp")
    monkeypatch.setattr(ds, "perron_beta", lambda *a: 10.0)
    with pytest.raises(NumericalError, match="method 'perron' returned beta = 10.0"):
        largest_beta_from_sums(bs, 1.0, method="perron")


# --------------------------------------------------------------------------------------------
# degenerate Perron matrices and a solver that misbehaves


def _patterns(shape: tuple[int, int]):
    rng = np.random.default_rng(0)
    base = rng.uniform(0.1, 1.0, shape)
    n = shape[0] * shape[1]
    for mask in range(2**n):
        bits = np.array([(mask >> k) & 1 for k in range(n)], dtype=bool).reshape(shape)
        yield np.where(bits, base, 0.0)


@pytest.mark.parametrize("shape, nu", [((2, 2), 1), ((3, 4), 2)])
def test_reducible_perron_matrices_all_zero_patterns(shape, nu):
    # zero rows/columns make the 2x2 Perron matrices reducible (the optimum is only
    # approached): every method must still agree with the independent closed form, and the
    # (beta, s) it returns must pass the scaled test exactly
    eps = 1e-9
    for N in _patterns(shape) if shape == (2, 2) else list(_patterns(shape))[::37]:
        bs = block_sums(N, nu)
        for delta in (0.0, 0.5 / max(float(bs.a1.max(initial=0.0)), 1.0)):
            truth = theorem2_beta(N, nu, delta, eps)
            for method in DSCALE_METHODS:
                try:
                    beta, s, reason = largest_beta_from_sums(bs, delta, method=method,
                                                             strictness=eps)
                except SolverError as exc:
                    assert method == "lp", (N, exc)
                    continue
                if math.isnan(truth) or math.isinf(truth):
                    assert (math.isnan(beta) and math.isnan(truth)) or (
                        math.isinf(beta) and math.isinf(truth)), (N, delta, method, beta)
                    continue
                assert math.isclose(beta, truth, rel_tol=1e-6), (N, delta, method, beta, truth)
                rows = np.concatenate([delta * bs.a1 + beta * bs.b1 / s,
                                       delta * bs.a2 * s + beta * bs.b2])
                assert rows.max() <= (1 - eps) * (1 + 1e-12), (N, delta, method)


def test_gp_scale_stays_finite_when_the_best_scale_is_only_approached():
    # source: N_upper of a lightly damped campaign case at delta = 0, where the best scale is
    # only approached (s -> inf): the geometric program keeps s in [1e-100, 1e100] and agrees
    # with the Perron closed form
    N = np.array([[53.162806889649424, 54.162806889649424],
                  [0.9034511444216334, 5.910326913868498e-07],
                  [0.2811375133425051, 5.91032690554004e-07]])
    bs = block_sums(N, 1)
    for beta in (564356.5307644221, 1e5, 1e3):
        s, val = best_scale(bs, 0.0, beta, method="lp")
        ref_s, ref = best_scale(bs, 0.0, beta, method="perron")
        assert 0 < s < math.inf and val == pytest.approx(ref, rel=1e-6)


def test_a_negative_scale_behind_the_solver_guard_never_certifies(monkeypatch):
    from robust_oco_cert import certify, dscales

    monkeypatch.setattr(dscales, "_gp_scale", lambda *args: -1.0)
    c = certify(build_lft((0.9, 0.1), 0.15), 1.0, 100.0, method="lp")
    assert not c.certified and not c.verify()


@pytest.mark.skipif("OSQP" not in cvxpy.installed_solvers(), reason="needs OSQP")
def test_a_solver_that_cannot_solve_the_gp_is_named_as_such():
    # OSQP is installed but cannot solve a geometric program: cvxpy's "not installed" would
    # mislead, the error says which problem class it cannot solve
    from robust_oco_cert import certify

    with pytest.raises(SolverError, match="installed but cannot solve this problem "
                                          r"class \(a geometric program") as info:
        certify(build_lft((0.9, 0.1), 0.15), 1.0, 1.0, method="lp", solver="OSQP")
    assert "not installed" not in str(info.value)
    assert isinstance(info.value.__cause__, cvxpy.error.SolverError)
