"""Optimal D-scales for the scaled small-gain test (Theorem 2) in the induced l-inf norm.

Everything here works on the nonnegative matrix ``N`` of entrywise l1 norms of ``P11``
(rows ``[p; w_hat]`` = blocks ``R1, R2``, columns ``[q; u_oco]`` = blocks ``C1, C2``).
With block-scalar D-scales ``diag(d1 I, d2 I)`` only ``s = d1/d2`` matters and, with
``a_i = sum_{j in C1} N_ij`` and ``b_i = sum_{j in C2} N_ij`` (SPEC section 4),

* row ``i in R1`` of the scaled norm is ``delta a_i + beta b_i / s``;
* row ``i in R2`` is ``delta a_i s + beta b_i``.

Three independent solutions are provided, and the tests check that they agree:

``perron``
    Closed form. For fixed ``beta`` the optimum over ``s`` is the largest Perron root of the
    2x2 matrices ``[[delta a_i, beta b_i], [delta a_k, beta b_k]]`` over row pairs
    ``i in R1, k in R2`` (Collatz-Wielandt); the largest ``beta`` is
    ``alpha (1 - eps) / max_{k in R2}(alpha b_k + delta a_k)`` with
    ``alpha = min_{i in R1} (1 - eps - delta a_i) / b_i``.
``lp``
    cvxpy: the linear program of SPEC section 4 for the largest ``beta``; a geometric
    program (``gp=True``) for the best ``s`` at fixed ``beta``.
``bisection``
    Bisection on ``beta`` over the exact feasibility test of Theorem 2 for fixed ``beta``:
    ``s`` must lie in ``(max_{R1} beta b_i / (1 - eps - delta a_i), min_{R2} (1 - eps - beta
    b_k) / (delta a_k))``, an interval whose emptiness is decided without a solver.

``eps`` (``strictness``) turns Theorem 2's strict inequality ``< 1`` into ``<= 1 - eps``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validation import check_nonnegative, check_options
from .exceptions import InputError, SolverError

__all__ = [
    "BlockSums",
    "block_sums",
    "scaled_row_sums",
    "scaled_norm",
    "best_scale",
    "largest_beta",
    "DSCALE_METHODS",
    "DEFAULT_STRICTNESS",
]

#: Methods accepted by :func:`best_scale` and :func:`largest_beta`.
DSCALE_METHODS = ("perron", "lp", "bisection")

#: Default ``eps`` in ``||P~11|| <= 1 - eps``.
DEFAULT_STRICTNESS = 1e-9


@dataclass(frozen=True)
class BlockSums:
    """Row sums of ``N`` over the ``q`` columns (``a``) and the ``u_oco`` columns (``b``)."""

    a1: np.ndarray
    b1: np.ndarray
    a2: np.ndarray
    b2: np.ndarray


def block_sums(N: np.ndarray, nu: int) -> BlockSums:
    """Split ``N`` (shape ``(nu + nx, 2 nu)``) into the block row sums ``a, b`` of R1 and R2."""
    N = np.asarray(N, dtype=float)
    if N.ndim != 2 or N.shape[1] != 2 * nu or N.shape[0] <= nu:
        raise InputError(f"N must have shape (nu + nx, 2 nu) with nu = {nu}; found {N.shape}")
    if np.any(N < 0) or not np.all(np.isfinite(N)):
        raise InputError("N must be finite and entrywise nonnegative")
    a = N[:, :nu].sum(axis=1)
    b = N[:, nu:].sum(axis=1)
    return BlockSums(a[:nu], b[:nu], a[nu:], b[nu:])


def scaled_row_sums(bs: BlockSums, delta: float, beta: float, s: float) -> np.ndarray:
    """Row sums of ``diag(I/d1, I/d2) N diag(d1 delta, d2 beta)`` with ``s = d1/d2`` (eq. P11til).

    ``beta = inf`` is allowed only where the corresponding ``b`` is zero (``0 * inf = 0``).
    """
    with np.errstate(invalid="ignore"):
        r1 = delta * bs.a1 + _times(beta, bs.b1) / s
        r2 = delta * bs.a2 * s + _times(beta, bs.b2)
    return np.concatenate([r1, r2])


def _times(beta: float, b: np.ndarray) -> np.ndarray:
    """``beta * b`` with the convention ``inf * 0 = 0``."""
    return np.where(b == 0, 0.0, beta * b)


def scaled_norm(bs: BlockSums, delta: float, beta: float, s: float) -> float:
    """``||P~11||_{inf->inf}`` for the scale ``s = d1/d2`` (max row sum)."""
    return float(np.max(scaled_row_sums(bs, delta, beta, s)))


def _perron_gamma(bs: BlockSums, delta: float, beta: float) -> float:
    """``inf_s`` of the scaled norm: largest 2x2 Perron root over row pairs ``(R1, R2)``."""
    x = delta * bs.a1[:, None]
    y = _times(beta, bs.b1)[:, None]
    z = delta * bs.a2[None, :]
    w = _times(beta, bs.b2)[None, :]
    rho = 0.5 * (x + w) + np.sqrt(0.25 * (x - w) ** 2 + y * z)
    return float(rho.max())


def _scale_interval(bs: BlockSums, delta: float, beta: float, gamma: float) -> tuple[float, float]:
    """Interval of ``s`` on which every scaled row sum is ``<= gamma`` (may be empty)."""
    s_lo, s_hi = 0.0, math.inf
    with np.errstate(divide="ignore", invalid="ignore"):
        room1 = gamma - delta * bs.a1
        need1 = _times(beta, bs.b1)
        if np.any((need1 > 0) & (room1 <= 0)) or np.any(room1 < 0):
            return math.inf, 0.0
        if np.any(need1 > 0):
            s_lo = float(np.max(np.where(need1 > 0, need1 / room1, 0.0)))
        room2 = gamma - _times(beta, bs.b2)
        if np.any(room2 < 0):
            return math.inf, 0.0
        a2 = delta * bs.a2
        if np.any(a2 > 0):
            s_hi = float(np.min(np.where(a2 > 0, room2 / a2, math.inf)))
    return s_lo, s_hi


def _pick_scale(s_lo: float, s_hi: float) -> float:
    if s_hi == math.inf:
        return max(2.0 * s_lo, 1.0)
    if s_lo == 0.0:
        return 0.5 * s_hi if s_hi > 0 else 1.0
    return math.sqrt(s_lo * s_hi)


def best_scale(
    bs: BlockSums, delta: float, beta: float, *, method: str = "perron", solver: str | None = None
) -> tuple[float, float]:
    """Best ``s = d1/d2`` for fixed ``beta``; returns ``(s, scaled_norm(s))``.

    The returned norm is recomputed from ``s`` (never taken from a solver).
    """
    check_options(method, "method", DSCALE_METHODS)
    if method == "lp":
        s = _gp_scale(bs, delta, beta, solver)
    else:
        if method == "perron":
            gamma = _perron_gamma(bs, delta, beta)
        else:
            gamma = _bisect_gamma(bs, delta, beta)
        s_lo, s_hi = _scale_interval(bs, delta, beta, gamma * (1 + 1e-15))
        s = _pick_scale(s_lo, s_hi) if s_lo <= s_hi else max(s_lo, np.finfo(float).tiny)
    return s, scaled_norm(bs, delta, beta, s)


def _bisect_gamma(bs: BlockSums, delta: float, beta: float) -> float:
    """``inf_s`` of the scaled norm by bisection on ``gamma`` over the interval test."""
    hi = max(scaled_norm(bs, delta, beta, 1.0), np.finfo(float).tiny)
    lo = 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        s_lo, s_hi = _scale_interval(bs, delta, beta, mid)
        if s_lo <= s_hi:
            hi = mid
        else:
            lo = mid
        if hi - lo <= 1e-15 * hi:
            break
    return hi


def _gp_scale(bs: BlockSums, delta: float, beta: float, solver: str | None) -> float:
    """Best scale by cvxpy's geometric-programming mode (posynomial row sums)."""
    import cvxpy as cp

    s = cp.Variable(pos=True)
    gamma = cp.Variable(pos=True)
    cons = []
    for a, b in zip(bs.a1, _times(beta, bs.b1), strict=True):
        terms = ([delta * a] if delta * a > 0 else []) + ([b * s**-1] if b > 0 else [])
        if terms:
            cons.append(sum(terms) / gamma <= 1)
    for a, b in zip(bs.a2, _times(beta, bs.b2), strict=True):
        terms = ([delta * a * s] if delta * a > 0 else []) + ([b] if b > 0 else [])
        if terms:
            cons.append(sum(terms) / gamma <= 1)
    if not cons:
        return 1.0
    prob = cp.Problem(cp.Minimize(gamma), cons)
    _solve(prob, solver, gp=True)
    return float(s.value)  # type: ignore[arg-type]


def _solve(prob: Any, solver: str | None, *, gp: bool = False) -> None:
    import cvxpy as cp

    name = solver or "CLARABEL"
    if name not in cp.installed_solvers():
        raise InputError(
            f"solver {name!r} is not installed for cvxpy; installed: {cp.installed_solvers()}"
        )
    opts: dict[str, Any] = {}
    if name == "CLARABEL":
        tol = 1e-10 if gp else 1e-12  # the exponential cones of a GP stall below ~1e-10
        opts = {"tol_gap_abs": tol, "tol_gap_rel": tol, "tol_feas": tol}
    try:
        prob.solve(solver=name, gp=gp, **opts)
    except cp.error.SolverError as exc:
        raise SolverError(f"cvxpy solver {name} failed: {exc}; try another solver=") from exc
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE, cp.UNBOUNDED):
        raise SolverError(f"cvxpy solver {name} returned status {prob.status!r}")


def largest_beta(
    bs: BlockSums,
    delta: float,
    *,
    method: str = "perron",
    strictness: float = DEFAULT_STRICTNESS,
    solver: str | None = None,
) -> tuple[float, float, str]:
    """Largest ``beta`` with ``inf_s ||P~11|| <= 1 - strictness``.

    Returns ``(beta, s, reason)``; ``beta`` is ``nan`` (with the reason) when no ``beta >= 0``
    can be certified, ``inf`` when every ``beta`` can.
    """
    check_options(method, "method", DSCALE_METHODS)
    delta = check_nonnegative(delta, "delta")
    one = 1.0 - strictness
    worst = float(np.max(delta * bs.a1)) if bs.a1.size else 0.0
    if worst >= one:
        i = int(np.argmax(delta * bs.a1))
        return math.nan, math.nan, (
            f"delta * a_{i} = {worst:.6g} >= 1 - eps in row p[{i}]: the uncertainty loop alone "
            "violates the small-gain condition, so no beta >= 0 is certifiable"
        )
    if method == "perron":
        beta, s = _perron_beta(bs, delta, one)
    elif method == "lp":
        beta, s = _lp_beta(bs, delta, one, solver)
    else:
        beta, s = _bisection_beta(bs, delta, one)
    if beta == math.inf:
        return beta, s, "the learned gains do not enter the loop through P11: every beta passes"
    # the answer is the largest beta feasible at the returned scale, recomputed exactly
    return _beta_for_scale(bs, delta, s, one), s, ""


def _perron_beta(bs: BlockSums, delta: float, one: float) -> tuple[float, float]:
    with np.errstate(divide="ignore"):
        ratios = np.where(bs.b1 > 0, (one - delta * bs.a1) / bs.b1, math.inf)
    alpha = float(ratios.min()) if ratios.size else math.inf
    if alpha == math.inf:
        denom = float(bs.b2.max()) if bs.b2.size else 0.0
        if denom == 0.0:
            return math.inf, 1.0
        # sup over s -> 0, not attained: take s small enough to lose a relative 1e-12 only
        a2 = float(np.max(delta * bs.a2))
        s = 1e-12 * one / a2 if a2 > 0 else 1.0
        return one / denom, s
    denom = float(np.max(alpha * bs.b2 + delta * bs.a2)) if bs.a2.size else 0.0
    if denom == 0.0:
        return math.inf, 1.0
    s = one / denom
    return alpha * s, s


def _best_s_for(bs: BlockSums, delta: float, beta: float, one: float) -> float:
    s_lo, s_hi = _scale_interval(bs, delta, beta, one)
    return _pick_scale(s_lo, s_hi) if s_lo <= s_hi else s_lo


def _feasible(bs: BlockSums, delta: float, beta: float, one: float) -> bool:
    s_lo, s_hi = _scale_interval(bs, delta, beta, one)
    return s_lo <= s_hi


def _bisection_beta(bs: BlockSums, delta: float, one: float) -> tuple[float, float]:
    if not _feasible(bs, delta, 0.0, one):
        return math.nan, math.nan
    hi = 1.0
    while _feasible(bs, delta, hi, one):
        hi *= 2.0
        if hi > 1e300:
            return math.inf, 1.0
    lo = 0.0 if hi == 1.0 else hi / 2.0
    while hi - lo > 1e-15 * hi:
        mid = 0.5 * (lo + hi)
        if _feasible(bs, delta, mid, one):
            lo = mid
        else:
            hi = mid
    return lo, _best_s_for(bs, delta, lo, one)


def _lp_beta(bs: BlockSums, delta: float, one: float, solver: str | None) -> tuple[float, float]:
    """SPEC section 4 LP: maximise beta s.t. the scaled rows with ``d2 = 1, s = d1``."""
    import cvxpy as cp

    scale = max(float(np.max(bs.b1, initial=0.0)), float(np.max(bs.b2, initial=0.0)), 1e-300)
    beta = cp.Variable(nonneg=True)  # in units of 1/scale
    s = cp.Variable(nonneg=True)
    cons = []
    if bs.a1.size:
        cons.append(delta * bs.a1 * s + (bs.b1 / scale) * beta <= one * s)
    if bs.a2.size:
        cons.append(delta * bs.a2 * s + (bs.b2 / scale) * beta <= one)
    prob = cp.Problem(cp.Maximize(beta), cons)
    _solve(prob, solver)
    if prob.status == cp.UNBOUNDED or beta.value is None:
        return math.inf, 1.0
    s_val = float(s.value)  # type: ignore[arg-type]
    # re-verify without the solver: the largest beta that is feasible for this s, exactly
    beta_s = _beta_for_scale(bs, delta, s_val, one)
    return beta_s, s_val


def _beta_for_scale(bs: BlockSums, delta: float, s: float, one: float) -> float:
    """Largest ``beta`` for which every scaled row is ``<= one`` at the fixed scale ``s``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        c1 = np.where(bs.b1 > 0, s * (one - delta * bs.a1) / bs.b1, math.inf)
        c2 = np.where(bs.b2 > 0, (one - delta * bs.a2 * s) / bs.b2, math.inf)
    if np.any(delta * bs.a1 >= one) or np.any(delta * bs.a2 * s > one):
        return math.nan
    return float(min(c1.min(initial=math.inf), c2.min(initial=math.inf)))
