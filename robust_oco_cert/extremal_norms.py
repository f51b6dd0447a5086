"""Extremal-norm certificates: upper bounds on a joint spectral radius, checked without solvers.

* :class:`QuadraticNorm` — ``P ≻ 0`` with ``Π' P Π ⪯ γ² P`` for every product ``Π`` of length
  ``k`` (a semidefinite program solved by cvxpy/Clarabel, bisection on ``γ``): ``JSR ≤ γ^{1/k}``.
* :class:`PolytopeNorm` — the invariant polytope of Guglielmi and Protasov (Found. Comput. Math.
  13, 2013) grown from the leading eigenvector of a candidate product; when it closes it proves
  that the candidate is spectrum-maximising. Up to dimension 4 the polytope is kept as a convex
  hull (Qhull), rebuilt every few levels, and the coefficients of the certificate are
  barycentric coordinates in a facet. When it keeps growing, the words of its largest vertices
  contain products of a larger rate (the algorithm's own test of the candidate):
  :func:`hull_polytope` joins them into the best product it finds, and the search restarts
  from it.

Both bounds are recomputed from the stored floating-point data with explicit rounding margins
(module docstring of :mod:`~robust_oco_cert.joint_spectral_radius`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._solvers import solve as solve_problem
from ._validation import check_count, read_only
from .exceptions import DimensionError, SolverError
from .matrix_products import (
    as_family,
    best_concatenation,
    check_sequence,
    primitive,
    product,
    product_rate,
    products_with_error,
)
from .rounding import UNIT_ROUNDOFF, gamma_n

__all__ = ["QuadraticNorm", "PolytopeNorm", "polytope_norm", "quadratic_norm",
           "invariant_polytope", "hull_polytope", "quadratic_certificate", "grown_as_hull"]

#: Relative slack with which an image counts as inside the polytope (enters the bound).
_INSIDE_TOL = 1e-10
#: Largest dimension for which the polytope is grown as a convex hull (Qhull) instead of by LPs
#: (hulls of thousands of points in 5 and 6 dimensions took minutes per level).
HULL_MAX_DIM = 4
#: Largest number of matrices for which the polytope is grown as a convex hull.
HULL_MAX_MATRICES = 8


def grown_as_hull(n: int, m: int) -> bool:
    """Whether the polytope of ``m`` matrices of size ``n`` is grown as a convex hull.

    Qhull needs two dimensions and is fast up to ``HULL_MAX_DIM`` dimensions and
    ``HULL_MAX_MATRICES`` matrices; otherwise the polytope is grown by LPs.
    """
    return 1 < n <= HULL_MAX_DIM and m <= HULL_MAX_MATRICES

#: Relative excess of a product's rate over the candidate's that makes it a better candidate.
_BETTER = 1e-9
#: Relative width of the bisection on ``γ`` of the quadratic norm.
_GAMMA_RTOL = 1e-6
#: Cutting planes of :func:`quadratic_norm`: all inequalities at once up to this many
#: products, else start with and add this many per round, for at most this many rounds.
_CUT_DIRECT = 64
_CUT_STEP = 20
_CUT_ROUNDS = 50
#: Most products a quadratic norm is built on (by cutting planes beyond ``_CUT_DIRECT``).
MAX_LIFT_PRODUCTS = 65536


# --------------------------------------------------------------------------------------------
# certificates
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class QuadraticNorm:
    """Quadratic extremal-norm certificate ``‖x‖_P = sqrt(x' P x)`` on products of one length.

    Certifies ``JSR ≤ (max_{Π ∈ Σ^k} ‖Π‖_P)^{1/k}``.

    Attributes
    ----------
    P : ndarray, shape (n, n)
        Symmetric positive definite matrix of the norm (read-only).
    length : int
        Length ``k`` of the products the norm is checked on.
    gamma : float
        Value of ``max ‖Π‖_P`` the solver aimed at (the certified value is :meth:`bound`).

    Examples
    --------
    >>> c = QuadraticNorm(P=np.eye(2), length=1, gamma=0.5)
    >>> round(c.bound([[[0.5, 0.0], [0.0, 0.25]]]), 12)
    0.5
    """

    P: np.ndarray
    length: int
    gamma: float

    def bound(self, matrices: Any) -> float:
        """Certified upper bound on the JSR of ``matrices``, recomputed without any solver.

        Returns ``inf`` if ``P`` cannot be shown positive definite.
        """
        A = as_family(matrices)
        P = 0.5 * (self.P + self.P.T)
        n = P.shape[0]
        if A.shape[1] != n:
            raise DimensionError(f"matrices must be {n} x {n} for this norm; found {A.shape[1:]}")
        ev = np.linalg.eigvalsh(P)
        pe = 4 * n * UNIT_ROUNDOFF * float(np.linalg.norm(P))
        p_lo, p_hi = float(ev[0]) - pe, float(ev[-1]) + pe
        if not p_lo > 0:
            return math.inf
        X, _, err = products_with_error(A, self.length)
        g2 = max(self.gamma, 1e-300) ** 2
        worst = 0.0
        for Xi, Ei in zip(X, err, strict=True):
            S = g2 * P - Xi.T @ P @ Xi
            S = 0.5 * (S + S.T)
            Se = gamma_n(2 * n + 2) * (g2 * np.abs(P) + np.abs(Xi).T @ np.abs(P) @ np.abs(Xi))
            s_lo = float(np.linalg.eigvalsh(S)[0]) - float(np.linalg.norm(Se)) \
                - 4 * n * UNIT_ROUNDOFF * float(np.linalg.norm(S))
            q2 = g2 - s_lo / p_hi if s_lo >= 0 else g2 - s_lo / p_lo
            # rounding of the product itself: ||Π - fl(Π)||_P <= sqrt(p_hi/p_lo) ||E||_2
            q = math.sqrt(max(q2, 0.0)) + math.sqrt(p_hi / p_lo) * float(np.linalg.norm(Ei))
            worst = max(worst, q)
        return worst ** (1.0 / self.length) * (1.0 + 4 * UNIT_ROUNDOFF)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready data."""
        return {"kind": "quadratic", "P": self.P.tolist(), "length": self.length,
                "gamma": self.gamma}


@dataclass(frozen=True, eq=False)
class PolytopeNorm:
    """Polytope extremal-norm certificate: the unit ball is ``absconv{±v_1, …, ±v_N}``.

    For every matrix ``A_i`` and vertex ``v_j`` it stores coefficients ``c_ij`` with
    ``A_i v_j ≈ V c_ij``; then ``‖A_i v_j‖_P ≤ ‖c_ij‖_1 + ‖A_i v_j − V c_ij‖_P`` and, the
    polytope containing ``±`` the columns of the basis ``V_B`` (``n`` vertices), ``‖r‖_P ≤
    ‖V_B^{-1} r‖_1 ≤ sqrt(n) ‖r‖_2 / σ_min(V_B)``. With rounding margins on the recomputed
    residuals and on ``σ_min`` this certifies ``JSR ≤ max_i ‖A_i‖_P``.

    Attributes
    ----------
    V : ndarray, shape (n, N)
        Vertices (columns, read-only).
    coefficients : tuple of scipy.sparse.csc_matrix, shape (N, N)
        ``coefficients[i][:, j] = c_ij``.
    basis : tuple of int
        ``n`` columns of ``V`` that form a basis of ``R^n``.
    candidate : tuple of int
        Index sequence of the product whose leading eigenvector generated the polytope.

    Examples
    --------
    >>> import scipy.sparse as sp
    >>> V = np.eye(2)
    >>> C = (sp.csc_matrix(np.diag([0.5, 0.25])),)
    >>> round(PolytopeNorm(V=V, coefficients=C, basis=(0, 1), candidate=(0,)).bound(
    ...     [[[0.5, 0.0], [0.0, 0.25]]]), 12)
    0.5
    """

    V: np.ndarray
    coefficients: tuple[Any, ...]
    basis: tuple[int, ...]
    candidate: tuple[int, ...]

    @property
    def n_vertices(self) -> int:
        """Number of vertex pairs ``±v_j``."""
        return int(self.V.shape[1])

    def bound(self, matrices: Any) -> float:
        """Certified upper bound on ``max_i ‖A_i‖_P`` (hence on the JSR), solver-free.

        Returns ``inf`` if the basis cannot be shown invertible.
        """
        A = as_family(matrices)
        V = self.V
        n, N = V.shape
        if A.shape[1] != n or len(self.coefficients) != A.shape[0]:
            raise DimensionError(
                f"the certificate is for {len(self.coefficients)} matrices of size {n}; found "
                f"{A.shape[0]} of size {A.shape[1]}"
            )
        sv = np.linalg.svd(V[:, list(self.basis)], compute_uv=False)
        s_min = float(sv[-1]) - 10 * n * UNIT_ROUNDOFF * float(sv[0])
        if not s_min > 0:
            return math.inf
        to_p = math.sqrt(n) / s_min
        absV = np.abs(V)
        worst = 0.0
        for Ai, Ci in zip(A, self.coefficients, strict=True):
            C = Ci.toarray()
            X = Ai @ V
            R = X - V @ C
            err = gamma_n(n + N + 1) * (np.abs(Ai) @ absV + absV @ np.abs(C))
            r2 = np.sqrt((R**2).sum(axis=0)) + np.sqrt((err**2).sum(axis=0))
            c1 = np.abs(C).sum(axis=0) * (1.0 + gamma_n(N))
            worst = max(worst, float((c1 + to_p * r2 * (1.0 + gamma_n(n))).max()))
        return worst * (1.0 + 4 * UNIT_ROUNDOFF)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready data (coefficients as ``(row, column, value)`` triplets per matrix)."""
        coo = [c.tocoo() for c in self.coefficients]
        return {"kind": "polytope", "V": self.V.tolist(), "basis": list(self.basis),
                "candidate": list(self.candidate),
                "coefficients": [[c.row.tolist(), c.col.tolist(), c.data.tolist()] for c in coo]}


# --------------------------------------------------------------------------------------------
# upper bound 1: invariant polytope
# --------------------------------------------------------------------------------------------
def _absconv_coeffs(V: np.ndarray, x: np.ndarray) -> tuple[float, np.ndarray] | None:
    """``min ‖c‖_1 s.t. V c = x`` by an LP (HiGHS); ``None`` if the LP fails."""
    N = V.shape[1]
    from scipy.optimize import linprog  # lazy: keeps the package import light

    res = linprog(np.ones(2 * N), A_eq=np.hstack([V, -V]), b_eq=x, bounds=(0, None),
                  method="highs")
    if res.status != 0:
        return None
    c = res.x[:N] - res.x[N:]
    return float(np.abs(c).sum()), c


def polytope_norm(
    matrices: Any, candidate: Sequence[int], *, max_vertices: int = 2000
) -> PolytopeNorm | None:
    """Run the invariant-polytope algorithm from the product ``candidate``.

    Returns the certificate if the polytope closes within ``max_vertices`` vertices (then
    ``JSR = ρ(Π)^{1/k}``, up to the margin of :meth:`PolytopeNorm.bound`), else ``None``.

    Examples
    --------
    >>> A = [[[1.0, 1.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 1.0]]]
    >>> c = polytope_norm(A, [0, 1])
    >>> c.n_vertices, round(c.bound(A), 9)
    (6, 1.618033989)
    """
    A = as_family(matrices)
    seq = primitive(check_sequence(candidate, A.shape[0], "candidate"))
    max_vertices = check_count(max_vertices, "max_vertices", minimum=1, maximum=10**5)
    return invariant_polytope(A, seq, max_vertices)


def invariant_polytope(
    A: np.ndarray, seq: tuple[int, ...], max_vertices: int
) -> PolytopeNorm | None:
    """Guglielmi–Protasov algorithm with the candidate ``seq``; ``None`` if it does not close."""
    m, n, _ = A.shape
    if grown_as_hull(n, m):
        return hull_polytope(A, seq, max_vertices=max_vertices)[0]
    lam = product_rate(A, seq)
    if not lam > 0:
        return None
    An = A / lam
    Pi = product(An, seq)
    w, vec = np.linalg.eig(Pi)
    order = np.argsort(-np.abs(w))
    lead = w[order[0]]
    if abs(lead.imag) > 1e-9 * abs(lead):
        return None  # complex leading eigenvalue: a real polytope cannot be invariant
    v = np.real(vec[:, order[0]])
    v /= np.linalg.norm(v)
    verts = [v]
    for s in seq[:-1]:
        v = An[s] @ v
        verts.append(v)
    V = np.array(verts).T
    queue = list(range(V.shape[1]))
    cols: list[list[tuple[int, np.ndarray]]] = [[] for _ in range(m)]  # (vertex j, coeffs)
    while queue:
        j = queue.pop(0)
        X = An @ V[:, j]  # (m, n)
        for i in range(m):
            x = X[i]
            got = _absconv_coeffs(V, x)
            if got is not None and got[0] <= 1.0 + _INSIDE_TOL:
                cols[i].append((j, got[1]))
                continue
            if V.shape[1] >= max_vertices:
                return None
            V = np.hstack([V, x[:, None]])
            c = np.zeros(V.shape[1])
            c[-1] = 1.0
            cols[i].append((j, c))
            queue.append(V.shape[1] - 1)
    if np.linalg.matrix_rank(V) < n:
        return None
    # basis: n columns by QR with pivoting
    import scipy.sparse as sp
    from scipy.linalg import qr  # lazy: keeps the package import light

    _, _, piv = qr(V, pivoting=True, mode="economic")
    basis = tuple(int(p) for p in sorted(piv[:n]))
    N = V.shape[1]
    coeffs = []
    for i in range(m):
        C = np.zeros((N, N))
        for j, c in cols[i]:
            C[: c.size, j] = lam * c
        coeffs.append(sp.csc_matrix(C))
    return PolytopeNorm(V=read_only(V, dtype=None), coefficients=tuple(coeffs), basis=basis,
                        candidate=seq)


def _leading_orbit(An: np.ndarray, seq: tuple[int, ...]) -> tuple[np.ndarray, list] | None:
    """Return the leading eigenvector of the normalised candidate and its orbit over a period."""
    w, vec = np.linalg.eig(product(An, seq))
    lead = int(np.argmax(np.abs(w)))
    if abs(w[lead].imag) > 1e-9 * abs(w[lead]):
        return None  # complex leading eigenvalue: a real polytope cannot be invariant
    v = np.real(vec[:, lead])
    v = v / np.linalg.norm(v)
    verts, words = [v], [()]
    for s in seq[:-1]:
        v = An[s] @ v
        verts.append(v)
        words.append(words[-1] + (s,))
    return np.array(verts), words


def _best_suffix(An: np.ndarray, word: tuple[int, ...]) -> tuple[float, tuple[int, ...]]:
    """Largest ``log ρ/k`` over the suffixes of ``word`` (each repeated periodically)."""
    if not word:
        return -math.inf, ()
    n = An.shape[1]
    S, log_s = np.eye(n), 0.0
    mats, logs = np.empty((len(word), n, n)), np.empty(len(word))
    for k, a in enumerate(reversed(word)):
        S = S @ An[a]
        top = float(np.abs(S).max())
        if top == 0.0:
            mats[k:], logs[k:] = 0.0, 0.0
            break
        S, log_s = S / top, log_s + math.log(top)
        mats[k], logs[k] = S, log_s
    with np.errstate(divide="ignore"):
        rate = (np.log(np.abs(np.linalg.eigvals(mats)).max(axis=1)) + logs) / np.arange(
            1, len(word) + 1)
    k = int(np.argmax(rate))
    return float(rate[k]), tuple(word[len(word) - 1 - k:])


#: Largest (images x facets) tested in one level of the hull growth; beyond it the growth
#: gives up (it bounds the time and memory of a level).
_HULL_WORK = 4e8
#: Qhull options of the growing hull: joggled input (simplicial facets, no precision merges);
#: the growth only steers the search, the certificate is checked on the exact vertices.
_QHULL_GROWTH = "QJ"
#: Levels between rebuilds of the growing hull (a rebuild costs as much as testing several
#: levels of images against the last hull, which stays valid: it lies inside the current one).
_HULL_EVERY = 5
#: Facets sampled for the start of the walk of :func:`_exit_facets`.
_WALK_STARTS = 256
#: Rows per block of the image-facet products (bounds their memory to about 64 MB).
_BLOCK = 1024


def _facet_values(X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Return ``max_k F_k · x`` for every row ``x`` of ``X``, in blocks of rows and facets."""
    out = np.full(X.shape[0], -np.inf)
    for a in range(0, X.shape[0], _BLOCK):
        for b in range(0, F.shape[0], 8 * _BLOCK):
            out[a:a + _BLOCK] = np.maximum(out[a:a + _BLOCK],
                                           (X[a:a + _BLOCK] @ F[b:b + 8 * _BLOCK].T).max(axis=1))
    return out


def _hull(V: np.ndarray, options: str | None = None) -> Any:
    """Convex hull of ``±V`` (Qhull; ``options`` as for :class:`scipy.spatial.ConvexHull`)."""
    from scipy.spatial import ConvexHull  # lazy: keeps the package import light

    return ConvexHull(np.vstack([V, -V]), qhull_options=options)


def _exit_facets(X: np.ndarray, F: np.ndarray, neighbors: np.ndarray) -> np.ndarray:
    """Facet of largest ``F_k · x`` for every row ``x`` of ``X``, found by walking the hull.

    From the best of a few sampled facets each point moves to its best neighbouring facet
    while that one is better. The walk can stop at a tie or a near-tie short of the maximum;
    the caller confirms each facet by its barycentric coordinates.
    """
    S = np.linspace(0, len(F) - 1, min(_WALK_STARTS, len(F))).astype(int)
    top = S[np.argmax(X @ F[S].T, axis=1)]
    cur = np.einsum("ki,ki->k", X, F[top])
    act = np.arange(len(X))
    for _ in range(len(F)):
        if not act.size:
            break
        nb = neighbors[top[act]]
        vals = np.einsum("ki,kli->kl", X[act], F[nb])
        j = np.argmax(vals, axis=1)
        v = vals[np.arange(act.size), j]
        up = v > cur[act]
        top[act[up]], cur[act[up]] = nb[up, j[up]], v[up]
        act = act[up]
    return top


def _hull_certificate(A: np.ndarray, lam: float, V: np.ndarray, seq: tuple[int, ...]
                      ) -> PolytopeNorm:
    """Coefficients of every image ``A_i v_j / lam`` in barycentric coordinates of a facet.

    The facet an image's ray leaves by is the one of largest value (:func:`_exit_facets`,
    confirmed by the coordinates); Qhull triangulates
    non-simplicial facets, so when that simplex's coordinates are not all non-negative the
    simplices sharing its hyperplane are tried, and an LP is the last resort.
    """
    import scipy.sparse as sp
    from scipy.linalg import qr  # lazy: keeps the package import light

    m, n, _ = A.shape
    N = V.shape[0]
    hull = _hull(V, _QHULL_GROWTH)  # joggled: simplicial facets (the ties below are rare)
    pts = np.vstack([V, -V])
    F = hull.equations[:, :-1] / -hull.equations[:, -1:]
    X = np.einsum("aij,bj->abi", A / lam, V).reshape(-1, n)  # row i N + j: image of v_j by A_i
    top = _exit_facets(X, F, hull.neighbors)
    simp = hull.simplices[top]  # (m N, n) point indices
    M = np.transpose(pts[simp], (0, 2, 1))
    # near-singular simplices (a joggled hull can have slivers) go to the slow path
    flat = ~(np.abs(np.linalg.det(M)) > 1e-12 * np.prod(np.linalg.norm(M, axis=1), axis=1))
    M[flat] = np.eye(n)
    c = np.linalg.solve(M, X[:, :, None])[:, :, 0]
    val = np.einsum("ki,ki->k", X, F[top])
    ok = ~flat & np.all(c >= -1e-9 * np.abs(val)[:, None], axis=1)
    rows, cols, vals = [], [], []
    sign = np.where(simp < N, 1.0, -1.0)
    good = np.flatnonzero(ok)
    rows.append((simp[good] % N).ravel())
    cols.append(np.repeat(good, n))
    vals.append((sign[good] * c[good] * lam).ravel())
    for r in np.flatnonzero(~ok):  # ties and degenerate simplices: the slow path
        x, done = X[r], False
        fv = F @ x
        best = float(fv.max())
        for k in np.flatnonzero(fv >= best - 1e-9 * abs(best)):
            idx = hull.simplices[k]
            try:
                cc = np.linalg.solve(pts[idx].T, x)
            except np.linalg.LinAlgError:
                continue
            if cc.min() >= -1e-9 * abs(best):
                rows.append(idx % N)
                cols.append(np.full(n, r))
                vals.append(np.where(idx < N, 1.0, -1.0) * cc * lam)
                done = True
                break
        if not done:
            got = _absconv_coeffs(V.T, x)
            if got is not None:
                rows.append(np.arange(N))
                cols.append(np.full(N, r))
                vals.append(lam * got[1])
    R, Cc, W = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    coeffs = []
    for i in range(m):  # column r = i N + j belongs to matrix i, vertex j
        sel = (Cc >= i * N) & (Cc < (i + 1) * N)
        coeffs.append(sp.csc_matrix((W[sel], (R[sel], Cc[sel] - i * N)), shape=(N, N)))
    _, _, piv = qr(V.T, pivoting=True, mode="economic")
    return PolytopeNorm(V=read_only(V.T.copy(), dtype=None), coefficients=tuple(coeffs),
                        basis=tuple(int(p) for p in sorted(piv[:n])), candidate=seq)


def hull_polytope(
    A: np.ndarray, seq: tuple[int, ...], *, max_levels: int = 400, check_every: int = 10,
    max_vertices: int = 20000, slack: float = _INSIDE_TOL,
) -> tuple[PolytopeNorm | None, tuple[int, ...] | None]:
    """Grow the invariant polytope of the candidate ``seq`` as a convex hull (``n ≤ 4``).

    Level ``k`` adds the images ``A_i v / ρ(Π)^{1/p}`` of the points added at level ``k − 1``
    that fall outside the hull. The hull is rebuilt (and the points inside it dropped) every
    five levels; in between, images are tested against the last hull, which lies
    inside the current one, so an image found inside is inside. Every ``check_every`` levels
    the suffixes of the words of the 20 largest points are tested as periodic products, and
    when one beats the candidate they are joined with it
    (:func:`~robust_oco_cert.matrix_products.best_concatenation`). An image counts as inside
    when it is outside by at most ``slack`` (relative); the certificate's bound then exceeds
    ``ρ(Π)^{1/p}`` by about that much.

    Returns
    -------
    (PolytopeNorm or None, tuple or None)
        The certificate if the polytope closed (check it with :meth:`PolytopeNorm.bound`);
        else a product found with a rate above the candidate's by more than ``1e-9``
        (relative), if one was found; ``(None, None)`` when neither happened within the
        budget, or the candidate's leading eigenvalue is complex.
    """
    from scipy.spatial import QhullError  # lazy: keeps the package import light

    if A.shape[1] == 1:  # an interval: Qhull needs two dimensions, the LP version does not
        return invariant_polytope(A, seq, max_vertices), None
    lam = product_rate(A, seq)
    if not lam > 0:
        return None, None
    An = A / lam
    got = _leading_orbit(An, seq)
    if got is None:
        return None, None
    V, words = got
    n = A.shape[1]
    for _ in range(n):  # images without pruning until the vertices span R^n
        if np.linalg.matrix_rank(V) == n:
            break
        X = np.einsum("aij,bj->bai", An, V).reshape(-1, n)
        words = words + [w + (i,) for w in words for i in range(A.shape[0])]
        V = np.vstack([V, X])
    imaged = np.zeros(len(V), dtype=bool)
    for level in range(max_levels + 1):
        if level % _HULL_EVERY == 0:  # rebuild the hull and drop the points inside it
            try:  # a fresh hull (Qhull's incremental mode crashed on some inputs)
                hull = _hull(V, _QHULL_GROWTH)
            except QhullError:  # the orbit spans a subspace only
                return None, None
            keep = np.unique(hull.vertices % len(V))
            V, imaged, words = V[keep], imaged[keep], [words[k] for k in keep]
            if len(V) > max_vertices:
                return None, None
            F = hull.equations[:, :-1] / -hull.equations[:, -1:]
        if level and level % check_every == 0:
            best, pool = math.log1p(_BETTER), [seq]
            for q in np.argsort(-np.linalg.norm(V, axis=1))[:20]:
                r, w = _best_suffix(An, words[q])
                if w:
                    pool.append(primitive(w))
                best = max(best, r)
            if best > math.log1p(_BETTER):
                return None, best_concatenation(An, pool)[1]
        frontier = np.flatnonzero(~imaged)
        if F.shape[0] * frontier.size * A.shape[0] > _HULL_WORK:
            return None, None
        X = np.einsum("aij,bj->bai", An, V[frontier])
        a, i = np.nonzero(_facet_values(X.reshape(-1, n), F).reshape(X.shape[:2]) > 1.0 + slack)
        imaged[:] = True
        if a.size == 0:  # closed: every point's images lie in the hull
            try:
                hull = _hull(V, _QHULL_GROWTH)
                return _hull_certificate(A, lam, V[np.unique(hull.vertices % len(V))], seq), None
            except QhullError:
                return None, None
        V = np.vstack([V, X[a, i]])
        imaged = np.concatenate([imaged, np.zeros(a.size, dtype=bool)])
        words += [words[frontier[q]] + (int(j),) for q, j in zip(a, i, strict=True)]
    return None, None


# --------------------------------------------------------------------------------------------
# upper bound 2: quadratic norm on lifted products
# --------------------------------------------------------------------------------------------
class _QuadraticProblem:
    """``exists P ⪰ I : X_i' P X_i ⪯ g2 P`` for every ``i``, with ``g2`` a parameter."""

    def __init__(self, X: np.ndarray) -> None:
        import cvxpy as cp

        n = X.shape[1]
        self.P = cp.Variable((n, n), symmetric=True)
        self.g2 = cp.Parameter(nonneg=True)
        cons = [self.P >> np.eye(n)]
        for Xi in X:
            S = self.g2 * self.P - Xi.T @ self.P @ Xi
            cons.append(0.5 * (S + S.T) >> 0)
        cons.append(cp.trace(self.P) <= 1e6 * n)
        self.prob = cp.Problem(cp.Minimize(0), cons)

    def solve(self, g2: float) -> np.ndarray | None:
        self.g2.value = g2
        try:  # a failed or infeasible solve only means "no norm at this gamma": nothing is trusted
            solve_problem(self.prob, "CLARABEL", what="the quadratic-norm SDP of the JSR bound",
                  hint="the bound falls back to a larger gamma")
        except SolverError:
            return None
        if self.P.value is None:
            return None
        return np.array(self.P.value)


def _cutting_planes(X: np.ndarray, g2: float) -> np.ndarray | None:
    """``P`` with ``X_i' P X_i ⪯ g2 P`` for every ``i``, imposing only the violated ones.

    Up to ``_CUT_DIRECT`` matrices all inequalities enter at once. Beyond, the SDP starts from
    the ``_CUT_STEP`` matrices of largest 2-norm; each ``P`` found is checked against all of
    them (in floating point: the certificate is verified later with rounding margins) and the
    ``_CUT_STEP`` most violated are added, until none is. A subset that is infeasible proves
    the whole set infeasible, so ``None`` is returned at once.
    """
    if len(X) <= _CUT_DIRECT:
        return _QuadraticProblem(X).solve(g2)
    active = np.argsort(-np.linalg.norm(X, 2, axis=(1, 2)))[:_CUT_STEP]
    for _ in range(_CUT_ROUNDS):
        P = _QuadraticProblem(X[active]).solve(g2)
        if P is None:
            return None
        try:
            L = np.linalg.cholesky(0.5 * (P + P.T)).T
        except np.linalg.LinAlgError:
            return None
        gain2 = np.linalg.norm(L @ X @ np.linalg.inv(L), 2, axis=(1, 2)) ** 2
        viol = np.setdiff1d(np.flatnonzero(gain2 > g2), active)
        if not viol.size:
            return P
        active = np.concatenate([active, viol[np.argsort(-gain2[viol])][:_CUT_STEP]])
    return None


def quadratic_norm(matrices: Any, gamma: float, *, length: int = 1) -> QuadraticNorm | None:
    """Solve ``P ⪰ I, Π' P Π ⪯ γ² P`` for the products of one length (cvxpy, Clarabel).

    Beyond 64 products the inequalities are imposed by cutting planes (only those the last
    ``P`` violates are added). Returns the candidate norm (check it with
    :meth:`QuadraticNorm.bound`: the solver's claim is not trusted) or ``None`` if the solver
    finds no such ``P``.

    Examples
    --------
    >>> q = quadratic_norm([[[0.5, 1.0], [0.0, 0.5]]], 0.9)
    >>> q is not None and q.bound([[[0.5, 1.0], [0.0, 0.5]]]) < 0.91
    True
    """
    A = as_family(matrices)
    length = check_count(length, "length", minimum=1, maximum=16)
    X, _, _ = products_with_error(A, length)
    P = _cutting_planes(X, float(gamma) ** (2 * length))
    if P is None:
        return None
    return QuadraticNorm(P=read_only(0.5 * (P + P.T), dtype=None), length=length,
                         gamma=float(gamma) ** length)


def quadratic_certificate(A: np.ndarray, k: int, lower: float) -> QuadraticNorm:
    """Best quadratic norm on the products of length ``k`` (bisection on ``γ``), certified.

    Beyond ``_CUT_DIRECT`` products each bisection step imposes them by cutting planes.
    """
    X, _, _ = products_with_error(A, k)
    scale = lower**k if lower > 0 else float(np.linalg.norm(X, 2, axis=(1, 2)).max()) or 1.0
    Xs = X / scale
    hi = float(np.linalg.norm(Xs, 2, axis=(1, 2)).max()) * (1 + 1e-9)
    lo = 1.0 - 1e-12 if lower > 0 else 0.0
    best = QuadraticNorm(P=read_only(np.eye(A.shape[1]), dtype=None), length=k, gamma=hi * scale)
    best_up = best.bound(A)
    prob = _QuadraticProblem(Xs) if len(Xs) <= _CUT_DIRECT else None  # reused across steps
    while hi - lo > _GAMMA_RTOL * hi:
        mid = 0.5 * (lo + hi)
        P = prob.solve(mid**2) if prob is not None else _cutting_planes(Xs, mid**2)
        if P is None:
            lo = mid
            continue
        cand = QuadraticNorm(P=read_only(0.5 * (P + P.T), dtype=None), length=k, gamma=mid * scale)
        up = cand.bound(A)
        if up < best_up:
            best, best_up = cand, up
        if up ** k <= mid * scale * (1 + 1e-6):
            hi = mid
        else:  # the solver's P does not verify at this level: do not go lower
            break
    return best
