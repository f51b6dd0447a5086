"""Scaled small gain in l_inf with one D-scale per block of ``Gamma`` (structured ``Delta``).

``Gamma = diag(Delta_1, ..., Delta_{k-1}, M_LTV)`` acts on the entrywise l1-norm matrix ``N``
of ``P11``; the largest ``beta`` is found in closed form over row selections (Perron roots,
no solver) or by an LP, and every answer is re-checked without a solver
(:func:`scaled_linf_norm`). Reached through ``max_beta(..., blocks=..., weight=...)``.

References
----------
.. [1] M. Khammash, J. B. Pearson, IEEE TAC 36(4), 1991 (l_inf structured robustness).
   doi:10.1109/9.75101
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._json import json_float
from ._solvers import solve, solver_name
from ._validation import as_finite_array, as_matrix, check_options, check_positive, read_only
from .exceptions import DimensionError, InputError, NumericalError, SolverError
from .rounding import gamma_n

__all__ = ["StructuredLinfSearch", "structured_beta", "scaled_linf_norm", "MAX_SELECTIONS"]

#: Largest number of row selections enumerated by ``structured_beta(method="perron")``.
MAX_SELECTIONS = 200_000


@dataclass(frozen=True, eq=False)
class StructuredLinfSearch:
    """Result of :func:`structured_beta` (scaled small gain in l_inf, block-scalar D).

    Attributes
    ----------
    status : str
        ``"certified"`` or ``"not certified"``.
    reason : str
        Why.
    beta : float
        Certified bound on ``||M_LTV||_{inf->inf}`` (max row sum of ``M_t``, paper Theorem 3):
        ``beta_sup (1 - margin)``, with D-scales that make the scaled norm ``< 1``.
    beta_sup : float
        Supremum of the certifiable ``beta`` for ``N_upper`` (not attained).
    beta_upper_bound : float or None
        The same supremum for ``N_lower`` when given: no certificate of this form can exceed it.
    d_scales : ndarray
        ``d_b`` per block (last, ``M_LTV``, normalised to 1).
    scaled_norm : float
        ``max_i sum_j N_ij s_c(j) d_c(j) / d_r(i)`` at ``beta`` with ``d_scales`` (recomputed
        without any solver, rounded up); ``< 1`` when certified.
    critical_rows : tuple of int
        One row per block attaining the optimum (the selection of the Perron argument).
    method : str
        ``"perron"`` or ``"lp"``.

    Examples
    --------
    >>> N = np.array([[0.1, 1.0], [1.0, 0.0]])
    >>> r = structured_beta(N, [[0], [1]], [[0], [1]], [1.0], N_lower=0.5 * N)
    >>> r.status, round(r.beta, 6), round(r.beta_upper_bound, 6), r.verify()
    ('certified', 0.9, 3.8, True)
    """

    status: str
    reason: str
    beta: float
    beta_sup: float
    beta_upper_bound: float | None
    d_scales: np.ndarray
    scaled_norm: float
    critical_rows: tuple[int, ...]
    method: str
    N: np.ndarray = field(repr=False)
    row_blocks: tuple[np.ndarray, ...] = field(repr=False)
    col_blocks: tuple[np.ndarray, ...] = field(repr=False)
    scales: np.ndarray = field(repr=False)

    @property
    def certified(self) -> bool:
        """``status == "certified"``."""
        return self.status == "certified"

    @property
    def margin(self) -> float:
        """``1 - scaled_norm``, re-checked without a solver."""
        return 1.0 - self.scaled_norm

    def verify(self) -> bool:
        """Recompute the scaled norm at ``beta`` with ``d_scales`` (no solver); is it ``< 1``."""
        if not self.certified:
            return False
        if math.isinf(self.beta):
            return True
        s = np.append(self.scales, self.beta)
        return scaled_linf_norm(self.N, self.row_blocks, self.col_blocks, s, self.d_scales) < 1.0

    def __repr__(self) -> str:
        if not self.certified:
            return f"StructuredLinfSearch(not certified: {self.reason})"
        ub = "None" if self.beta_upper_bound is None else f"{self.beta_upper_bound:.10g}"
        return (
            f"StructuredLinfSearch(beta={self.beta:.10g}, beta_sup={self.beta_sup:.10g}, "
            f"beta_upper_bound={ub}, d={np.round(self.d_scales, 6).tolist()}, "
            f"margin={self.margin:.3g}, method={self.method!r})"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "norm": "linf", "status": self.status, "reason": self.reason,
            "beta": json_float(self.beta), "beta_sup": json_float(self.beta_sup),
            "beta_upper_bound": json_float(self.beta_upper_bound),
            "d_scales": [json_float(float(v)) for v in self.d_scales],
            "scaled_norm": self.scaled_norm, "critical_rows": list(self.critical_rows),
            "method": self.method,
        }


def _partition(blocks: Any, n: int, name: str) -> tuple[np.ndarray, ...]:
    try:
        parts = tuple(np.atleast_1d(np.asarray(b, dtype=int)).ravel() for b in blocks)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a sequence of index arrays; found {blocks!r}") from exc
    allidx = np.concatenate(parts) if parts else np.zeros(0, dtype=int)
    if len(parts) < 1 or any(p.size == 0 for p in parts):
        raise InputError(f"{name} must list at least one nonempty block; found {blocks!r}")
    if allidx.size != n or not np.array_equal(np.sort(allidx), np.arange(n)):
        raise DimensionError(
            f"{name} must partition the indices 0..{n - 1} (each exactly once); found "
            f"{[p.tolist() for p in parts]}"
        )
    return parts


def scaled_linf_norm(N: np.ndarray, rb: Sequence[np.ndarray], cb: Sequence[np.ndarray],
                     s: np.ndarray, d: np.ndarray) -> float:
    """``max_i sum_j N_ij s_c(j) d_c(j) / d_r(i)``, rounded up by a rounding-error bound."""
    col_w = np.empty(N.shape[1])
    for c, cols in enumerate(cb):
        col_w[cols] = s[c] * d[c]
    row_d = np.empty(N.shape[0])
    for b, rows in enumerate(rb):
        row_d[rows] = d[b]
    vals = (N @ col_w) / row_d
    g = gamma_n(N.shape[1] + 4)
    return float(vals.max() * (1.0 + 2.0 * g))


def _aggregate(N: np.ndarray, cb: tuple[np.ndarray, ...]) -> np.ndarray:
    return np.stack([N[:, cols].sum(axis=1) for cols in cb], axis=1)


def _beta_sup_perron(a: np.ndarray, rb: tuple[np.ndarray, ...], s: np.ndarray
                     ) -> tuple[float, tuple[int, ...], str]:
    """Compute ``beta_sup`` in closed form over row selections (one row per block).

    For a selection ``sigma`` the aggregated ``k x k`` matrix is ``[[E, beta f], [e', beta g]]``
    (last block ``M_LTV``); ``rho < 1`` iff ``rho(E) < 1`` and
    ``beta < 1 / (g + e' (I - E)^{-1} f)`` (``I - A`` a nonsingular M-matrix). The worst
    ``M``-row is found by a maximum, so only the uncertainty rows are enumerated.
    """
    k = len(rb)
    M = k - 1
    count = math.prod(r.size for r in rb[:M])
    if count > MAX_SELECTIONS:
        raise InputError(
            f"{count} row selections exceed MAX_SELECTIONS = {MAX_SELECTIONS}; use method='lp'"
        )
    best, best_sel = math.inf, tuple(int(r[0]) for r in rb)
    sM = s[:M]
    for sel in itertools.product(*[r.tolist() for r in rb[:M]]):
        rows = np.array(sel, dtype=int)
        E = a[rows][:, :M] * sM[None, :] if M else np.zeros((0, 0))
        if M and float(np.max(np.abs(np.linalg.eigvals(E)))) >= 1.0:
            blk = ", ".join(f"row {r} of block {b}" for b, r in enumerate(sel))
            return 0.0, tuple(sel) + (int(rb[M][0]),), (
                "no beta >= 0 is certified: the uncertainty blocks alone have scaled l_inf "
                f"gain >= 1 (Perron root of the aggregated matrix on {blk} is "
                f"{float(np.max(np.abs(np.linalg.eigvals(E)))):.6g})"
            )
        v = np.linalg.solve(np.eye(M) - E, a[rows, M]) if M else np.zeros(0)
        rM = rb[M]
        den_rows = a[rM, M] + (a[rM][:, :M] * sM[None, :]) @ v if M else a[rM, M]
        i = int(np.argmax(den_rows))
        den = float(den_rows[i])
        beta = math.inf if den <= 0.0 else 1.0 / den
        if beta < best:
            best, best_sel = beta, tuple(sel) + (int(rM[i]),)
    return best, best_sel, ""


def _beta_sup_lp(a: np.ndarray, rb: tuple[np.ndarray, ...], s: np.ndarray, solver: str
                 ) -> float:
    """Solve the l_inf LP for ``k`` blocks (``d_M = 1``, maximise ``beta``)."""
    import cvxpy as cp

    k = len(rb)
    M = k - 1
    d = cp.Variable(max(M, 1), nonneg=True)
    beta = cp.Variable(nonneg=True)
    cons = []
    for b, rows in enumerate(rb):
        lhs = a[rows, M] * beta
        if M:
            lhs = lhs + (a[rows][:, :M] * s[None, :M]) @ d[:M]
        cons.append(lhs <= (d[b] if b < M else 1.0))
    prob = cp.Problem(cp.Maximize(beta), cons)
    # beta = 0, d = 0 is always feasible: any other status, INFEASIBLE included, is a failure
    status = solve(prob, solver, what="the structured l_inf LP (always feasible at beta = 0)",
                   hint="use method='perron'",
                   accept=(cp.OPTIMAL, cp.OPTIMAL_INACCURATE, cp.UNBOUNDED))
    if status == cp.UNBOUNDED:
        return math.inf
    if beta.value is None:
        raise SolverError(f"cvxpy solver {solver} returned status {status!r} but no beta for "
                          "the structured l_inf LP; use method='perron'")
    out = float(beta.value)
    if not (out >= 0.0):  # nan or negative: a broken solver (re-verification would catch it)
        raise SolverError(f"cvxpy solver {solver} returned beta = {out!r}; use method='perron'")
    return out


def _policy_d(a: np.ndarray, rb: tuple[np.ndarray, ...], s: np.ndarray
              ) -> tuple[np.ndarray, tuple[int, ...]] | None:
    """Howard policy iteration for ``d = f(d) + 1``, ``f_b(d) = max_{i in b} sum_c a_ic s_c d_c``.

    Returns positive ``d`` (normalised to ``d_M = 1``) with ``f(d) < d``, or ``None`` if the
    spectral radius of ``f`` is ``>= 1``.
    """
    k = len(rb)
    sel = [int(r[0]) for r in rb]
    for _ in range(200):
        A = a[sel] * s[None, :]
        try:
            d = np.linalg.solve(np.eye(k) - A, np.ones(k))
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(d)) or np.any(d <= 0):
            return None
        vals = a @ (s * d)
        new = list(sel)
        for b, rows in enumerate(rb):
            j = int(rows[np.argmax(vals[rows])])
            if vals[j] > vals[sel[b]] * (1.0 + 1e-13) + 1e-300:
                new[b] = j
        if new == sel:
            return d / d[-1], tuple(sel)
        sel = new
    return None


def structured_beta(
    N_upper: Any,
    row_blocks: Sequence[Any],
    col_blocks: Sequence[Any],
    scales: Any,
    *,
    N_lower: Any = None,
    method: str = "perron",
    margin: float = 1e-9,
    solver: str = "CLARABEL",
) -> StructuredLinfSearch:
    """Largest ``beta`` of the scaled small gain in l_inf with one D-scale per block.

    ``Gamma = diag(Delta_1, ..., Delta_{k-1}, M_LTV)``: block ``b`` reads the rows
    ``row_blocks[b]`` of ``N`` (its input) and drives the columns ``col_blocks[b]`` (its output);
    the **last** block is ``M_LTV`` with the unknown bound ``beta``; ``scales`` are the bounds
    of the first ``k - 1`` blocks. The scaled l_inf norm is
    ``max_i sum_j N_ij s_c(j) d_c(j) / d_r(i)``, and

    ``inf_{d > 0} max_b max_{i in b} sum_c a_ic s_c d_c / d_b = max_sigma rho(A_sigma)``

    with ``a_ic = sum_{j in c} N_ij`` and ``A_sigma`` the ``k x k`` matrix built from one row
    ``sigma_b`` of each block (Collatz-Wielandt for a max of nonnegative linear maps with
    independent row choices). With SISO blocks this is the Perron root of the block-aggregated
    matrix; with two blocks, the largest 2x2 Perron root over row pairs. Derivation in
    ``docs/conservatism.md``.

    Parameters
    ----------
    N_upper : array_like, shape (rows, cols)
        Entrywise certified upper bounds on ``N_ij = sum_k |h_ij[k]|`` of ``P11`` (e.g.
        ``linf_induced_norm(P11).entrywise_upper``).
    row_blocks, col_blocks : sequence of index arrays
        Partitions of the rows and of the columns, one entry per block, ``M_LTV`` last.
    scales : array_like, shape (k - 1,)
        Bounds ``delta_b`` of the uncertainty blocks.
    N_lower : array_like, optional
        Entrywise lower bounds; gives ``beta_upper_bound``.
    method : {"perron", "lp"}, optional
        ``"perron"``: closed form over row selections (no solver); ``"lp"``: the LP generalised
        to ``k`` blocks (cvxpy).
    margin : float, optional
        ``beta = beta_sup (1 - margin)`` (raised tenfold until the scaled norm verifies < 1).
    solver : str, optional
        cvxpy LP solver for ``method="lp"``.

    Returns
    -------
    StructuredLinfSearch

    Examples
    --------
    >>> N = np.array([[0.1, 1.0], [1.0, 0.0]])       # SISO blocks: rho = 1 at beta = 0.9
    >>> r = structured_beta(N, [[0], [1]], [[0], [1]], [1.0])
    >>> round(r.beta_sup, 12), r.verify()
    (0.9, True)
    """
    N = as_matrix(N_upper, "N_upper")
    if np.any(N < 0):
        raise InputError("N_upper must be entrywise nonnegative")
    rb = _partition(row_blocks, N.shape[0], "row_blocks")
    cb = _partition(col_blocks, N.shape[1], "col_blocks")
    if len(rb) != len(cb):
        raise DimensionError(
            f"row_blocks and col_blocks must have the same number of blocks; found "
            f"{len(rb)} and {len(cb)}"
        )
    k = len(rb)
    s = np.atleast_1d(as_finite_array(scales, "scales")).astype(float).ravel()
    if s.size != k - 1:
        raise DimensionError(f"scales needs k - 1 = {k - 1} bounds (the last block is M_LTV); "
                             f"found {s.size}")
    if np.any(s < 0):
        raise InputError(f"scales must be nonnegative; found {s.tolist()}")
    check_options(method, "method", ("perron", "lp"))
    margin = check_positive(margin, "margin")
    if margin >= 1:
        raise InputError(
            f"margin must be in (0, 1) (beta = beta_sup (1 - margin)); found {margin!r}"
        )
    solver = solver_name(solver)
    a = _aggregate(N, cb)
    s_full = np.append(s, 1.0)
    beta_sup, sel, why = _beta_sup_perron(a, rb, s_full)
    if method == "lp" and not why:
        beta_sup = _beta_sup_lp(a, rb, s, solver)
    lower_sup: float | None = None
    if N_lower is not None:
        NL = as_matrix(N_lower, "N_lower", shape=N.shape)
        if np.any(NL > N):
            raise InputError("N_lower must not exceed N_upper entrywise")
        lower_sup = _beta_sup_perron(_aggregate(NL, cb), rb, s_full)[0]
    Nf, sf = read_only(N), read_only(s)

    def result(status: str, reason: str, beta: float, sup: float, d: np.ndarray, val: float,
               rows: tuple[int, ...]) -> StructuredLinfSearch:
        return StructuredLinfSearch(
            status=status, reason=reason, beta=beta, beta_sup=sup, beta_upper_bound=lower_sup,
            d_scales=read_only(d), scaled_norm=val, critical_rows=rows, method=method, N=Nf,
            row_blocks=rb, col_blocks=cb, scales=sf,
        )

    if why or beta_sup <= 0.0:
        return result("not certified", why or "beta_sup = 0", 0.0, 0.0, np.full(k, np.nan),
                      math.inf, sel)
    if math.isinf(beta_sup):
        return result("certified", "M_LTV does not feed back (its loop gain is zero)",
                      math.inf, math.inf, np.ones(k), 0.0, sel)
    m = margin
    while m < 0.5:
        beta = beta_sup * (1.0 - m)
        s_b = np.append(s, beta)
        res = _policy_d(a, rb, s_b)
        if res is not None:
            d, crit = res
            val = scaled_linf_norm(N, rb, cb, s_b, d)
            if val < 1.0:
                return result(
                    "certified", "scaled small gain in l_inf holds with block D-scales up to "
                    f"beta = {beta:.10g}", beta, beta_sup, d, val, crit)
        m *= 10.0
    raise NumericalError(f"could not verify D-scales below beta_sup = {beta_sup:.6g}")
