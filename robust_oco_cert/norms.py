"""Certified induced l-infinity norms (peak-to-peak gains) of discrete LTI systems.

For a stable system with Markov parameters ``h[0] = D``, ``h[k] = C A^(k-1) B`` the induced
``l_inf -> l_inf`` norm is exactly ``max_i sum_j N_ij`` with ``N_ij = sum_k |h_ij[k]|``.
:func:`linf_induced_norm` returns rigorous lower and upper bounds on every ``N_ij`` and on the
norm, never a bare float.

What is certified
-----------------
``entrywise_lower <= N <= entrywise_upper`` entrywise, for the system defined by the given
floating-point matrices, under the standard model of floating-point arithmetic
(``|fl(a op b) - a op b| <= u |a op b|``, ``u = 2**-53``, no underflow). The computation is

1. an exact structural reduction: an entry ``(i, j)`` only involves the states that are reachable
   from input ``j`` and observable from output ``i`` in the nonzero pattern of ``(A, B, C)``;
   an entry with no such state has ``N_ij = |D_ij|`` exactly (no margin), outputs that share no
   state are computed separately, structurally nilpotent parts exactly (finite response, no tail),
   and identical input columns once;
2. exact scalings by powers of two (diagonal balancing of ``A``, unit-size columns of ``B`` and
   rows of ``C``), which change no ``N_ij`` and make the result independent of such scalings;
3. the truncated sums ``sum_{k<=N} |h[k]|``, with a rigorous rounding margin: from 40 states on
   in a verified modal basis (module :mod:`~robust_oco_cert.modal_sums`, which bounds the
   eigendecomposition's error and the nominal tail itself), otherwise, or if that route
   declines, by blocked powers (module :mod:`~robust_oco_cert.impulse_sums`);
4. a tail bound for ``sum_{k>N} |h[k]|`` by weighted Cauchy-Schwarz (discrete Rutland-Lane) with
   a Stein matrix whose inequality is *verified* in floating point.

The upper bound is the computed sum plus tail plus margin, the lower bound the computed sum minus
the margin, both rounded outward.

References
----------
.. [1] M. Khammash, J. B. Pearson, "Performance robustness of discrete-time systems with
   structured uncertainty", IEEE TAC 36(4), 1991. doi:10.1109/9.75101
.. [2] N. K. Rutland, P. G. Lane, "Computing the 1-norm of the impulse response of linear
   time-invariant systems", Systems & Control Letters 26(3), 1995.
   doi:10.1016/0167-6911(95)00015-Q
.. [3] N. J. Higham, *Accuracy and Stability of Numerical Algorithms*, 2nd ed., SIAM, 2002
   (the ``gamma_n = n u / (1 - n u)`` bounds).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from threadpoolctl import ThreadpoolController

from ._validation import check_nonnegative, check_options, check_positive
from .exceptions import HorizonError, InputError, NumericalError
from .impulse_sums import BlockedSums, SumsState, choose_block, finite_sums
from .modal_sums import MODAL_MIN_STATES, modal_sums
from .rounding import directed, gamma_n
from .systems import STABILITY_MARGIN, DiscreteSystem, as_system, eigenvalues

__all__ = ["NormBound", "linf_induced_norm", "DEFAULT_RTOL"]

#: Relative gap aimed at when no ``rtol`` is requested.
DEFAULT_RTOL = 1e-9

#: Default largest truncation horizon.
DEFAULT_MAX_HORIZON = 2**21



@dataclass(frozen=True, eq=False)
class NormBound:
    """Certified bounds on the induced ``l_inf`` norm of a stable discrete LTI system.

    Attributes
    ----------
    lower, upper : float
        ``lower <= ||G||_{inf->inf} <= upper`` (certified, see module docstring).
    entrywise_lower, entrywise_upper : ndarray, shape (noutputs, ninputs)
        Certified bounds on ``N_ij = sum_k |h_ij[k]|``.
    horizon : int
        Number of Markov parameters summed exactly (``h[0] .. h[horizon-1]``; the largest over
        the independent parts of the system).
    tail_bound : ndarray
        Entrywise bound on the part of ``N_ij`` beyond the horizon that was added.
    fp_margin : ndarray
        Entrywise floating-point margin that was added (and subtracted for ``lower``); exactly
        0 for entries that are structurally ``|D_ij|``.
    spectral_radius : float
        ``rho(A)`` (0 for a static gain).
    rtol : float or None
        Requested relative gap (``None``: the tightest bracket that could be certified, aiming
        at :data:`DEFAULT_RTOL`).
    achieved_rtol : float
        Achieved relative gap ``(upper - lower) / upper`` (0 when ``upper = 0``).

    Examples
    --------
    >>> nb = linf_induced_norm(([[0.5]], [[1.0]], [[2.0]], [[0.0]]))   # 2/(z - 0.5): norm 4
    >>> round(nb.lower, 6), round(nb.upper, 6), nb.contains(4.0), nb.achieved_rtol < 1e-9
    (4.0, 4.0, True, True)
    """

    lower: float
    upper: float
    entrywise_lower: np.ndarray
    entrywise_upper: np.ndarray
    horizon: int
    tail_bound: np.ndarray
    fp_margin: np.ndarray
    spectral_radius: float
    rtol: float | None
    achieved_rtol: float
    method: str = "blocked impulse-response sums + verified Stein tail bound"

    @property
    def gap(self) -> float:
        """Width ``upper - lower`` of the certified bracket."""
        return self.upper - self.lower

    @property
    def argmax_row(self) -> int:
        """Output row whose upper row sum attains :attr:`upper`."""
        return int(np.argmax(self.entrywise_upper.sum(axis=1)))

    def contains(self, value: float) -> bool:
        """Whether ``lower <= value <= upper``."""
        return self.lower <= value <= self.upper

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python (JSON-ready) representation."""
        return {
            "lower": self.lower,
            "upper": self.upper,
            "entrywise_lower": self.entrywise_lower.tolist(),
            "entrywise_upper": self.entrywise_upper.tolist(),
            "horizon": self.horizon,
            "tail_bound": self.tail_bound.tolist(),
            "fp_margin": self.fp_margin.tolist(),
            "spectral_radius": self.spectral_radius,
            "rtol": self.rtol,
            "achieved_rtol": self.achieved_rtol,
            "method": self.method,
        }

    def __repr__(self) -> str:
        return (
            f"NormBound(lower={directed(self.lower, 12, up=False)}, "
            f"upper={directed(self.upper, 12, up=True)}, "
            f"gap={self.gap:.3g}, horizon={self.horizon}, shape={self.entrywise_upper.shape})"
        )


def check_rtol(rtol: Any) -> float | None:
    """Check a norm tolerance: ``None`` (the tightest certifiable) or a float in ``(0, 1)``."""
    if rtol is None:
        return None
    value = check_positive(rtol, "rtol")
    if value >= 1:
        raise InputError(f"rtol must be in (0, 1); found {rtol!r}")
    return value


def linf_induced_norm(
    sys: Any,
    *,
    rtol: float | None = None,
    max_horizon: int = DEFAULT_MAX_HORIZON,
    tail: str = "common",
    atol: float = 0.0,
) -> NormBound:
    """Certified bounds on the induced ``l_inf -> l_inf`` norm (peak-to-peak gain).

    Parameters
    ----------
    sys : system-like
        Anything :func:`~robust_oco_cert.systems.as_system` accepts; the part of it that the
        inputs reach and the outputs see must be Schur stable.
    rtol : float or None, optional
        ``None`` (default): return the tightest bracket that can be certified, aiming at a
        relative gap of :data:`DEFAULT_RTOL` (``1e-9``); the gap reached is
        :attr:`NormBound.achieved_rtol`. A float: the horizon is doubled until
        ``upper - lower <= rtol * upper + atol`` for every independent part of the system, and
        an error is raised if that cannot be reached.
    max_horizon : int, optional
        Largest truncation horizon tried.
    tail : {"common", "per_row"}, optional
        ``"common"``: one Stein solve per radius for all outputs at once;
        ``"per_row"``: one per output row (tighter entrywise tails, ``noutputs`` times the cost).
    atol : float, optional
        Absolute slack in the stopping rule ``upper - lower <= rtol * upper + atol``; needed for
        systems whose impulse response vanishes although ``B`` and ``C`` do not (the bracket is
        then ``[0, tiny]``). It changes when the horizon stops growing, never what is certified.

    Returns
    -------
    NormBound
        Certified bracket, entrywise bounds on ``N_ij``, horizon, margins and the achieved
        relative gap (module docstring says exactly what is certified).

    Raises
    ------
    UnstableSystemError
        If the visible part of ``A`` has an eigenvalue of modulus ``>= 1 - 1e-12``: there is no
        finite induced norm. (When ``B = 0`` or ``C = 0`` the impulse response is ``D`` alone
        and ``|D|`` is returned, whatever ``A``.)
    HorizonError
        If an explicit ``rtol`` is not reached within ``max_horizon`` (the message estimates the
        horizon needed).
    NumericalError
        If the floating-point margin alone exceeds an explicit ``rtol`` (the message gives the
        smallest ``rtol`` that can be certified), or no Stein inequality could be verified.

    Examples
    --------
    >>> nb = linf_induced_norm(([[0.9]], [[0.1]], [[1.0]], [[0.0]]))   # 0.1/(z-0.9): exactly 1
    >>> nb.lower <= 1.0 <= nb.upper and nb.gap < 1e-9
    True
    """
    G = as_system(sys, "sys")
    rtol = check_rtol(rtol)
    horizon_value = check_positive(max_horizon, "max_horizon")
    if horizon_value != int(horizon_value):
        raise InputError(f"max_horizon must be a positive integer; found {max_horizon!r}")
    max_horizon = int(horizon_value)
    check_options(tail, "tail", ("common", "per_row"))
    atol = check_nonnegative(atol, "atol")
    # the work is matrix products of moderate size: multithreaded BLAS only adds
    # synchronisation on shared cores, so the whole computation runs single-threaded
    with _blas_controller().limit(limits=1, user_api="blas"):
        return _linf_bounds(G, rtol, max_horizon, tail, atol)


@functools.lru_cache(maxsize=1)
def _blas_controller() -> ThreadpoolController:
    """Find the BLAS libraries loaded so far (numpy's and scipy's: this package loads both).

    Scanning the loaded libraries costs ~0.1-1 ms, more than a small norm computation, so it
    is done once; limiting threads with the cached controller costs ~10 us.
    """
    return ThreadpoolController()


# ------------------------------------------------------------------------- structure


@dataclass
class _Part:
    """Output rows, input columns and states of one independent part of the system."""

    rows: np.ndarray
    cols: np.ndarray
    states: np.ndarray
    depth: int | None  # longest chain of a structurally nilpotent part; None if it has cycles


def _closure(start: np.ndarray, pattern: np.ndarray) -> np.ndarray:
    """Boolean closure ``start | start @ pattern | start @ pattern^2 ...`` (rows of ``start``)."""
    R = start.copy()
    Pf = pattern.astype(float)
    for _ in range(pattern.shape[0] + 1):
        new = R | ((R.astype(float) @ Pf) > 0)
        if np.array_equal(new, R):
            return R
        R = new
    return R


def _nilpotent_depth(Apat: np.ndarray) -> int | None:
    """Count the rounds of Kahn's algorithm that empty the graph of ``Apat`` (``None``: cycle).

    ``A[i, l] != 0`` is an edge ``l -> i``; with ``d`` rounds, ``A^d = 0`` structurally.
    """
    remaining = np.ones(Apat.shape[0], dtype=bool)
    depth = 0
    while remaining.any():
        sources = remaining & ~(Apat[:, remaining].any(axis=1))
        if not sources.any():
            return None
        remaining &= ~sources
        depth += 1
    return depth


def _parts(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> tuple[list[_Part], np.ndarray]:
    """Independent parts of ``(A, B, C)`` and the entries with a nonzero path (``conn``).

    A state is visible to entry ``(i, j)`` when it is reachable from input ``j`` and observable
    from output ``i`` in the nonzero pattern; ``h_ij[k] = 0`` exactly for ``k >= 1`` when no
    state is. Outputs whose visible states overlap form one part; parts share no state and no
    edge, and the nilpotent ones are merged into one (still nilpotent: no edges between them).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    Apat = A != 0
    reach = _closure((B != 0).T, Apat.T).T  # (n, m): state l reachable from input j
    obs = _closure(C != 0, Apat)  # (p, n): state l observable from output i
    conn = (obs.astype(float) @ reach.astype(float)) > 0  # (p, m)
    vis = obs & reach.any(axis=1)[None, :]
    p, n = vis.shape
    ri, li = np.nonzero(vis)
    if ri.size == 0:
        return [], conn
    graph = coo_matrix((np.ones(ri.size), (ri, p + li)), shape=(p + n, p + n))
    _, labels = connected_components(graph, directed=False)
    parts: list[_Part] = []
    finite: list[_Part] = []
    for lab in np.unique(labels[:p][conn.any(axis=1)]):
        rows = np.flatnonzero((labels[:p] == lab) & conn.any(axis=1))
        states = np.flatnonzero(vis[rows].any(axis=0))
        cols = np.flatnonzero(conn[rows].any(axis=0))
        part = _Part(rows, cols, states, _nilpotent_depth(Apat[np.ix_(states, states)]))
        (parts if part.depth is None else finite).append(part)
    if finite:
        states = np.concatenate([f.states for f in finite])
        parts.append(_Part(np.concatenate([f.rows for f in finite]),
                           np.unique(np.concatenate([f.cols for f in finite])),
                           states, max(f.depth or 1 for f in finite)))
    return parts, conn


class _Spectrum:
    """Spectral radii of the strongly connected blocks of ``A`` (its block-triangular form).

    The eigenvalues of ``A`` are those of these blocks, and every part of :func:`_parts` is a
    union of blocks, so ``rho`` of any part is a maximum over its blocks (one ``eigvals`` each).
    """

    def __init__(self, A: np.ndarray) -> None:
        from scipy.sparse.csgraph import connected_components

        ncomp, self.labels = connected_components(A != 0, directed=True, connection="strong")
        self.A = A
        self.radii = np.zeros(ncomp)
        order = np.argsort(self.labels, kind="stable")
        self.blocks = np.split(order, np.cumsum(np.bincount(self.labels, minlength=ncomp))[:-1])
        for k, comp in enumerate(self.blocks):
            blk = A[np.ix_(comp, comp)]
            self.radii[k] = abs(float(blk[0, 0])) if comp.size == 1 else float(
                np.max(np.abs(eigenvalues(blk))))

    @property
    def rho(self) -> float:
        """``rho(A)``."""
        return float(self.radii.max()) if self.radii.size else 0.0

    def stable_radius(self, states: np.ndarray) -> float:
        """``rho(A[states, states])``; raise :class:`UnstableSystemError` if not Schur stable."""
        comps = np.unique(self.labels[states])
        k = int(comps[np.argmax(self.radii[comps])])
        if self.radii[k] >= 1.0 - STABILITY_MARGIN:  # same message as DiscreteSystem's
            blk = self.A[np.ix_(self.blocks[k], self.blocks[k])]
            n = blk.shape[0]
            DiscreteSystem(blk, np.zeros((n, 1)), np.zeros((1, n)), np.zeros((1, 1))
                           ).check_stable()
        return float(self.radii[k])


# ------------------------------------------------------------------------- scalings


def _pow2(x: np.ndarray) -> np.ndarray:
    """Powers of two ``2^e`` with ``x 2^-e`` in ``[0.5, 1)`` (1 where ``x == 0``)."""
    e = np.frexp(np.where(x > 0, x, 1.0))[1]
    return np.ldexp(1.0, e)


def _balance(A: np.ndarray) -> np.ndarray:
    """Power-of-two diagonal ``t`` such that ``T^-1 A T`` is balanced (LAPACK ``gebal``).

    ``T`` has power-of-two entries, so the transformation is exact (checked by undoing it); the
    Markov parameters, hence every ``N_ij``, are unchanged. All ones if it would not be exact.
    """
    from scipy.linalg import matrix_balance

    t = np.diag(matrix_balance(A, permute=False)[1]).copy()
    ones = np.ones(A.shape[0])
    if not np.all(np.frexp(t)[0] == 0.5) or np.all(t == 1.0):
        return ones
    Ab = (A / t[:, None]) * t[None, :]
    return t if np.array_equal((Ab * t[:, None]) / t[None, :], A) else ones


def _scaled_part(A: np.ndarray, B: np.ndarray, C: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Exactly rescaled ``(A, B, C)`` and the power-of-two factors ``(col, row)`` to undo it.

    ``N_ij(original) = N_ij(scaled) * row_i * col_j`` exactly (powers of two), unless a scaled
    entry would under- or overflow, in which case no input/output scaling is applied.
    """
    t = _balance(A)
    As = (A / t[:, None]) * t[None, :]
    Bs, Cs = B / t[:, None], C * t[None, :]
    if not (np.array_equal(Bs * t[:, None], B) and np.array_equal(Cs / t[None, :], C)):
        t = np.ones(A.shape[0])  # the scaled B or C would under- or overflow: no balancing
        As, Bs, Cs = A, B, C
    col = _pow2(np.max(np.abs(Bs), axis=0))
    row = _pow2(np.max(np.abs(Cs), axis=1))
    Bc, Cr = Bs / col[None, :], Cs / row[:, None]
    if not (np.array_equal(Bc * col[None, :], Bs) and np.array_equal(Cr * row[:, None], Cs)):
        return As, Bs, Cs, np.ones(B.shape[1]), np.ones(C.shape[0])
    return As, Bc, Cr, col, row


# ------------------------------------------------------------------------- driver


def _linf_bounds(G: Any, rtol: float | None, max_horizon: int, tail: str,
                 atol: float) -> NormBound:
    """Body of :func:`linf_induced_norm` (arguments already checked)."""
    A, B, C, D = G.A, G.B, G.C, G.D
    absD = np.abs(D)
    lower_e, upper_e = absD.copy(), absD.copy()
    tailb, margin = np.zeros_like(absD), np.zeros_like(absD)
    if G.nstates == 0 or not np.any(B) or not np.any(C):  # h[k] = 0 for k >= 1: N = |D|
        rho = G.spectral_radius if G.nstates else 0.0
        return _finish(lower_e, upper_e, tailb, margin, 1, rho, rtol)
    parts, conn = _parts(A, B, C)
    spectrum = _Spectrum(A)
    horizon = 1
    for part in parts:
        r, c, st = part.rows, part.cols, part.states
        As, Bs, Cs, col, row = _scaled_part(A[np.ix_(st, st)], B[np.ix_(st, c)],
                                            C[np.ix_(r, st)])
        Bu, inverse = np.unique(Bs, axis=1, return_inverse=True)
        inverse = np.ravel(inverse)
        if part.depth is not None:
            res = finite_sums(As, Bu, Cs, part.depth)
        else:
            rho_part = spectrum.stable_radius(st)
            res = _run_part(As, Bu, Cs, absD[np.ix_(r, c)], row, col, inverse, rho_part,
                            rtol, max_horizon, tail, atol)
        scale = row[:, None] * col[None, :]
        sums, t_, m_ = (x[:, inverse] * scale for x in (res.sums, res.tail, res.margin))
        keep = conn[np.ix_(r, c)]  # entries with no path stay exactly |D|
        lo, up = _entry_bounds(sums, t_, m_, absD[np.ix_(r, c)])
        idx = np.ix_(r, c)
        lower_e[idx] = np.where(keep, lo, absD[idx])
        upper_e[idx] = np.where(keep, up, absD[idx])
        tailb[idx] = np.where(keep, t_, 0.0)
        margin[idx] = np.where(keep, m_, 0.0)
        horizon = max(horizon, res.horizon + 1)
    return _finish(lower_e, upper_e, tailb, margin, horizon, spectrum.rho, rtol)


def _entry_bounds(sums: np.ndarray, tail: np.ndarray, margin: np.ndarray, absD: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Entrywise ``(lower, upper)`` of ``|D| + sums -+ margin (+ tail)``, rounded outward.

    The additions of ``|D|``, the tail and the margin are rounded too, and when ``|D|``
    dominates that rounding is not covered by ``margin``.
    """
    g = gamma_n(6)
    s = sums + absD
    lower = np.maximum(s - margin - g * (s + margin), 0.0)
    upper = (s + tail + margin) * (1.0 + 2.0 * g) + np.finfo(float).tiny
    return lower, upper


class _PartGap:
    """Certified ``(lower, upper)`` of one part's largest row, in the original units."""

    def __init__(self, absD: np.ndarray, scale: np.ndarray, inverse: np.ndarray) -> None:
        self.absD, self.scale, self.inverse = absD, scale, inverse

    def _scaled(self, res: SumsState) -> tuple[np.ndarray, ...]:
        return tuple(x[:, self.inverse] * self.scale for x in (res.sums, res.tail, res.margin))

    def __call__(self, res: SumsState) -> tuple[float, float]:
        lo_e, up_e = _entry_bounds(*self._scaled(res), self.absD)
        return _row_max(lo_e, down=True), _row_max(up_e, down=False)

    def parts(self, res: SumsState) -> tuple[float, float]:
        """Largest row sums of the tail and of the margin."""
        _, t_, m_ = self._scaled(res)
        return _row_max(t_, down=False), _row_max(m_, down=False)


def _run_part(A: np.ndarray, B: np.ndarray, C: np.ndarray, absD: np.ndarray,
              row: np.ndarray, col: np.ndarray, inverse: np.ndarray, rho: float,
              rtol: float | None, max_horizon: int, tail: str, atol: float) -> SumsState:
    """Certified sums of one cyclic part: the modal route if it meets the target, else blocked.

    With ``rtol=None`` the tighter of the two brackets is returned, or the modal one if the
    blocked powers cannot certify any.
    """
    n = B.shape[0]
    target = DEFAULT_RTOL if rtol is None else rtol
    gap = _PartGap(absD, row[:, None] * col[None, :], inverse)

    def width(res: SumsState) -> float:
        lo, up = gap(res)
        return up - lo

    def met(res: SumsState) -> bool:
        lo, up = gap(res)
        return up - lo <= target * up + atol

    modal = modal_sums(A, B, C, max_horizon - 1, met) if n >= MODAL_MIN_STATES else None
    if modal is not None and met(modal):
        return modal
    try:
        blocked = _run_blocked(A, B, C, rho, rtol, target, max_horizon, tail, atol, gap)
    except (NumericalError, HorizonError):
        if modal is None or rtol is not None:
            raise
        return modal  # the best certified bracket there is
    if modal is None:
        return blocked
    return min((modal, blocked), key=width)


def _run_blocked(A: np.ndarray, B: np.ndarray, C: np.ndarray, rho: float,
                 rtol: float | None, target: float, max_horizon: int, tail: str, atol: float,
                 gap: _PartGap) -> SumsState:
    """Blocked powers for one part: double the horizon until the gap meets the target."""
    n, m = B.shape
    p = C.shape[0]
    decay = math.log(max(rho, 1e-3))
    estimate = max(16, math.ceil(math.log(target * 0.01) / decay))
    L_free = choose_block(n, m, p, estimate)  # independent of max_horizon (see the advice)
    L = min(L_free, 1 << ((max_horizon - 1).bit_length() - 1))
    try:
        engine = BlockedSums(A, B, C, rho, L, per_row=(tail == "per_row"))
    except NumericalError:  # no Stein inequality verified for A^L (its error bound too big)
        if L == 1:
            raise
        engine = BlockedSums(A, B, C, rho, 1, per_row=(tail == "per_row"))
    L = engine.L
    fallback = L > 1
    nblocks = max(1, math.ceil(min(estimate, max_horizon - 1) / L))
    planned = nblocks
    if fallback:  # probe: a first eighth of the estimated horizon decides on the block length
        nblocks = max(1, nblocks // 8)
    while True:
        nblocks = min(nblocks, (max_horizon - 1) // L - engine.blocks)
        if nblocks > 0:
            engine.advance(nblocks)
        res = engine.bounds()
        lo, up = gap(res)
        if up - lo <= target * up + atol:
            return res
        tail_part, margin_part = gap.parts(res)
        if fallback:
            fallback = False
            # the margin grows about linearly with the horizon; the error bounds of A^L grow
            # faster than those of L single steps (|A^a| |E| terms on rotation-like or
            # non-normal A), so when the margin would limit the gap single steps are used
            if margin_part * planned / engine.blocks > 0.25 * (target * up + atol):
                L = 1
                engine = BlockedSums(A, B, C, rho, 1, per_row=(tail == "per_row"))
                nblocks = max(1, math.ceil(min(estimate, max_horizon - 1)))
            else:
                nblocks = planned - engine.blocks
            continue
        if margin_part > 0.25 * (target * up + atol) and tail_part < 0.1 * margin_part:
            if rtol is None:
                return res
            raise NumericalError(
                f"the floating-point margin ({margin_part:.3g}, relative {margin_part / up:.2g}) "
                f"alone exceeds what rtol = {rtol:g} allows at horizon {res.horizon + 1}; a "
                f"longer horizon cannot help: use rtol >= {4 * margin_part / up:.2g}"
            )
        if engine.blocks * L + 1 + L > max_horizon:
            if rtol is None:
                return res
            excess = (up - lo) / max(rtol * up + atol, np.finfo(float).tiny)
            # the gap decays like rho^k; a factor 4 of headroom covers the slower decay of
            # the tail bound and the growth of the margin, so that the advice is sufficient
            needed = res.horizon + math.ceil(math.log(4.0 * max(excess, 1.0)) / -decay)
            needed = L_free * math.ceil(needed / L_free) + 1  # whole blocks of any rerun
            raise HorizonError(
                f"certified gap {up - lo:.3g} > rtol*upper = {rtol * up:.3g} at the largest "
                f"horizon {res.horizon + 1} (max_horizon); rho(A) = {rho:.12g}, horizon needed "
                f"is about {needed}: raise max_horizon or rtol"
            )
        nblocks = engine.blocks  # doubling


def _row_max(E: np.ndarray, *, down: bool) -> float:
    if E.size == 0:
        return 0.0
    rows = E.sum(axis=1)
    g = gamma_n(E.shape[1] + 1)
    return float(rows.max() * ((1.0 - g) if down else (1.0 + g)))


def _finish(lower_e: np.ndarray, upper_e: np.ndarray, tailb: np.ndarray, margin: np.ndarray,
            horizon: int, rho: float, rtol: float | None) -> NormBound:
    if not (np.isfinite(upper_e).all() and np.isfinite(lower_e).all()):
        raise NumericalError(
            "the impulse-response sums overflow floating point (entries of the system near "
            "1e308 after the exact scalings): rescale its input or output"
        )
    lo = _row_max(lower_e, down=True)
    up = _row_max(upper_e, down=False)
    arrays = [np.array(a, dtype=float) for a in (lower_e, upper_e, tailb, margin)]
    for a in arrays:
        a.setflags(write=False)
    return NormBound(
        lower=lo,
        upper=up,
        entrywise_lower=arrays[0],
        entrywise_upper=arrays[1],
        horizon=horizon,
        tail_bound=arrays[2],
        fp_margin=arrays[3],
        spectral_radius=rho,
        rtol=rtol,
        achieved_rtol=(up - lo) / up if up > 0 else 0.0,
    )
