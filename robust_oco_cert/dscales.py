"""Optimal D-scales for the scaled small-gain test (Theorem 2) in the induced l-inf norm.

Everything here works on the nonnegative matrix ``N`` of entrywise l1 norms of ``P11``
(rows ``[p; w_hat]`` = blocks ``R1, R2``, columns ``[q; u_oco]`` = blocks ``C1, C2``).
With block-scalar D-scales ``diag(d1 I, d2 I)`` only ``s = d1/d2`` matters and, with
``a_i = sum_{j in C1} N_ij`` and ``b_i = sum_{j in C2} N_ij``,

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
    cvxpy: the linear program for the largest ``beta`` (below); a geometric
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

from ._solvers import solve, solver_name
from ._validation import check_nonnegative, check_options
from .exceptions import InputError, NumericalError, SolverError

__all__ = [
    "BlockSums",
    "block_sums",
    "scaled_row_sums",
    "scaled_norm",
    "best_scale",
    "largest_beta_from_sums",
    "perron_beta",
    "pick_scale",
    "scale_interval",
    "DSCALE_METHODS",
    "DEFAULT_STRICTNESS",
]

#: Methods accepted by :func:`best_scale` and :func:`largest_beta_from_sums`.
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
    # hypot: squaring (x - w) / 2 and y z under- or overflows for tiny or huge entries
    rho = 0.5 * (x + w) + np.hypot(0.5 * (x - w), np.sqrt(y) * np.sqrt(z))
    return float(rho.max())


def scale_interval(bs: BlockSums, delta: float, beta: float, gamma: float) -> tuple[float, float]:
    """Interval of ``s`` on which every scaled row sum is ``<= gamma`` (may be empty)."""
    s_lo, s_hi = 0.0, math.inf
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # inf is meant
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


def pick_scale(s_lo: float, s_hi: float) -> float:
    """Return a scale inside the (nonempty) interval ``[s_lo, s_hi]`` of :func:`scale_interval`."""
    if s_hi == math.inf:
        return max(2.0 * s_lo, 1.0)
    if s_lo == 0.0:
        return 0.5 * s_hi if s_hi > 0 else 1.0
    return math.sqrt(s_lo) * math.sqrt(s_hi)  # s_lo * s_hi can overflow


def best_scale(
    bs: BlockSums, delta: float, beta: float, *, method: str = "perron", solver: str | None = None
) -> tuple[float, float]:
    """Best ``s = d1/d2`` for fixed ``beta``; returns ``(s, scaled_norm(s))``.

    The returned norm is recomputed from ``s`` (never taken from a solver). Where the infimum
    over ``s`` is only approached (``s -> 0`` or ``inf``, e.g. when whole rows of ``N`` vanish),
    ``s`` is finite and its norm within a relative ``1e-12`` of the infimum (or, if the infimum
    is 0, below ``1e-12`` times the smaller of 1 and the norm at ``s = 1``).
    """
    check_options(method, "method", DSCALE_METHODS)
    delta = check_nonnegative(delta, "delta")
    beta = check_nonnegative(beta, "beta")
    if method == "lp":
        s = _gp_scale(bs, delta, beta, solver)
    else:
        if method == "perron":
            gamma = _perron_gamma(bs, delta, beta)
        else:
            gamma = _bisect_gamma(bs, delta, beta)
        # aim just above the infimum: the s interval is then non-empty despite rounding, and
        # bounded when the infimum is not attained (gamma * (1 + 1e-15) could give s = inf)
        target = (gamma * (1 + 1e-12) if gamma > 0
                  else 1e-12 * min(1.0, scaled_norm(bs, delta, beta, 1.0)))
        s_lo, s_hi = scale_interval(bs, delta, beta, target)
        s = pick_scale(s_lo, s_hi) if s_lo <= s_hi else max(s_lo, np.finfo(float).tiny)
        if not 0 < s < math.inf:  # subnormal data (beta ~ 1e-320) underflow the interval
            s = 1.0
    return s, scaled_norm(bs, delta, beta, s)


def _bisect_gamma(bs: BlockSums, delta: float, beta: float) -> float:
    """``inf_s`` of the scaled norm by bisection on ``gamma`` over the interval test."""
    hi = max(scaled_norm(bs, delta, beta, 1.0), np.finfo(float).tiny)
    lo = 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        s_lo, s_hi = scale_interval(bs, delta, beta, mid)
        if s_lo <= s_hi:
            hi = mid
        else:
            lo = mid
        if hi - lo <= 1e-15 * hi:
            break
    return hi


#: The geometric program keeps ``1e-100 <= s <= 1e100`` (see :func:`_gp_scale`).
_GP_SCALE_BOX = 1e100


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
    if not any(v.id == s.id for c in cons for v in c.variables()):
        return 1.0  # no row depends on s (the solver would leave s.value = None)
    # where the infimum is only approached (delta = 0, vanishing rows) the optimal log s runs
    # off to infinity and exp() overflows to s = inf: keep s in a box, which changes the
    # optimal value by nothing measurable (terms b / s at s = 1e100 are below any row sum)
    cons += [s <= _GP_SCALE_BOX, s >= 1.0 / _GP_SCALE_BOX]
    prob = cp.Problem(cp.Minimize(gamma), cons)
    _solve(prob, solver, gp=True)
    if s.value is None:  # UNBOUNDED in log space: gamma -> 0 as s -> 0 or inf
        raise SolverError(
            "the geometric program is unbounded: the scaled norm tends to 0 as s -> 0 or inf "
            "(rows of N vanish) and no best scale is attained; use method='perron'"
        )
    out = float(s.value)
    if not (0.0 < out < math.inf):
        raise SolverError(f"the geometric program returned the scale s = {out!r}; use "
                          "method='perron'")
    return out


def _solve(prob: Any, solver: str | None, *, gp: bool = False) -> None:
    name = solver_name(solver)
    opts: dict[str, Any] = {}
    if name == "CLARABEL":
        tol = 1e-10 if gp else 1e-12  # the exponential cones of a GP stall below ~1e-10
        opts = {"tol_gap_abs": tol, "tol_gap_rel": tol, "tol_feas": tol}
    # OPTIMAL_INACCURATE is accepted because every answer is re-verified without the solver
    # (_verified_beta, scale_interval)
    what = ("a geometric program, GP: the best D-scale of method='lp'" if gp else
            "a linear program, LP: the largest beta of method='lp'")
    solve(prob, name, what=what, hint="try another solver= or method='perron'",
          accept=("optimal", "optimal_inaccurate", "unbounded"), gp=gp, **opts)


def largest_beta_from_sums(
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
            f"delta * a = {worst:.6g} >= 1 - eps, where a = {float(bs.a1[i]):.6g} is the l-inf "
            f"gain of P11 from q (the output of Delta) to p[{i}] (the plant input): the "
            "uncertainty loop alone violates the small-gain condition, so no beta >= 0 is "
            "certifiable"
        )
    if method == "perron":
        beta = perron_beta(bs, delta, one)
    elif method == "lp":
        beta = _lp_beta(bs, delta, one, solver)
    else:
        beta = _bisection_beta(bs, delta, one)
    if beta == math.inf:
        return beta, 1.0, "the learned gains do not enter the loop through P11: every beta passes"
    return (*_verified_beta(bs, delta, beta, one, method), "")


#: Relative first step back from a method's ``beta`` in :func:`_verified_beta`.
_VERIFY_STEP = 1e-12


def _verified_beta(
    bs: BlockSums, delta: float, beta: float, one: float, method: str
) -> tuple[float, float]:
    """Largest ``beta (1 - 1e-12 4^k)`` that passes the exact interval test, and a scale inside.

    The answer of every method is re-verified here without any solver. Not by "the largest
    ``beta`` at the method's scale": at the optimum a row of ``R2`` is often dominated by
    ``delta a_k s`` with ``b_k`` at rounding level (the zero ``w_hat <- u_oco`` block of the
    one-step estimator has an upper bound of about ``1e-12``), and ``(one - delta a_k s) / b_k``
    then cancels catastrophically (observed: 12 % too low, or ``nan``). The endpoints of the
    ``s`` interval at fixed ``beta`` do not cancel; stepping back by ``1e-12`` relative opens it
    to a width far above rounding.
    """
    for k in range(12):  # up to about 4e-6 relative, far above any solver tolerance used here
        b = beta * (1.0 - _VERIFY_STEP * 4.0**k)
        s_lo, s_hi = scale_interval(bs, delta, b, one)
        if s_lo <= s_hi and s_hi > 0:
            return b, pick_scale(s_lo, s_hi)
    err = SolverError if method == "lp" else NumericalError
    raise err(
        f"method {method!r} returned beta = {beta!r}, which fails the exact Theorem 2 interval "
        "test even 4e-6 below it; try another method="
    )


def perron_beta(bs: BlockSums, delta: float, one: float) -> float:
    """Closed-form sup of the ``beta`` with ``inf_s ||P~11|| <= one`` (module docstring)."""
    with np.errstate(divide="ignore"):
        ratios = np.where(bs.b1 > 0, (one - delta * bs.a1) / bs.b1, math.inf)
    alpha = float(ratios.min()) if ratios.size else math.inf
    if alpha == math.inf:
        # sup over s -> 0 (not attained; _verified_beta steps back to an attained beta)
        denom = float(bs.b2.max()) if bs.b2.size else 0.0
        return math.inf if denom == 0.0 else one / denom
    denom = float(np.max(alpha * bs.b2 + delta * bs.a2)) if bs.a2.size else 0.0
    if denom == 0.0:
        return math.inf
    return alpha * one / denom


def _feasible(bs: BlockSums, delta: float, beta: float, one: float) -> bool:
    s_lo, s_hi = scale_interval(bs, delta, beta, one)
    return s_lo <= s_hi


def _bisection_beta(bs: BlockSums, delta: float, one: float) -> float:
    if not _feasible(bs, delta, 0.0, one):
        return math.nan
    hi = 1.0
    while _feasible(bs, delta, hi, one):
        hi *= 2.0
        if hi > 1e300:
            return math.inf
    lo = 0.0 if hi == 1.0 else hi / 2.0
    while hi - lo > 1e-15 * hi:
        mid = 0.5 * (lo + hi)
        if _feasible(bs, delta, mid, one):
            lo = mid
        else:
            hi = mid
    return lo


def _lp_beta(bs: BlockSums, delta: float, one: float, solver: str | None) -> float:
    """Solve the LP of Theorem 2 with block-scalar D-scales (``d2 = 1, s = d1``) for beta.

    Solved in the normalised variables ``x = beta / beta_ref``, ``y = s / s_ref`` with a priori
    magnitudes ``beta_ref >= beta* >= beta_ref / 2`` (from ``beta <= alpha s`` on ``R1`` and
    ``beta b_k, delta a_k s <= one`` on ``R2``, ``alpha = min_{R1} (one - delta a_i) / b_i``)
    and ``s_ref = beta_ref / alpha``, so every coefficient is at most 1 and the optimum is of
    order 1. Unnormalised, the LP is badly scaled whenever ``beta*`` is large (``delta = 0``
    gives ``beta* ~ 1e12`` with the one-step estimator, which Clarabel reports as unbounded).
    The change of variables is positive and diagonal: it does not change the LP's answer.
    Unboundedness is decided exactly (``beta_ref = inf``), not by the solver.
    """
    import cvxpy as cp

    da1, da2 = delta * bs.a1, delta * bs.a2
    with np.errstate(divide="ignore"):
        alpha = float(np.min(np.where(bs.b1 > 0, (one - da1) / bs.b1, math.inf), initial=math.inf))
        b2max, da2max = float(np.max(bs.b2, initial=0.0)), float(np.max(da2, initial=0.0))
        beta_ref = min(one / b2max if b2max > 0 else math.inf,
                       alpha * one / da2max if da2max > 0 else math.inf)
    if beta_ref == math.inf:
        return math.inf
    if alpha < math.inf:
        s_ref = beta_ref / alpha
    else:
        s_ref = one / da2max if da2max > 0 else 1.0
    x = cp.Variable(nonneg=True)
    y = cp.Variable(nonneg=True)
    cons = [da1 * y + (bs.b1 * (beta_ref / s_ref)) * x <= one * y,
            (da2 * s_ref) * y + (bs.b2 * beta_ref) * x <= one]
    prob = cp.Problem(cp.Maximize(x), cons)
    _solve(prob, solver)
    if prob.status == cp.UNBOUNDED or x.value is None:
        raise SolverError(
            f"cvxpy solver {solver or 'CLARABEL'} reported status {prob.status!r} for a bounded "
            f"LP (beta <= {beta_ref:.6g}); try another solver= or method="
        )
    xv = float(x.value)
    if not (math.isfinite(xv) and xv >= 0.0):
        raise SolverError(
            f"cvxpy solver {solver or 'CLARABEL'} returned beta = {xv * beta_ref!r} for an LP "
            "whose variables are nonnegative; try another solver= or method="
        )
    return xv * beta_ref  # verified by _verified_beta
