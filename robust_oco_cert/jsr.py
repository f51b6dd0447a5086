"""Joint spectral radius of a finite set of matrices, bracketed from both sides.

For ``Σ = {A_1, …, A_m}`` the joint spectral radius is
``JSR(Σ) = lim_k max_{Π ∈ Σ^k} ‖Π‖^{1/k}``. For every product ``Π`` of length ``k``,
``ρ(Π)^{1/k} ≤ JSR(Σ)`` (a lower bound with the product as its witness), and for every norm
``‖·‖`` and every ``k``, ``JSR(Σ) ≤ max_{Π ∈ Σ^k} ‖Π‖^{1/k}`` (an upper bound; ``‖·‖`` is an
*extremal* norm when the two meet) [1]_.

:func:`jsr` returns a :class:`JSRBracket`:

* **lower bound** — a branch-and-bound search over products in the spirit of Gripenberg [2]_:
  products are extended level by level, a branch is kept while the norm of its product still
  exceeds the lower bound, and the
  largest ``ρ(Π)^{1/k}`` seen is the bound, with the product and its index sequence;
* **upper bound** — an extremal-norm certificate that is re-checked without trusting any solver:

  - :class:`PolytopeNorm` — the invariant-polytope algorithm of Guglielmi and Protasov [3]_:
    from the leading eigenvector of a candidate spectrum-maximising product ``Π`` of length
    ``k``, the polytope ``absconv{±v_j}`` is grown by the images ``A_i v_j / ρ(Π)^{1/k}`` until
    it is invariant. When it terminates it *proves* ``JSR = ρ(Π)^{1/k}`` (the bracket is exact
    up to the rounding margin of the check). Each image is written as ``A_i v_j = V c_ij + r_ij``
    with the coefficients ``c_ij`` of a linear program; the check recomputes ``r_ij`` and bounds
    it with explicit rounding margins, so ``‖A_i‖_P ≤ max_j (‖c_ij‖_1 + ‖r_ij‖_P)`` holds for the
    stored floating-point data.
  - :class:`QuadraticNorm` — a matrix ``P ≻ 0`` with ``Π' P Π ⪯ γ² P`` for every product ``Π``
    of length ``k`` (a semidefinite program solved by cvxpy/Clarabel, bisection on ``γ``), so
    ``JSR ≤ γ^{1/k}``. The check recomputes the products and ``γ² P − Π' P Π`` and bounds their
    eigenvalues with rounding margins.

Every ``upper`` stored in a result is the value recomputed by the certificate's ``bound``;
:meth:`JSRBracket.verify` recomputes both ends from the stored data.

References
----------
.. [1] R. Jungers, *The Joint Spectral Radius: Theory and Applications*, Springer, 2009.
   doi:10.1007/978-3-540-95980-9
.. [2] G. Gripenberg, "Computing the joint spectral radius", Linear Algebra Appl. 234, 1996.
   doi:10.1016/0024-3795(94)00082-4
.. [3] N. Guglielmi, V. Protasov, "Exact computation of joint spectral characteristics of linear
   operators", Found. Comput. Math. 13, 2013. doi:10.1007/s10208-012-9121-0
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._solvers import solve as solve_problem
from ._validation import as_finite_array, check_count, check_options, read_only
from .exceptions import DimensionError, InputError, SolverError

__all__ = [
    "METHODS",
    "QuadraticNorm",
    "PolytopeNorm",
    "JSRBracket",
    "jsr",
    "product",
    "product_rate",
    "RunningProduct",
    "WITNESS_MARGIN",
    "best_products",
    "polytope_norm",
    "quadratic_norm",
]

#: Margin by which ``ρ(Π)^{1/k}`` must exceed 1 before a product is called diverging (covers
#: the rounding of the rescaled product and of one eigenvalue computation).
WITNESS_MARGIN = 1e-10
#: Upper-bound methods of :func:`jsr`.
METHODS: tuple[str, ...] = ("auto", "polytope", "quadratic")
#: Unit roundoff of IEEE double precision.
_U = float(np.finfo(float).eps) / 2
#: Relative slack with which an image counts as inside the polytope (enters the bound).
_INSIDE_TOL = 1e-10
#: Relative width of the bisection on ``γ`` of the quadratic norm.
_GAMMA_RTOL = 1e-6
#: Largest number of products of one length the quadratic norm is built on.
_MAX_LIFTED = 64
#: Products evaluated by the lower-bound search (total budget) and kept per level.
_SEARCH_BUDGET = 200_000
_SEARCH_KEEP = 2_000


def _gamma(k: int) -> float:
    """Higham's ``γ_k = k u / (1 − k u)``."""
    return k * _U / (1.0 - k * _U)


def _as_family(matrices: Any) -> np.ndarray:
    arr = as_finite_array(list(matrices) if not isinstance(matrices, np.ndarray)
                          else matrices, "matrices")
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[0] == 0 or arr.shape[1] != arr.shape[2] or arr.shape[1] == 0:
        raise DimensionError(
            "matrices must be a non-empty sequence of square matrices of one size (shape "
            f"(m, n, n)); found shape {arr.shape}"
        )
    out = np.array(arr, dtype=float)
    out.setflags(write=False)
    return out


def product(matrices: Any, sequence: Sequence[int]) -> np.ndarray:
    """Return ``A_{s_k} ⋯ A_{s_2} A_{s_1}`` for the index sequence ``s`` (``s_1`` applied first).

    Parameters
    ----------
    matrices : array_like, shape (m, n, n)
        The family.
    sequence : sequence of int
        Indices into ``matrices``, in the order they act.

    Returns
    -------
    ndarray, shape (n, n)

    Examples
    --------
    >>> product([[[1.0, 1.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 1.0]]], [0, 1]).tolist()
    [[1.0, 1.0], [1.0, 2.0]]
    """
    A = _as_family(matrices)
    seq = _check_sequence(sequence, A.shape[0])
    P = np.eye(A.shape[1])
    for s in seq:
        P = A[s] @ P
    return P


def product_rate(matrices: Any, sequence: Sequence[int]) -> float:
    """Return ``ρ(Π)^{1/k}`` of the product of :func:`product` (rescaled, no overflow).

    Examples
    --------
    >>> round(product_rate([[[1.0, 1.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 1.0]]], [0, 1]), 10)
    1.6180339887
    """
    A = _as_family(matrices)
    seq = _check_sequence(sequence, A.shape[0])
    acc = RunningProduct(A.shape[1])
    for s in seq:
        acc.push(A[s][None])
    return math.exp(float(acc.log_rate()[0]))


class RunningProduct:
    """Products ``Π_b = F_k^{(b)} ⋯ F_1^{(b)}`` of a batch, built one factor at a time.

    Each product is held as ``P_b exp(s_b)`` with ``max |P_b| = 1`` (no overflow);
    :meth:`log_rate` returns ``log ρ(Π_b) / k``, the growth rate per factor of the periodic
    sequence that repeats the ``k`` factors pushed.

    Parameters
    ----------
    n : int
        Size of the square factors.
    batch : int, optional
        Number of products kept side by side.

    Examples
    --------
    >>> acc = RunningProduct(2)
    >>> for F in ([[1.0, 1.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 1.0]]):
    ...     acc.push(np.array([F]))
    >>> round(float(np.exp(acc.log_rate()[0])), 10)
    1.6180339887
    """

    def __init__(self, n: int, batch: int = 1) -> None:
        self.P = np.tile(np.eye(n), (batch, 1, 1))
        self.log_scale = np.zeros(batch)
        self.k = 0

    def push(self, F: np.ndarray) -> None:
        """Multiply every product by its next factor, ``F`` of shape ``(batch, n, n)``."""
        P = F @ self.P
        s = np.abs(P).max(axis=(1, 2))
        with np.errstate(divide="ignore"):
            self.log_scale = self.log_scale + np.log(s)
        self.P = P / np.where(s > 0, s, 1.0)[:, None, None]
        self.k += 1

    def log_rate(self) -> np.ndarray:
        """``log ρ(Π_b) / k`` per product (``-inf`` for a nilpotent or zero product)."""
        if self.k == 0:
            raise InputError("no factor was pushed: the product is the identity")
        with np.errstate(divide="ignore", invalid="ignore"):
            rho = np.abs(np.linalg.eigvals(self.P)).max(axis=1)
            out = (np.log(rho) + self.log_scale) / self.k
        return np.where(np.isneginf(self.log_scale) | (rho == 0.0), -np.inf, out)


def _check_sequence(sequence: Sequence[int], m: int) -> tuple[int, ...]:
    try:
        seq = tuple(int(s) for s in sequence)
    except (TypeError, ValueError) as exc:
        raise InputError(f"sequence must be a sequence of integers; found {sequence!r}") from exc
    if not seq or min(seq) < 0 or max(seq) >= m:
        raise InputError(
            f"sequence must be a non-empty sequence of indices in [0, {m - 1}]; found {seq!r}"
        )
    return seq


def _products_with_error(A: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All ``m^k`` products of length ``k``, their index codes and an entrywise error bound.

    ``|fl(Π) − Π| ≤ ((1 + γ_n)^{k−1} − 1) |A_{s_k}| ⋯ |A_{s_1}|`` (Higham, Lemma 3.5), the
    absolute product computed in floating point and inflated by ``(1 + γ_n)^k``.
    """
    m, n, _ = A.shape
    P, Q = A.copy(), np.abs(A)
    codes = np.arange(m)[:, None]
    for _ in range(k - 1):
        P = np.einsum("aij,bjk->abik", A, P).reshape(-1, n, n)
        Q = np.einsum("aij,bjk->abik", np.abs(A), Q).reshape(-1, n, n)
        codes = np.concatenate((np.tile(codes, (m, 1)), np.repeat(np.arange(m),
                                                                  codes.shape[0])[:, None]), 1)
    g = (1.0 + _gamma(n)) ** k
    return P, codes, (g ** (k - 1) - 1.0) * g * Q if k > 1 else np.zeros_like(Q)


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
        A = _as_family(matrices)
        P = 0.5 * (self.P + self.P.T)
        n = P.shape[0]
        if A.shape[1] != n:
            raise DimensionError(f"matrices must be {n} x {n} for this norm; found {A.shape[1:]}")
        ev = np.linalg.eigvalsh(P)
        pe = 4 * n * _U * float(np.linalg.norm(P))
        p_lo, p_hi = float(ev[0]) - pe, float(ev[-1]) + pe
        if not p_lo > 0:
            return math.inf
        X, _, err = _products_with_error(A, self.length)
        g2 = max(self.gamma, 1e-300) ** 2
        worst = 0.0
        for Xi, Ei in zip(X, err, strict=True):
            S = g2 * P - Xi.T @ P @ Xi
            S = 0.5 * (S + S.T)
            Se = _gamma(2 * n + 2) * (g2 * np.abs(P) + np.abs(Xi).T @ np.abs(P) @ np.abs(Xi))
            s_lo = float(np.linalg.eigvalsh(S)[0]) - float(np.linalg.norm(Se)) \
                - 4 * n * _U * float(np.linalg.norm(S))
            q2 = g2 - s_lo / p_hi if s_lo >= 0 else g2 - s_lo / p_lo
            # rounding of the product itself: ||Π - fl(Π)||_P <= sqrt(p_hi/p_lo) ||E||_2
            q = math.sqrt(max(q2, 0.0)) + math.sqrt(p_hi / p_lo) * float(np.linalg.norm(Ei))
            worst = max(worst, q)
        return worst ** (1.0 / self.length) * (1.0 + 4 * _U)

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
        A = _as_family(matrices)
        V = self.V
        n, N = V.shape
        if A.shape[1] != n or len(self.coefficients) != A.shape[0]:
            raise DimensionError(
                f"the certificate is for {len(self.coefficients)} matrices of size {n}; found "
                f"{A.shape[0]} of size {A.shape[1]}"
            )
        sv = np.linalg.svd(V[:, list(self.basis)], compute_uv=False)
        s_min = float(sv[-1]) - 10 * n * _U * float(sv[0])
        if not s_min > 0:
            return math.inf
        to_p = math.sqrt(n) / s_min
        absV = np.abs(V)
        worst = 0.0
        for Ai, Ci in zip(A, self.coefficients, strict=True):
            C = Ci.toarray()
            X = Ai @ V
            R = X - V @ C
            err = _gamma(n + N + 1) * (np.abs(Ai) @ absV + absV @ np.abs(C))
            r2 = np.sqrt((R**2).sum(axis=0)) + np.sqrt((err**2).sum(axis=0))
            c1 = np.abs(C).sum(axis=0) * (1.0 + _gamma(N))
            worst = max(worst, float((c1 + to_p * r2 * (1.0 + _gamma(n))).max()))
        return worst * (1.0 + 4 * _U)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready data (coefficients as ``(row, column, value)`` triplets per matrix)."""
        coo = [c.tocoo() for c in self.coefficients]
        return {"kind": "polytope", "V": self.V.tolist(), "basis": list(self.basis),
                "candidate": list(self.candidate),
                "coefficients": [[c.row.tolist(), c.col.tolist(), c.data.tolist()] for c in coo]}


@dataclass(frozen=True, eq=False)
class JSRBracket:
    """Result of :func:`jsr`: ``lower ≤ JSR(matrices) ≤ upper``.

    Attributes
    ----------
    lower : float
        ``ρ(Π)^{1/k}`` of the witness product (a proven lower bound up to the rounding of one
        eigenvalue computation).
    upper : float
        Certified upper bound, recomputed from ``certificate`` without any solver.
    witness : tuple of int
        Index sequence of the witness product (first index applied first).
    product : ndarray
        The witness product ``A_{s_k} ⋯ A_{s_1}``.
    certificate : PolytopeNorm or QuadraticNorm
        The extremal-norm certificate of ``upper``.
    method : str
        ``"polytope"`` or ``"quadratic"``.
    exact : bool
        Whether the invariant-polytope algorithm terminated with the witness as the
        spectrum-maximising product: then ``JSR = lower`` and ``upper`` differs from it only by
        the rounding margin of the check.
    matrices : ndarray, shape (m, n, n)
        The family (read-only).

    Examples
    --------
    >>> r = jsr([[[1.0, 1.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 1.0]]])
    >>> r.exact, round(r.lower, 9), r.upper - r.lower < 1e-9   # the golden ratio
    (True, 1.618033989, True)
    >>> r.verify()
    True
    """

    lower: float
    upper: float
    witness: tuple[int, ...]
    product: np.ndarray
    certificate: PolytopeNorm | QuadraticNorm
    method: str
    exact: bool
    matrices: np.ndarray

    @property
    def width(self) -> float:
        """Relative width ``upper / lower − 1`` (``inf`` when ``lower = 0``)."""
        return self.upper / self.lower - 1.0 if self.lower > 0 else math.inf

    def verify(self) -> bool:
        """Recompute both ends from the stored data, without any solver.

        Checks that the certificate bounds the JSR by at most ``upper`` and that the witness
        sequence reproduces ``lower`` (to a relative ``1e-9``).
        """
        up = self.certificate.bound(self.matrices)
        lo = product_rate(self.matrices, self.witness)
        return bool(up <= self.upper and abs(lo - self.lower) <= 1e-9 * max(self.lower, 1e-300)
                    and self.lower <= self.upper)

    def __repr__(self) -> str:
        seq = self.witness if len(self.witness) <= 12 else (
            f"{self.witness[:12]}... (length {len(self.witness)})")
        return (
            f"JSRBracket(lower={self.lower:.10g}, upper={self.upper:.10g}, method={self.method!r}"
            f", exact={self.exact}, witness={seq})"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (with the certificate's data)."""
        return {"lower": self.lower, "upper": self.upper, "witness": list(self.witness),
                "method": self.method, "exact": self.exact, "width": self.width,
                "certificate": self.certificate.to_dict()}


# --------------------------------------------------------------------------------------------
# lower bound: branch and bound over products
# --------------------------------------------------------------------------------------------
def _primitive(seq: tuple[int, ...]) -> tuple[int, ...]:
    n = len(seq)
    for p in range(1, n + 1):
        if n % p == 0 and seq == seq[:p] * (n // p):
            return seq[:p]
    return seq


def best_products(
    matrices: Any, *, max_length: int = 16, budget: int = _SEARCH_BUDGET,
    keep: int = _SEARCH_KEEP,
) -> tuple[float, tuple[int, ...]]:
    """Largest ``ρ(Π)^{1/k}`` found by branch and bound over products (a lower bound on the JSR).

    Level ``k`` extends the kept products of level ``k − 1`` by every matrix. A product is kept
    while ``min_{j ≤ k} ‖Π_j‖_2^{1/j}`` over its prefixes exceeds the current lower bound; at
    most ``keep`` per level, the largest first. The search stops at ``max_length``, when no
    product is kept, or when ``budget`` products have been evaluated. What it returns is a
    *found* product: the bound it gives is valid whatever the pruning.

    Returns
    -------
    rate : float
        ``ρ(Π)^{1/k}`` of the best product.
    sequence : tuple of int
        Its primitive index sequence.
    """
    A = _as_family(matrices)
    m, n, _ = A.shape
    P = A.copy()
    codes = np.arange(m)[:, None]
    log_scale = np.zeros(m)
    with np.errstate(divide="ignore"):
        nrm = np.linalg.norm(P, 2, axis=(1, 2))
        bound = np.log(nrm)
        rate = np.log(np.abs(np.linalg.eigvals(P)).max(axis=1))
    best_i = int(np.argmax(rate))
    best, best_seq = float(rate[best_i]), (best_i,)
    used = m
    for k in range(2, max_length + 1):
        alive = bound > best + 1e-12
        if not alive.any() or used >= budget:
            break
        idx = np.flatnonzero(alive)
        if idx.size > keep:
            idx = idx[np.argsort(-bound[idx])[:keep]]
        P, codes, log_scale, bound = P[idx], codes[idx], log_scale[idx], bound[idx]
        # normalise to avoid overflow: P holds Π / exp(log_scale)
        s = np.abs(P).max(axis=(1, 2))
        s = np.where(s > 0, s, 1.0)
        P = P / s[:, None, None]
        log_scale = log_scale + np.log(s)
        P = np.einsum("aij,bjk->abik", A, P).reshape(-1, n, n)
        codes = np.concatenate((np.tile(codes, (m, 1)),
                                np.repeat(np.arange(m), codes.shape[0])[:, None]), axis=1)
        log_scale = np.tile(log_scale, m)
        bound = np.tile(bound, m)
        used += P.shape[0]
        with np.errstate(divide="ignore"):
            bound = np.minimum(bound, (np.log(np.linalg.norm(P, 2, axis=(1, 2))) + log_scale) / k)
            rate = (np.log(np.abs(np.linalg.eigvals(P)).max(axis=1)) + log_scale) / k
        i = int(np.argmax(rate))
        if rate[i] > best + 1e-13:
            best, best_seq = float(rate[i]), tuple(int(c) for c in codes[i])
    seq = _primitive(best_seq)
    return product_rate(matrices, seq), seq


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
    (4, 1.618033989)
    """
    A = _as_family(matrices)
    seq = _primitive(_check_sequence(candidate, A.shape[0]))
    max_vertices = check_count(max_vertices, "max_vertices", minimum=1, maximum=10**5)
    return _invariant_polytope(A, seq, max_vertices)


def _invariant_polytope(
    A: np.ndarray, seq: tuple[int, ...], max_vertices: int
) -> PolytopeNorm | None:
    """Guglielmi–Protasov algorithm with the candidate ``seq``; ``None`` if it does not close."""
    m, n, _ = A.shape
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


def quadratic_norm(matrices: Any, gamma: float, *, length: int = 1) -> QuadraticNorm | None:
    """Solve ``P ⪰ I, Π' P Π ⪯ γ² P`` for the products of one length (cvxpy, Clarabel).

    Returns the candidate norm (check it with :meth:`QuadraticNorm.bound`: the solver's claim
    is not trusted) or ``None`` if the solver finds no such ``P``.

    Examples
    --------
    >>> q = quadratic_norm([[[0.5, 1.0], [0.0, 0.5]]], 0.9)
    >>> q is not None and q.bound([[[0.5, 1.0], [0.0, 0.5]]]) < 0.91
    True
    """
    A = _as_family(matrices)
    length = check_count(length, "length", minimum=1, maximum=16)
    X, _, _ = _products_with_error(A, length)
    P = _QuadraticProblem(X).solve(float(gamma) ** (2 * length))
    if P is None:
        return None
    return QuadraticNorm(P=read_only(0.5 * (P + P.T), dtype=None), length=length,
                         gamma=float(gamma) ** length)


def _quadratic(A: np.ndarray, k: int, lower: float) -> QuadraticNorm:
    """Best quadratic norm on the products of length ``k`` (bisection on ``γ``), certified."""
    X, _, _ = _products_with_error(A, k)
    scale = lower**k if lower > 0 else float(np.linalg.norm(X, 2, axis=(1, 2)).max()) or 1.0
    Xs = X / scale
    hi = float(np.linalg.norm(Xs, 2, axis=(1, 2)).max()) * (1 + 1e-9)
    lo = 1.0 - 1e-12 if lower > 0 else 0.0
    best = QuadraticNorm(P=read_only(np.eye(A.shape[1]), dtype=None), length=k, gamma=hi * scale)
    best_up = best.bound(A)
    prob = _QuadraticProblem(Xs)
    while hi - lo > _GAMMA_RTOL * hi:
        mid = 0.5 * (lo + hi)
        P = prob.solve(mid**2)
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


# --------------------------------------------------------------------------------------------
# entry point
# --------------------------------------------------------------------------------------------
def jsr(
    matrices: Any,
    *,
    method: str = "auto",
    candidate: Sequence[int] | None = None,
    max_length: int = 16,
    lift: int | None = None,
    max_vertices: int = 2000,
) -> JSRBracket:
    """Bracket the joint spectral radius of a finite set of matrices.

    Parameters
    ----------
    matrices : array_like, shape (m, n, n)
        The family ``Σ`` (a single ``n × n`` matrix is a family of one).
    method : {"auto", "polytope", "quadratic"}, optional
        Upper-bound certificate. ``"auto"`` tries the invariant polytope first and falls back
        to the quadratic norm if it does not close (or certifies a larger bound).
    candidate : sequence of int, optional
        Index sequence of a product believed to be spectrum-maximising; used as the starting
        point of the polytope algorithm when it is at least as good as the search's product.
    max_length : int, optional
        Longest product examined by the lower-bound search.
    lift : int, optional
        Length of the products the quadratic norm is built on; default the largest ``k`` with
        ``m^k ≤ 64``, at most 6.
    max_vertices : int, optional
        Largest polytope tried before the polytope algorithm gives up.

    Returns
    -------
    JSRBracket

    Raises
    ------
    DimensionError
        If ``matrices`` is not a non-empty set of square matrices of one size.
    InputError
        On invalid options.

    Examples
    --------
    >>> r = jsr([[[0.5, 0.0], [0.0, -0.2]]])   # one matrix: its spectral radius
    >>> round(r.lower, 12), r.upper < 0.5 * (1 + 1e-5), r.method
    (0.5, True, 'quadratic')
    """
    A = _as_family(matrices)
    check_options(method, "method", METHODS)
    max_length = check_count(max_length, "max_length", minimum=1, maximum=64)
    max_vertices = check_count(max_vertices, "max_vertices", minimum=1, maximum=10**5)
    m, n, _ = A.shape
    if lift is None:
        lift = max(1, min(6, int(math.floor(math.log(_MAX_LIFTED) / math.log(max(m, 2))))))
    lift = check_count(lift, "lift", minimum=1, maximum=16)
    if m**lift > 10 * _MAX_LIFTED:
        raise InputError(f"lift = {lift} gives {m}^{lift} products; at most "
                         f"{10 * _MAX_LIFTED} are accepted")
    lower, seq = best_products(A, max_length=max_length)
    if candidate is not None:
        cand = _primitive(_check_sequence(candidate, m))
        rc = product_rate(A, cand)
        if rc >= lower * (1 - 1e-12):
            lower, seq = rc, cand
    if lower == 0.0:
        # every product found is nilpotent: fall back to the norm bound alone
        method = "quadratic"
    cert: PolytopeNorm | QuadraticNorm | None = None
    upper, used, exact = math.inf, "quadratic", False
    if method in ("auto", "polytope") and lower > 0:
        poly = _invariant_polytope(A, seq, max_vertices)
        if poly is not None:
            upper, cert, used, exact = poly.bound(A), poly, "polytope", True
    if cert is None or (method == "auto" and upper > lower * (1 + 1e-6)):
        if method == "polytope" and cert is None:
            raise SolverError(
                "the invariant-polytope algorithm did not close within max_vertices = "
                f"{max_vertices} (candidate {seq} may not be spectrum-maximising, or its leading "
                "eigenvalue is complex); use method='quadratic' or 'auto'"
            )
        q = _quadratic(A, lift, lower)
        up = q.bound(A)
        if up < upper:
            upper, cert, used, exact = up, q, "quadratic", False
    assert cert is not None
    upper = max(upper, lower)
    return JSRBracket(lower=lower, upper=upper, witness=seq,
                      product=read_only(product(A, seq), dtype=None),
                      certificate=cert, method=used, exact=exact, matrices=A)
