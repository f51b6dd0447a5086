"""Products of a finite set of matrices, and the search for the largest growth rate.

:func:`product` and :func:`product_rate` evaluate one product and its growth rate
``ρ(Π)^{1/k}`` (rescaled: no overflow), :class:`RunningProduct` a batch of them;
:func:`products_with_error` forms all products of one length with an entrywise bound on their
rounding error, for the certificates of :mod:`~robust_oco_cert.extremal_norms`;
:func:`best_products` is the branch-and-bound search for a spectrum-maximising product, the
lower bound of :func:`~robust_oco_cert.joint_spectral_radius.jsr` (G. Gripenberg, "Computing
the joint spectral radius", Linear Algebra Appl. 234, 1996), and
:func:`best_concatenation` improves found products by joining them (the long periods of
lightly damped loops are concatenations of shorter good ones, as mediants in a Farey tree);
:func:`proven_rate` is a *proven* lower bound on ``ρ(Π)^{1/k}``, which is what makes a
diverging witness a proof rather than a floating-point observation.

**Proven rate.** The product is formed by pairwise multiplication with an entrywise bound on
the distance to the exact product (every rounding, and any given error of the factors, is
carried: ``|YZ − fl(ỸZ̃)| ≤ E_Y(|Z̃| + E_Z) + |Ỹ|E_Z + γ_n|Ỹ||Z̃|``). In a real eigenvector basis
``T`` of the computed product, ``B = T⁻¹ Π T`` is enclosed entrywise (with ``X ≈ T⁻¹`` and
``XT = I − F``, ``‖F‖_∞ < 1/2``). For a split of the basis into a leading block ``L`` and the rest
``S`` (grouped by eigenvalue), the cone ``C = {y : ‖y_J‖ ≤ ε ‖y_L‖ for every group J ⊂ S}`` is
mapped into itself by ``B`` with ``‖(By)_L‖ ≥ g ‖y_L‖`` whenever
``‖B_JL‖ + ε Σ_K ‖B_JK‖ ≤ ε g`` for every ``J``, with ``g = σ_min(B_LL) − ε Σ_J ‖B_LJ‖``; then
``‖B^k‖ ≥ c g^k`` and, by Gelfand's formula, ``ρ(Π) ≥ g``. Every quantity enters through an upper
or lower bound, so the result holds for the exact product of the exact factors.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ._validation import as_finite_array, check_count
from .exceptions import DimensionError, InputError
from .rounding import UNIT_ROUNDOFF, gamma_n

__all__ = ["WITNESS_MARGIN", "as_family", "best_concatenation", "best_products",
           "canonical_rotation", "check_sequence", "primitive",
           "product", "product_rate", "products_with_error", "proven_rate", "RunningProduct"]

#: Margin by which ``ρ(Π)^{1/k}`` must exceed 1 before a product is called diverging (covers
#: the rounding of the rescaled product and of one eigenvalue computation).
WITNESS_MARGIN = 1e-10
#: Products evaluated by the lower-bound search (total budget) and kept per level.
_SEARCH_BUDGET = 200_000
_SEARCH_KEEP = 2_000
#: Rotation pairs formed for one join at most, and for one call of the join search.
_JOIN_PAIRS = 12_000
_JOIN_BUDGET = 50_000


def as_family(matrices: Any) -> np.ndarray:
    """Return ``matrices`` as a read-only ``(m, n, n)`` float array (checked)."""
    if not isinstance(matrices, np.ndarray):
        if isinstance(matrices, str | bytes) or not hasattr(matrices, "__iter__"):
            raise DimensionError("matrices must be a non-empty sequence of square matrices of "
                                 f"one size (shape (m, n, n)); found {matrices!r}")
        matrices = list(matrices)
        shapes = {np.shape(M) for M in matrices}
        if len(shapes) > 1:
            raise DimensionError(f"matrices must all have one size; found shapes {sorted(shapes)}")
    arr = as_finite_array(matrices, "matrices")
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
    A = as_family(matrices)
    seq = check_sequence(sequence, A.shape[0])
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
    A = as_family(matrices)
    seq = check_sequence(sequence, A.shape[0])
    # factors scaled to infinity-norm <= 1: the product cannot overflow between rescalings
    c = float(np.abs(A).sum(axis=2).max())
    if not c > 0:
        return 0.0
    An, P, log_s = A / c, np.eye(A.shape[1]), 0.0
    for k, s in enumerate(seq):
        P = An[s] @ P
        if k % 8 == 7 or k == len(seq) - 1:
            top = float(np.abs(P).max())
            if top == 0.0:
                return 0.0
            P, log_s = P / top, log_s + math.log(top)
    rho = float(np.abs(np.linalg.eigvals(P)).max())
    return c * math.exp((math.log(rho) + log_s) / len(seq)) if rho > 0 else 0.0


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


def check_sequence(sequence: Sequence[int], m: int, name: str = "sequence") -> tuple[int, ...]:
    """Return ``sequence`` (the argument ``name``) as a tuple of indices into ``m`` matrices."""
    try:
        seq = tuple(int(s) for s in sequence)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a sequence of integers; found {sequence!r}") from exc
    if not seq or min(seq) < 0 or max(seq) >= m:
        raise InputError(
            f"{name} must be a non-empty sequence of indices in [0, {m - 1}]; found {seq!r}"
        )
    return seq


def products_with_error(A: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
    g = (1.0 + gamma_n(n)) ** k
    return P, codes, (g ** (k - 1) - 1.0) * g * Q if k > 1 else np.zeros_like(Q)


# --------------------------------------------------------------------------------------------
# lower bound: branch and bound over products
# --------------------------------------------------------------------------------------------
def primitive(seq: tuple[int, ...]) -> tuple[int, ...]:
    """Return the shortest period of ``seq`` (``(0, 1, 0, 1)`` -> ``(0, 1)``)."""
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
    A = as_family(matrices)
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
    seq = primitive(best_seq)
    return product_rate(matrices, seq), seq


def canonical_rotation(seq: tuple[int, ...]) -> tuple[int, ...]:
    """Return the smallest cyclic rotation of ``seq`` (one name per periodic sequence)."""
    return min(seq[k:] + seq[:k] for k in range(len(seq))) if seq else seq


def _rotation_products(A: np.ndarray, seq: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Products of every rotation ``seq[k:] + seq[:k]`` as ``R_k exp(s_k)``, ``max |R_k| = 1``."""
    n, L = A.shape[1], len(seq)
    pre, suf = np.empty((L, n, n)), np.empty((L + 1, n, n))
    a, b = np.zeros(L), np.zeros(L + 1)
    P, suf[L] = np.eye(n), np.eye(n)
    log_p = 0.0
    for k, s in enumerate(seq):  # pre[k] exp(a_k) = A_{s_{k-1}} ... A_{s_0}
        pre[k], a[k] = P, log_p
        P = A[s] @ P
        top = max(float(np.abs(P).max()), 1e-300)
        P, log_p = P / top, log_p + math.log(top)
    for k in range(L - 1, -1, -1):  # suf[k] exp(b_k) = A_{s_{L-1}} ... A_{s_k}
        S = suf[k + 1] @ A[seq[k]]
        top = max(float(np.abs(S).max()), 1e-300)
        suf[k], b[k] = S / top, b[k + 1] + math.log(top)
    R = pre @ suf[:L]
    top = np.maximum(np.abs(R).max(axis=(1, 2)), 1e-300)
    return R / top[:, None, None], a + b[:L] + np.log(top)


def best_concatenation(
    matrices: Any, sequences: Sequence[Sequence[int]], *, top: int = 6, max_length: int = 1000,
    budget: int = _JOIN_BUDGET,
) -> tuple[float, tuple[int, ...]]:
    """Largest ``ρ(Π)^{1/k}`` found over the given sequences and concatenations of them.

    The ``top`` best distinct periodic sequences are joined in pairs, every rotation of one
    against every rotation of the other (``uv`` with ``u``, ``v`` rotated), and the best join
    enters the pool; this repeats until no join beats the best sequence, or ``budget``
    rotation pairs were formed (joins of more than 12 000 pairs are skipped). A *found*
    product, as :func:`best_products`: the rate returned is a lower bound on the JSR.

    Parameters
    ----------
    matrices : array_like, shape (m, n, n)
        The family.
    sequences : sequence of sequences of int
        Starting periodic sequences (at least one).
    top : int, optional
        How many of the best sequences are joined in pairs per round.
    max_length : int, optional
        Longest join formed.
    budget : int, optional
        Rotation pairs formed at most.

    Returns
    -------
    rate : float
        ``ρ(Π)^{1/k}`` of the best product.
    sequence : tuple of int
        Its primitive index sequence.

    Examples
    --------
    >>> A = [[[1.0, 1.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 1.0]]]
    >>> rate, seq = best_concatenation(A, [(0,), (1,)])
    >>> round(rate, 10), sorted(seq)
    (1.6180339887, [0, 1])
    """
    A = as_family(matrices)
    top = check_count(top, "top", minimum=1)
    max_length = check_count(max_length, "max_length", minimum=1)
    budget = check_count(budget, "budget", minimum=0)
    n = A.shape[1]
    pool: dict[tuple[int, ...], float] = {}
    for seq in sequences:
        w = canonical_rotation(primitive(check_sequence(seq, A.shape[0], "sequences[i]")))
        pool[w] = product_rate(A, w)
    if not pool:
        raise InputError("sequences must contain at least one sequence")
    tried: set[tuple[tuple[int, ...], tuple[int, ...]]] = set()
    rotations: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]] = {}
    improved, used = True, 0
    while improved:
        improved = False
        ranked = sorted(pool, key=lambda w: -pool[w])[:top]
        best = pool[ranked[0]]
        for i, u in enumerate(ranked):
            for v in ranked[i + 1:]:
                pairs = len(u) * len(v)
                if ((u, v) in tried or len(u) + len(v) > max_length or pairs > _JOIN_PAIRS
                        or used + pairs > budget):
                    continue
                tried.add((u, v))
                used += pairs
                for w in (u, v):
                    if w not in rotations:
                        rotations[w] = _rotation_products(A, w)
                (Ru, su), (Rv, sv) = rotations[u], rotations[v]
                P = np.einsum("lij,kjm->klim", Rv, Ru).reshape(-1, n, n)
                with np.errstate(divide="ignore"):
                    log_rho = np.log(np.abs(np.linalg.eigvals(P)).max(axis=1))
                q = int(np.argmax(log_rho + (su[:, None] + sv[None, :]).ravel()))
                k, j = divmod(q, len(v))
                w = canonical_rotation(primitive(u[k:] + u[:k] + v[j:] + v[:j]))
                if w not in pool:
                    pool[w] = product_rate(A, w)
                    improved = improved or pool[w] > best
    w = max(pool, key=lambda s: pool[s])
    return pool[w], w


# --------------------------------------------------------------------------------------------
# proven lower bound on the rate of one product
# --------------------------------------------------------------------------------------------
#: Absolute term per multiplication that covers gradual underflow (entries are scaled to <= 1).
_UNDERFLOW = 2.0**-1000


def _enclosed_product(F: np.ndarray, E: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """``(P, R, s)`` with ``|F_p ⋯ F_1 − 2^s P| ≤ 2^s R`` entrywise (pairwise products).

    ``F[t]`` is known up to ``E[t]`` entrywise; ``max |P| = 1`` after each exact rescaling by a
    power of two.
    """
    n = F.shape[1]
    g = gamma_n(n)
    up = 1.0 + 2.0 * gamma_n(2 * n + 4)
    items = [(F[t], E[t], 0) for t in range(F.shape[0])]  # items[0] acts first
    while len(items) > 1:
        nxt = []
        for a in range(0, len(items) - 1, 2):
            (Z, EZ, sz), (Y, EY, sy) = items[a], items[a + 1]  # Y acts after Z
            P = Y @ Z
            aY, aZ = np.abs(Y), np.abs(Z)
            R = (EY @ (aZ + EZ) + aY @ (EZ + g * aZ)) * up + n * _UNDERFLOW
            _, e = np.frexp(max(float(np.abs(P).max()), float(R.max())))
            nxt.append((np.ldexp(P, -int(e)), np.ldexp(R, -int(e)) + _UNDERFLOW,
                        sy + sz + int(e)))
        if len(items) % 2:
            nxt.append(items[-1])
        items = nxt
    return items[0]


def _real_eigenbasis(P: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]] | None:
    """Real basis of (approximate) eigenvectors of ``P``, largest modulus first, and its groups."""
    w, V = np.linalg.eig(P)
    cols, groups, k = [], [], 0
    for j in np.argsort(-np.abs(w), kind="stable"):
        if w[j].imag < 0:
            continue  # the pair is represented by its member with positive imaginary part
        v = V[:, j] / np.linalg.norm(V[:, j])
        if w[j].imag == 0:
            cols.append(v.real)
            groups.append(np.array([k]))
            k += 1
        else:  # one scale for the pair: the block of (a + ib) is then [[a, b], [-b, a]]
            cols += [v.real, v.imag]
            groups.append(np.array([k, k + 1]))
            k += 2
    if k != P.shape[0]:
        return None
    return np.array(cols).T, groups


def _norm_up(N: np.ndarray, U: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> float:
    """Upper bound ``‖B_IJ‖_2 ≤ ‖N_IJ‖_2 + ‖U_IJ‖_F`` for ``|B − N| ≤ U``."""
    blk = N[np.ix_(rows, cols)]
    s2 = float(np.linalg.norm(blk, 2)) * (1 + 10 * blk.size * UNIT_ROUNDOFF)
    return (s2 + float(np.sqrt((U[np.ix_(rows, cols)] ** 2).sum()))) * (
        1.0 + gamma_n(2 * N.shape[0] + 4))


def _cone_bound(N: np.ndarray, U: np.ndarray, groups: list[np.ndarray], pair: np.ndarray,
                cut: int) -> float:
    """Proven ``g`` with ``ρ(B) ≥ g`` for ``|B − N| ≤ U``, leading block ``groups[:cut]`` (or 0).

    ``pair[I, J]`` is :func:`_norm_up` of the blocks of groups ``I`` and ``J``.
    """
    n = N.shape[0]
    up = 1.0 + gamma_n(2 * n + 4)
    L = np.concatenate(groups[:cut])
    S = groups[cut:]
    sv = np.linalg.svd(N[np.ix_(L, L)], compute_uv=False)
    a = (float(sv[-1]) - 10 * L.size * UNIT_ROUNDOFF * float(sv[0])) * (1 - 4 * UNIT_ROUNDOFF)
    a -= float(np.sqrt((U[np.ix_(L, L)] ** 2).sum())) * up
    if not S:
        return max(a, 0.0)
    c = np.array([_norm_up(N, U, J, L) for J in S])
    s_row = pair[cut:, cut:].sum(axis=1)
    h = sum(_norm_up(N, U, L, J) for J in S)
    if not a > float(s_row.max()):
        return 0.0
    eps0 = float((c / (a - s_row)).max())
    best = 0.0
    for f in (1.01, 1.5, 2.0, 4.0, 16.0):
        eps = max(eps0 * f, 1e-300)
        g = (a - eps * h) * (1 - 4 * UNIT_ROUNDOFF)
        if g > 0 and np.all((c + eps * s_row) * (1 + 4 * UNIT_ROUNDOFF) <= eps * g):
            best = max(best, g)
    return best


#: Periods of the product :func:`proven_rate` tries, in turn.
_PROOF_PERIODS = (1, 2, 4)


def proven_rate(factors: Any, errors: Any = None) -> float:
    """Proven lower bound on ``ρ(F_p ⋯ F_1)^{1/p}`` (module docstring); ``0.0`` if none.

    Parameters
    ----------
    factors : array_like, shape (p, n, n)
        The factors in the order they act (``factors[0]`` first).
    errors : array_like, shape (p, n, n), optional
        Entrywise bounds on the distance of each stored factor to the exact one (default: the
        stored factors are exact).

    Returns
    -------
    float
        ``r`` with ``ρ(Π)^{1/p} ≥ r`` for the exact product; ``0.0`` when no bound can be
        proven (e.g. two leading eigenvalues too close to separate, or an ill-conditioned
        eigenvector basis). When one period cannot be proven, two and four periods are tried
        (``ρ(Π^j)^{1/(jp)} = ρ(Π)^{1/p}``): a power shortens the nilpotent Jordan blocks that
        make a basis ill-conditioned, e.g. the zero eigenvalues of shift registers.

    Examples
    --------
    >>> A = [[[1.0, 1.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 1.0]]]
    >>> r = proven_rate([A[0], A[1]])
    >>> r <= product_rate(A, [0, 1]) and r > 1.618033988
    True
    """
    F = as_family(factors)
    E = np.zeros_like(F) if errors is None else as_finite_array(errors, "errors")
    if E.shape != F.shape or np.any(E < 0):
        raise DimensionError(f"errors must be non-negative with the shape {F.shape} of factors; "
                             f"found shape {E.shape}")
    E = np.array(E, dtype=float)
    for periods in _PROOF_PERIODS:
        rate = _proven_rate_once(np.tile(F, (periods, 1, 1)), np.tile(E, (periods, 1, 1)))
        if rate > 0.0:
            return rate
    return 0.0


def _proven_rate_once(F: np.ndarray, E: np.ndarray) -> float:
    """:func:`proven_rate` from the product of ``F`` itself (``0.0`` if not provable)."""
    p, n, _ = F.shape
    P, R, s = _enclosed_product(F, E)
    got = _real_eigenbasis(P)
    if got is None:
        return 0.0
    T, groups = got
    try:
        X = np.linalg.inv(T)
    except np.linalg.LinAlgError:
        return 0.0
    g = gamma_n(n)
    up = 1.0 + 2.0 * gamma_n(2 * n + 4)
    aX, aT = np.abs(X), np.abs(T)
    f_inf = float(np.abs(np.eye(n) - X @ T).sum(axis=1).max()
                  + g * (aX @ aT).sum(axis=1).max()) * up
    if not f_inf < 0.5:
        return 0.0
    XP = X @ P
    N = XP @ T
    R1 = (aX @ (R + g * np.abs(P)) @ aT + g * np.abs(XP) @ aT) * up + n * _UNDERFLOW
    c = f_inf / (1.0 - f_inf) * float((np.abs(N) + R1).sum(axis=1).max()) * up
    U = R1 + c
    pair = np.array([[_norm_up(N, U, gi, gj) for gj in groups] for gi in groups])
    bound = max(_cone_bound(N, U, groups, pair, k) for k in range(1, len(groups) + 1))
    if not bound > 0:
        return 0.0
    rate = math.exp((s * math.log(2.0) + math.log(bound)) / p)
    return rate * (1.0 - 8 * UNIT_ROUNDOFF * (1 + abs(s)))
