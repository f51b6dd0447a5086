"""Projections onto the induced ∞-norm ball of FIR gains (eqs. constraint-set, projection-explicit).

The robust OCO controller keeps its stacked FIR gain ``M_t = [M_t^[0] ... M_t^[H-1]]`` inside

    𝓜 = {M ∈ R^{nu × nx·H} : ‖M‖_{∞→∞} ≤ β}                       (eq. constraint-set)

where ``‖M‖_{∞→∞}`` is the matrix ∞-norm, the largest absolute row sum. Three ways to map a
gradient step back into 𝓜 are provided, all behind :func:`project_linf_ball`:

``"radial"``
    The paper's rescaling ``β M / ‖M‖_{∞→∞}`` when outside (eq. projection-explicit). Feasible,
    but not the nearest point of 𝓜 in general.
``"exact"``
    The Frobenius-nearest point. 𝓜 is a product over rows of ℓ1 balls of radius β, so the
    projection decouples: each row is projected onto its ℓ1 ball by the sort-based method of
    Duchi et al. (2008), vectorised over rows (:func:`project_rows_l1`).
``"cvxpy"``
    The same projection posed as ``min ‖M − V‖_F² s.t. ‖M‖_∞ ≤ β`` and solved by Clarabel
    through cvxpy. It is the reference the exact method is tested against, and the slow
    baseline of ``benchmarks/bench_projections.py``.

With ``nu = 1`` and ``nx·H = 1`` (the paper's numerical example) the three coincide: the set is
the interval ``[-β, β]`` and every method is a clip. They differ as soon as a row has more than
one entry (``H > 1`` or ``nx > 1``) or there is more than one row (MIMO, ``nu > 1``), see
``docs/projections.md``.

References
----------
.. [1] J. Duchi, S. Shalev-Shwartz, Y. Singer, T. Chandra, "Efficient projections onto the
   ℓ1-ball for learning in high dimensions", ICML 2008. doi:10.1145/1390156.1390191
.. [2] L. Condat, "Fast projection onto the simplex and the ℓ1 ball", Mathematical Programming
   158, 2016. doi:10.1007/s10107-015-0946-6
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ._solvers import ProblemCache, solve, solver_name
from ._validation import as_finite_array, check_nonnegative, check_options, check_positive
from .exceptions import DimensionError, InputError, SolverError

if TYPE_CHECKING:  # cvxpy is imported lazily: it costs ~0.7 s and only method="cvxpy" needs it
    import cvxpy as cp

__all__ = [
    "CVXPY_SOLVER_OPTIONS",
    "PROJECTIONS",
    "PROJECTION_METHODS",
    "check_licence",
    "check_licence_form",
    "constraint_from_certificate",
    "gain_norm",
    "induced_inf_norm",
    "project",
    "project_batch",
    "projection_for",
    "project_linf_ball",
    "project_rows_l1",
    "project_spectral_ball",
    "spectral_norm",
]

#: Clarabel settings for ``method="cvxpy"``, tighter than Clarabel's defaults (1e-8). The data
#: are scaled to ``max|V| = 1`` before the solve, so these act as relative tolerances. With a
#: quadratic objective the minimiser converges slowly in entries that sit near the threshold
#: (degenerate points), so the gap tolerance is pushed to 1e-13. Measured on ~750 random cases
#: (sizes (1, 1) to (20, 500), scales 1e-3 to 1e3, ties, points on the boundary): all solved,
#: worst entry 1.5e-7 relative for sizes up to (5, 50), 1.5e-6 at (20, 500). A gap of 1e-14, or
#: 1e-13 with tol_feas = 1e-12, ends in "almost solved" on some degenerate cases.
CVXPY_SOLVER_OPTIONS: dict[str, float] = {
    "tol_gap_abs": 1e-13,
    "tol_gap_rel": 1e-13,
    "tol_feas": 1e-10,
}

#: Accepted values of ``method`` in :func:`project_linf_ball`: the projections onto the induced
#: ∞-norm ball (the keys of :data:`PROJECTIONS` whose norm is ``"linf"``).
PROJECTION_METHODS: tuple[str, ...] = ("exact", "cvxpy", "radial")


def _as_gain(M: Any) -> np.ndarray:
    """Return ``M`` as a finite float array with 2 (stacked) or 3 (per-lag) dimensions."""
    arr = as_finite_array(M, "M")
    if arr.ndim not in (2, 3):
        raise DimensionError(
            "M must be the stacked FIR gain of shape (nu, nx*H) or the per-lag form of shape "
            f"(H, nu, nx); found shape {arr.shape}"
        )
    return arr


def _to_stacked(arr: np.ndarray) -> np.ndarray:
    """Map ``(H, nu, nx)`` to the stacked ``(nu, nx*H)`` form ``[M^[0] ... M^[H-1]]``."""
    if arr.ndim == 2:
        return arr
    H, nu, nx = arr.shape
    return arr.transpose(1, 0, 2).reshape(nu, H * nx)


def _from_stacked(stacked: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Inverse of :func:`_to_stacked` for an input of shape ``shape``."""
    if len(shape) == 2:
        return stacked
    H, nu, nx = shape
    return np.ascontiguousarray(stacked.reshape(nu, H, nx).transpose(1, 0, 2))


def induced_inf_norm(M: Any) -> float:
    """Induced ∞-norm ``‖M‖_{∞→∞}`` of an FIR gain: the largest absolute row sum.

    Parameters
    ----------
    M : array_like
        Either the stacked gain ``[M^[0] ... M^[H-1]]`` of shape ``(nu, nx*H)`` (2-D; column
        ``i*nx + j`` holds lag ``i``, state ``j``), or the per-lag form of shape ``(H, nu, nx)``
        (3-D; ``M[i]`` is ``M^[i]``). Both give the same norm: row ``r`` of the stacked matrix
        holds the entries ``M[:, r, :]`` of the per-lag form.

    Returns
    -------
    float
        ``max_r Σ_c |M_rc|`` (eq. constraint-set); ``0.0`` for an empty gain.

    Raises
    ------
    InputError
        If ``M`` is not numeric or not finite.
    DimensionError
        If ``M`` is neither 2-D nor 3-D.

    Examples
    --------
    >>> induced_inf_norm([[1.0, -2.0], [0.5, 0.5]])
    3.0
    >>> induced_inf_norm(np.ones((4, 2, 3)))  # H = 4, nu = 2, nx = 3: row sums 12
    12.0
    """
    arr = _to_stacked(_as_gain(M))
    if arr.size == 0:
        return 0.0
    return float(np.abs(arr).sum(axis=1).max())


def project_rows_l1(V: np.ndarray, radius: float) -> np.ndarray:
    """Project every row of ``V`` onto the ℓ1 ball of radius ``radius`` (internal fast path).

    This is the kernel of ``project_linf_ball(..., method="exact")`` without any input checks,
    for hot loops (the OCO simulator calls it once per time step). The Frobenius-nearest point
    of 𝓜 = {M : ‖M‖_{∞→∞} ≤ radius} is obtained row by row; rows already inside are copied
    unchanged, and each row outside becomes ``sign(v) · max(|v| − θ, 0)`` with the threshold
    ``θ > 0`` for which its ℓ1 norm is ``radius`` (sort-based, Duchi et al. 2008 [1]_, with
    ``θ = max_j (Σ_{i≤j} u_i − radius)/j`` over the sorted magnitudes ``u`` as in Condat 2016
    [2]_), computed for all active rows at once (no Python loop over rows).

    Parameters
    ----------
    V : numpy.ndarray
        Float array of shape ``(rows, cols)``; not checked (must be 2-D, finite, float).
    radius : float
        Ball radius, finite and ``>= 0`` (not checked; :func:`project_linf_ball` handles ``inf``).

    Returns
    -------
    numpy.ndarray
        A new array of the shape of ``V``. Each projected row has computed ℓ1 norm
        ``abs(row).sum() <= radius`` (exactly, in floating point) and within a few units in
        the last place of ``‖v‖_1`` of ``radius``.

    References
    ----------
    .. [1] J. Duchi et al., ICML 2008. doi:10.1145/1390156.1390191
    .. [2] L. Condat, Math. Program. 158, 2016. doi:10.1007/s10107-015-0946-6

    Examples
    --------
    >>> project_rows_l1(np.array([[3.0, 1.0], [0.2, -0.3]]), 2.0)
    array([[ 2. ,  0. ],
           [ 0.2, -0.3]])
    """
    absV = np.abs(V)
    active = absV.sum(axis=1) > radius
    if not active.any():
        return V.copy()
    n = V.shape[1]
    if n == 1:  # each row is a scalar: the ℓ1 ball is an interval and the projection a clip
        return np.minimum(np.maximum(V, -radius), radius)  # np.clip, without its overhead
    every = bool(active.all())
    A = absV if every else absV[active]  # only active rows are sorted
    # theta = max_j (u_1 + ... + u_j - radius) / j over the sorted |v| (u_1 >= u_2 >= ...): every
    # candidate is <= theta because sum_{i<=j} (u_i - theta) <= ‖max(|v| - theta, 0)‖_1 = radius,
    # with equality at j = rho of Duchi et al. (the max form is the one Condat uses).
    cand = np.cumsum(np.sort(A, axis=1)[:, ::-1], axis=1)
    cand -= radius
    cand /= np.arange(1.0, n + 1)
    theta = cand.max(axis=1)
    A -= theta[:, None]  # soft threshold in place: sign(v) * max(|v| - theta, 0)
    np.maximum(A, 0.0, out=A)
    _shrink_into_ball(A, radius)
    if every:
        return np.copysign(A, V, out=A)
    out = V.copy()
    out[active] = np.copysign(A, V[active], out=A)
    return out


def _shrink_into_ball(A: np.ndarray, radius: float) -> None:
    """Scale the rows of ``A >= 0`` whose computed sum exceeds ``radius`` back inside (in place).

    The threshold ``theta`` is computed with cancellation (``|v|`` far above ``radius``), so a
    soft-thresholded row may exceed the radius by a few units in the last place of ``‖v‖_1``.
    Scaling by ``radius / sum`` shrunk by ``4 n u`` (``n`` entries, ``u`` the unit roundoff)
    brings the computed sum to at most ``radius``; the loop re-checks, so feasibility holds
    exactly as numpy computes ``abs(row).sum()``, at a relative change of the row of order
    ``n u + (excess / radius)``.
    """
    shrink = 1.0 - 4.0 * A.shape[1] * 2.0**-53
    for _ in range(8):
        s = A.sum(axis=1)
        over = s > radius
        if not over.any():
            return
        A[over] *= (radius / s[over] * shrink)[:, None]
    raise AssertionError("internal error: a projected row could not be scaled into the ball")


#: Relative infeasibility ``‖M‖ ≤ β (1 + rtol)`` accepted from the cvxpy projection (solver
#: tolerance; far above the tolerances of CVXPY_SOLVER_OPTIONS, far below any real failure).
_CVXPY_FEAS_RTOL = 1e-6


def _cvxpy_problem(
    shape: tuple[int, int],
) -> tuple[cp.Problem, cp.Parameter, cp.Parameter, cp.Variable]:
    """Build (once per shape) the parameterised problem ``min ‖X − V‖_F² s.t. ‖X‖_∞ ≤ β``.

    ``V`` and ``β`` are cvxpy Parameters, so a re-solve for new data reuses the canonicalisation
    (the problem is DPP). Cached per shape and shared through :data:`_CVXPY_PROBLEMS`.
    """
    import cvxpy as cp

    V = cp.Parameter(shape, name="V")
    beta = cp.Parameter(nonneg=True, name="beta")
    X = cp.Variable(shape, name="M")
    # cvxpy's matrix "inf" norm is the largest absolute row sum, max(norm1(X, axis=1)).
    problem = cp.Problem(cp.Minimize(cp.sum_squares(X - V)), [cp.norm(X, "inf") <= beta])
    return problem, V, beta, X


_CVXPY_PROBLEMS = ProblemCache(_cvxpy_problem, maxsize=32)


def _project_cvxpy(V: np.ndarray, beta: float) -> np.ndarray:
    scale = float(np.abs(V).max())
    if scale == 0.0:  # the origin is in the ball; scaling would divide by zero
        return V.copy()
    solver = solver_name(None)
    with _CVXPY_PROBLEMS.use(V.shape) as (problem, V_par, beta_par, X):
        V_par.value = V / scale  # solve the scaled problem: the tolerances become relative
        beta_par.value = beta / scale
        solve(problem, solver, what=f"the projection of a {V.shape} gain onto the β = {beta:g} "
              "ball", hint="use method='exact', which needs no solver", accept=("optimal",),
              **CVXPY_SOLVER_OPTIONS)
        out = None if X.value is None else np.array(X.value, dtype=float) * scale
    if out is None:
        raise SolverError(
            f"{solver} returned no point for the projection of a {V.shape} gain onto the "
            f"β = {beta:g} ball; use method='exact', which needs no solver"
        )
    # the solver's claim is checked: a non-finite or clearly infeasible point is refused (the
    # OCO controller relies on ‖M_t‖ ≤ β, which is what a β certificate covers)
    if not np.all(np.isfinite(out)) or induced_inf_norm(out) > beta * (1 + _CVXPY_FEAS_RTOL):
        raise SolverError(
            f"Clarabel reported an optimal projection onto the β = {beta:g} ball that is not "
            f"in it (‖M‖ = {induced_inf_norm(out) if np.all(np.isfinite(out)) else math.nan:g})"
            "; use method='exact', which needs no solver"
        )
    return out


def project_linf_ball(M: Any, beta: float, *, method: str = "exact") -> np.ndarray:
    """Project an FIR gain onto 𝓜 = {M : ‖M‖_{∞→∞} ≤ β} (paper eq. constraint-set).

    Parameters
    ----------
    M : array_like
        The point to project, typically the gradient step ``M_t − η ∇g(M_t)``: stacked form of
        shape ``(nu, nx*H)`` (2-D) or per-lag form of shape ``(H, nu, nx)`` (3-D); see
        :func:`induced_inf_norm` for the correspondence. The constraint couples all lags of one
        row, so the per-lag form is projected through the stacked one.
    beta : float
        Radius ``β ≥ 0``. ``inf`` returns (a copy of) ``M`` unchanged; ``0`` returns zeros.
    method : {"exact", "cvxpy", "radial"}, optional
        ``"exact"`` (default): the Frobenius-nearest point, row-wise ℓ1-ball projection
        (:func:`project_rows_l1`). ``"radial"``: the paper's ``β M / ‖M‖_{∞→∞}`` when
        ``‖M‖_{∞→∞} > β`` (eq. projection-explicit) — feasible, not nearest in general.
        ``"cvxpy"``: the nearest point computed by Clarabel via cvxpy (reference, slow).

    Returns
    -------
    numpy.ndarray
        A new array of the same shape as ``M``, never a view of it. Points already in 𝓜 are
        returned unchanged by every method (up to solver tolerance for ``"cvxpy"``). The result
        is feasible up to rounding (``"exact"``, ``"radial"``) or up to the solver's feasibility
        tolerance (``"cvxpy"``); a certificate that needs strict feasibility must keep a margin.

    Raises
    ------
    InputError
        If ``M`` is not finite, ``beta`` is negative or NaN, or ``method`` is unknown.
    DimensionError
        If ``M`` is neither 2-D nor 3-D.
    SolverError
        If ``method="cvxpy"`` and the solver fails or does not report an optimal solution.

    Notes
    -----
    With ``nu = 1`` and ``nx·H = 1`` (the paper's example) all methods reduce to
    ``clip(M, -β, β)``. With several entries per row, ``"radial"`` shrinks every row by the same
    factor, whereas ``"exact"`` soft-thresholds only the rows that violate the bound.

    Examples
    --------
    >>> V = np.array([[3.0, 1.0], [0.5, 0.0]])
    >>> project_linf_ball(V, 2.0)
    array([[2. , 0. ],
           [0.5, 0. ]])
    >>> project_linf_ball(V, 2.0, method="radial")
    array([[1.5 , 0.5 ],
           [0.25, 0.  ]])
    >>> project_linf_ball([[5.0]], 2.0, method="radial")  # nu = nx*H = 1: a clip
    array([[2.]])
    """
    arr = _as_gain(M)
    beta = check_nonnegative(beta, "beta", allow_inf=True)
    check_options(method, "method", PROJECTION_METHODS)
    if method == "exact" and 0.0 < beta < math.inf and arr.size:
        # the checked gain goes straight to the kernel (what project_batch does for one gain,
        # without its batch bookkeeping); the kernel never writes into its argument
        return _from_stacked(project_rows_l1(_to_stacked(arr), beta), arr.shape)
    return _project(arr, beta, method)


def project(M: Any, beta: float, *, method: str = "exact") -> np.ndarray:
    """Project an FIR gain onto the ball of radius ``β`` of the norm ``method`` maps onto.

    ``"exact"``, ``"cvxpy"`` and ``"radial"`` map onto ``{‖M‖_{∞→∞} ≤ β}`` as
    :func:`project_linf_ball`; ``"spectral"`` onto ``{‖M‖_2 ≤ β}`` as
    :func:`project_spectral_ball`. Same arguments, returns and errors as those.

    Examples
    --------
    >>> project([[3.0, 4.0]], 1.0, method="spectral")
    array([[0.6, 0.8]])
    >>> project([[3.0, 4.0]], 1.0)
    array([[0., 1.]])
    """
    arr = _as_gain(M)
    beta = check_nonnegative(beta, "beta", allow_inf=True)
    check_options(method, "method", tuple(PROJECTIONS))
    return _project(arr, beta, method)


def _project(arr: np.ndarray, beta: float, method: str) -> np.ndarray:
    """One checked gain (2-D or 3-D) through :func:`project_batch`; always a new array."""
    if math.isinf(beta) or arr.size == 0:
        return arr.copy()
    if beta == 0.0:
        return np.zeros_like(arr)
    V = np.array(_to_stacked(arr), dtype=float, copy=True)[None]
    out, _ = project_batch(V, np.array([beta]), method)
    return _from_stacked(out[0], arr.shape)


def spectral_norm(M: Any) -> float:
    """Spectral norm ``‖M‖_2`` (largest singular value) of the stacked FIR gain.

    Parameters
    ----------
    M : array_like
        Stacked ``(nu, nx*H)`` or per-lag ``(H, nu, nx)`` gain (see :func:`induced_inf_norm`).

    Returns
    -------
    float
        ``σ_max([M^[0] … M^[H-1]])``; ``0.0`` for an empty gain.

    Examples
    --------
    >>> spectral_norm([[3.0, 4.0]])
    5.0
    """
    arr = _to_stacked(_as_gain(M))
    if arr.size == 0:
        return 0.0
    return float(np.linalg.norm(arr, 2))


def project_spectral_ball(M: Any, beta: float) -> np.ndarray:
    """Frobenius-nearest point of ``{M : ‖M‖_2 ≤ β}`` (SVD clipping) for the ℓ2 certificate.

    The ℓ2 version of the small-gain certificate (:func:`robust_oco_cert.max_beta`, ``norm="l2"``)
    bounds ``‖M_LTV‖_{2→2} ≤ sqrt(H) · sup_t ‖M_t‖_2``, so the OCO constraint is the spectral-norm
    ball of radius ``β_step = β_2 / sqrt(H)`` on the stacked gain. With ``M = U diag(σ) Vᵀ`` the
    projection is ``U diag(min(σ, β)) Vᵀ`` (the ball is unitarily invariant; the nearest point in
    Frobenius norm clips the singular values).

    Parameters
    ----------
    M : array_like
        Stacked ``(nu, nx*H)`` or per-lag ``(H, nu, nx)`` gain; the norm is that of the stacked
        matrix (all lags together).
    beta : float
        Radius ``β ≥ 0``; ``inf`` returns a copy, ``0`` zeros.

    Returns
    -------
    numpy.ndarray
        A new array of the shape of ``M``; points inside the ball are returned unchanged. The
        result's spectral norm may exceed ``β`` by a few units in the last place.

    Raises
    ------
    InputError
        If ``M`` is not finite or ``beta`` is negative or NaN.
    DimensionError
        If ``M`` is neither 2-D nor 3-D.

    Examples
    --------
    >>> project_spectral_ball([[3.0, 4.0]], 1.0)
    array([[0.6, 0.8]])
    >>> project_spectral_ball(np.diag([2.0, 0.5]), 1.0)
    array([[1. , 0. ],
           [0. , 0.5]])
    """
    arr = _as_gain(M)
    beta = check_nonnegative(beta, "beta", allow_inf=True)
    return _project(arr, beta, "spectral")


# --------------------------------------------------------------------------------------------
# the registry: every route from a radius β to a projected gain goes through project_batch
# --------------------------------------------------------------------------------------------
def _batch_exact(V: np.ndarray, betas: np.ndarray, active: np.ndarray, s: np.ndarray) -> None:
    if V.shape[0] == 1:  # one gain: the kernel as project_linf_ball uses it, bit for bit
        V[0] = project_rows_l1(V[0], float(betas[0])) if betas[0] > 0.0 else 0.0
        return
    rows = s > betas[:, None]
    zero = rows & (betas == 0.0)[:, None]
    V[zero] = 0.0
    pos = rows & ~zero
    if not pos.any():
        return
    r = np.broadcast_to(betas[:, None], rows.shape)[pos]
    # Π_β(v) = β Π_1(v / β): every radius in one vectorised call
    V[pos] = project_rows_l1(V[pos] / r[:, None], 1.0) * r[:, None]


def _batch_radial(V: np.ndarray, betas: np.ndarray, active: np.ndarray, s: np.ndarray) -> None:
    V[active] *= (betas[active] / s[active].max(axis=1))[:, None, None]


def _batch_cvxpy(V: np.ndarray, betas: np.ndarray, active: np.ndarray, s: np.ndarray) -> None:
    for b in np.flatnonzero(active):
        V[b] = _project_cvxpy(V[b], float(betas[b])) if betas[b] > 0.0 else 0.0


def _batch_spectral(V: np.ndarray, betas: np.ndarray, active: np.ndarray, s: np.ndarray
                    ) -> None:
    U, sig, Wt = np.linalg.svd(V[active], full_matrices=False)
    V[active] = (U * np.minimum(sig, betas[active][:, None])[:, None, :]) @ Wt


#: The projections a controller can use, by name: the norm whose ball of radius β they map onto
#: (``"linf"``: ``‖M‖_{∞→∞}``, eq. constraint-set; ``"l2"``: the spectral norm ``‖M‖_2``).
PROJECTIONS: dict[str, str] = {
    "exact": "linf", "cvxpy": "linf", "radial": "linf", "spectral": "l2",
}

_KERNELS = {
    "exact": _batch_exact, "cvxpy": _batch_cvxpy, "radial": _batch_radial,
    "spectral": _batch_spectral,
}


def gain_norm(V: np.ndarray, norm: str) -> np.ndarray:
    """Norms of a batch of stacked gains ``V`` (shape ``(nb, nu, nx*H)``), shape ``(nb,)``.

    ``norm="linf"``: ``‖V_b‖_{∞→∞}`` (largest absolute row sum); ``"l2"``: ``σ_max(V_b)``.
    No input checks (hot loops).

    Examples
    --------
    >>> gain_norm(np.array([[[3.0, -4.0]]]), "linf"), gain_norm(np.array([[[3.0, -4.0]]]), "l2")
    (array([7.]), array([5.]))
    """
    if V.shape[1] == 0 or V.shape[2] == 0:
        return np.zeros(V.shape[0])
    if norm == "l2":
        return np.linalg.norm(V, 2, axis=(1, 2))
    return np.abs(V).sum(axis=2).max(axis=1)


def project_batch(
    V: np.ndarray, betas: np.ndarray, method: str
) -> tuple[np.ndarray, np.ndarray]:
    """Project each gain ``V[b]`` onto its own ball of radius ``betas[b]`` (in place).

    The one route from a radius to a projected gain: :func:`project_linf_ball`,
    :func:`project_spectral_ball`, the OCO update :func:`robust_oco_cert.oco.oco_update` and
    the simulators all call it. Gains already inside their ball are left bit-for-bit unchanged.

    Parameters
    ----------
    V : numpy.ndarray
        Float array of stacked gains, shape ``(nb, nu, nx*H)``; overwritten with the result.
        Not checked (hot loops): finite, float, 3-D.
    betas : numpy.ndarray
        Radii, shape ``(nb,)``, each ``>= 0`` or ``inf`` (not checked).
    method : str
        A key of :data:`PROJECTIONS`: ``"exact"``, ``"cvxpy"``, ``"radial"`` (the ∞→∞ ball,
        see :func:`project_linf_ball`) or ``"spectral"`` (the spectral-norm ball, see
        :func:`project_spectral_ball`).

    Returns
    -------
    V : numpy.ndarray
        The projected gains (the input array).
    active : numpy.ndarray of bool, shape (nb,)
        Where the gain was outside its ball (the constraint was active).

    Raises
    ------
    InputError
        If ``method`` is not a key of :data:`PROJECTIONS`.
    SolverError
        If ``method="cvxpy"`` and Clarabel fails.

    Examples
    --------
    >>> V = np.array([[[3.0, 1.0]], [[0.5, 0.0]]])
    >>> out, active = project_batch(V, np.array([2.0, 2.0]), "exact")
    >>> out[:, 0].tolist(), active.tolist()
    ([[2.0, 0.0], [0.5, 0.0]], [True, False])
    """
    kernel = _KERNELS.get(method)
    if kernel is None:
        check_options(method, "method", tuple(PROJECTIONS))
    if PROJECTIONS[method] == "l2" or not (V.shape[1] and V.shape[2]):
        s, active = None, gain_norm(V, PROJECTIONS[method]) > betas
    else:
        s = np.abs(V).sum(axis=2)  # row ℓ1 norms, shared with the kernel
        active = s.max(axis=1) > betas
    if active.any():
        kernel(V, betas, active, s)
    return V, active


def projection_for(norm: str, projection: str | None = None) -> str:
    """Return the key of :data:`PROJECTIONS` that imposes a bound on the ``norm`` of the gains.

    ``projection=None`` gives the default, ``"exact"`` for ``"linf"`` and ``"spectral"`` for
    ``"l2"``; a named projection must map onto a ball of that norm.

    Examples
    --------
    >>> projection_for("l2"), projection_for("linf", "radial")
    ('spectral', 'radial')
    """
    method = projection if projection is not None else (
        "exact" if norm == "linf" else "spectral")
    check_options(method, "projection", tuple(PROJECTIONS))
    if PROJECTIONS[method] != norm:
        raise InputError(
            f"projection {method!r} maps onto a {PROJECTIONS[method]} ball but the "
            f"certificate bounds the {norm} norm; use one of "
            f"{[k for k, v in PROJECTIONS.items() if v == norm]}"
        )
    return method


def constraint_from_certificate(
    cert: Any, *, H: int | None = None
) -> tuple[float, str, int | None]:
    """Read the per-step gain constraint that a certificate licenses.

    Returns ``(beta_step, norm, H)``: every gain sequence with ``‖M_t‖ ≤ beta_step`` in the
    norm ``norm`` at every step is covered by the certificate. For an ℓ∞ certificate
    (``‖M_LTV‖_{∞→∞} = sup_t ‖M_t‖_{∞→∞}``) ``beta_step = beta`` for any FIR length; for an ℓ2
    certificate (``‖M_LTV‖_{2→2} ≤ sqrt(H) sup_t ‖M_t‖_2``) ``beta_step = beta / sqrt(H)``
    with the FIR length ``H`` the gains will have, which must then be given.

    Parameters
    ----------
    cert : Certificate, BetaResult or KnownDeltaResult
        A certified result with ``certified``, ``beta`` and ``norm`` (``"linf"`` or ``"l2"``).
    H : int, optional
        The FIR length the caller will use; required for an ℓ2 certificate.

    Raises
    ------
    InputError
        If the certificate is not certified, has no ``beta`` or no valid ``norm``, or is an ℓ2
        certificate and ``H`` is not given.

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> constraint_from_certificate(NS(certified=True, beta=1.2, norm="linf"))
    (1.2, 'linf', None)
    >>> constraint_from_certificate(NS(certified=True, beta=2.0, norm="l2"), H=4)
    (1.0, 'l2', 4)
    """
    from .certificate import Certificate

    inner = getattr(cert, "certificate", None)
    if isinstance(inner, Certificate):  # a result holding one: the proof's numbers, not its own
        cert = inner
    certified = getattr(cert, "certified", None)
    if not isinstance(certified, bool | np.bool_):
        raise InputError(
            "cert must be a certificate or a certified result (Certificate, BetaResult, "
            f"KnownDeltaResult) with a 'certified' flag; found {type(cert).__name__}"
        )
    if not certified:
        reason = getattr(cert, "reason", "")
        raise InputError(
            "the certificate is not certified, so it licenses no gain constraint"
            + (f" ({reason})" if reason else "")
        )
    norm = getattr(cert, "norm", None)
    if norm not in ("linf", "l2"):
        raise InputError(f"certificate norm must be 'linf' or 'l2'; found {norm!r}")
    beta = check_nonnegative(getattr(cert, "beta", math.nan), "certificate beta",
                             allow_inf=True)
    if norm == "linf":
        return beta, norm, H
    if H is None:
        raise InputError(
            "an l2 certificate bounds ||M_LTV||_2->2, which licenses ||M_t||_2 <= beta / sqrt(H) "
            "per step for gains of FIR length H: pass H"
        )
    H_ = int(check_positive(H, "H"))
    return beta / math.sqrt(H_), norm, H_


def check_licence_form(cert: Any, *, H: int, weight: Any = None) -> None:
    """Raise :class:`InputError` unless ``cert`` is a licence :func:`check_licence` can check.

    The checks that need no plant: a result of a checkable kind, a certificate that verifies
    from its stored data (and comes with its ``weight`` if weighted), a stability boundary of
    the ``H`` and norm it proves that records its ``Δ``.
    """
    from .boundary import StabilityBoundary
    from .certificate import Certificate
    from .search_results import KnownDeltaResult

    if isinstance(cert, StabilityBoundary | KnownDeltaResult):
        if cert.uncertainty is None:
            raise InputError(f"cert ({type(cert).__name__}) does not record its uncertainty, so "
                             "it cannot be checked for this loop")
        if isinstance(cert, StabilityBoundary):
            if cert.norm != "linf":
                raise InputError(f"a stability boundary bounds ||M_t||_inf->inf; this one "
                                 f"says norm = {cert.norm!r}")
            if H != cert.loop.H:
                raise InputError(f"the stability boundary is for gains of FIR length H = "
                                 f"{cert.loop.H}; it does not license H = {H}")
        return
    inner = getattr(cert, "certificate", cert)  # a BetaResult's
    if not isinstance(inner, Certificate):
        raise InputError(
            "cert must be a Certificate, a BetaResult, a KnownDeltaResult or a StabilityBoundary "
            f"(results that can be checked against the plant); found {type(cert).__name__}. "
            "For a bound you vouch for yourself, pass beta directly"
        )
    v = inner.verify(recompute_norms=False)
    if not v:
        raise InputError(f"the certificate does not verify: {v.reason}")
    if inner.weighted and weight is None:
        raise InputError("the certificate is for a weighted P11: pass its weight= (W_Delta) so "
                         "that it can be checked against this plant")


def check_licence(cert: Any, lft: Any, *, H: int, weight: Any = None) -> None:
    """Raise :class:`InputError` unless ``cert`` licenses ``H``-tap gains for the loop ``lft``.

    Each licence is re-checked for ``lft`` itself, never trusted for its stored numbers: a
    :class:`~robust_oco_cert.certificate.Certificate` (or a result holding one) is verified
    against ``lft``'s ``P11`` (a weighted one against ``weighted_P11(lft, weight)``, so its
    ``weight`` must be given); for a known-Delta result ``‖T‖`` is recomputed for ``lft`` with
    its ``Δ`` and ``β ‖T‖ < 1`` checked; for a stability boundary (of the same ``H``) the loop
    is rebuilt from ``lft`` and its ``Δ`` and the stored extremal norm checked on it. The last
    two hold for the ``Δ`` they were computed with: whether the true plant has that ``Δ`` no
    check can tell.

    Parameters
    ----------
    cert : Certificate, BetaResult, KnownDeltaResult or StabilityBoundary
    lft : Interconnection
        The loop the gains will run in (:func:`~robust_oco_cert.lft.build_lft`).
    H : int
        Their FIR length.
    weight : system or UncertaintyWeight, optional
        ``W_Delta`` of a weighted certificate.
    """
    from .boundary import StabilityBoundary, switched_loop
    from .search import known_delta_beta
    from .search_results import KnownDeltaResult
    from .structure import weighted_P11

    check_licence_form(cert, H=H, weight=weight)
    if isinstance(cert, StabilityBoundary | KnownDeltaResult):
        if isinstance(cert, StabilityBoundary):
            loop = switched_loop((lft.A, lft.B), lft.baseline, cert.uncertainty, H=H,
                                 estimator=lft.estimator)
            ok = loop.nz == cert.loop.nz and loop.n_vertices == cert.loop.n_vertices and \
                cert.certificate.bound(loop.vertices(cert.beta)) < 1.0
        else:
            T = known_delta_beta(lft, cert.uncertainty, norm=cert.norm).norm_bound.upper
            ok = T == 0.0 or cert.beta * T < 1.0
        if not ok:
            raise InputError(f"cert ({type(cert).__name__}, beta = {cert.beta!r}) does not hold "
                             "for this loop with its uncertainty; compute it for this plant")
        return
    inner = getattr(cert, "certificate", cert)  # a BetaResult's
    v = inner.verify(against=weighted_P11(lft, weight) if inner.weighted else lft)
    if not v:
        raise InputError(f"cert does not hold for this plant: {v.reason}")
