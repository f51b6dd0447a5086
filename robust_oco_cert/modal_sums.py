"""Certified entrywise l1 sums of impulse responses in a verified modal basis.

Second engine of :func:`~robust_oco_cert.norms.linf_induced_norm`, for many states and lightly
damped modes. With a computed eigendecomposition ``A V ~ V diag(w)`` the Markov parameters of
the *nominal* modal system are sums of scalar powers,

    ``g[k] = sum_i F_i w_i^k``,  ``F_i = c_i b_i^T``  (``c_i`` columns of ``C V``, ``b_i`` rows
    of ``V^-1 B``),

computed for a whole batch of ``k`` as one real matrix product (``2 Re`` of one mode of each
conjugate pair). The given system is the nominal one perturbed by ``E = V^-1 R``,
``R = A V - V diag(w)``: in the coordinates ``xi = V^-1 x`` (exact, ``V`` is a floating-point
matrix) it is ``(diag(w) + E, V^-1 B, C V)``. Everything that separates the computed sums from
the sums of the given system enters the margin (the derivation is on the theory page, section
"Modal sums"):

* ``R`` is evaluated without rounding error in its products (error-free splitting of ``A V``
  into products of short slices, and of ``V diag(w)`` by Dekker's product), so ``|R|`` is
  bounded by the residual the eigensolver left, not by ``gamma_n |A| |V|``;
* ``|V^-1|`` is bounded through an approximate inverse ``X`` and ``G = I - X V``;
* with ``Phi = diag(1 / (1 - |w_i|))`` the entrywise l1 norms of ``(zI - diag(w))^-1`` and
  ``Nu_il`` those of ``1 / ((z - w_i)(z - w_l))`` (at most ``min(phi_i phi_l,
  (phi_i + phi_l) / |w_i - w_l|)``), the l1 distance between the two impulse responses is at
  most ``|dC| Psi |b| + |c| (Nu o |E|) |b| + |c| Phi |E| Phi |E| Psi |b| + |c| Phi |dB|`` with
  ``Psi = (I - Phi |E|)^-1 Phi`` (a Neumann series, ``||Phi |E|||_inf < 1`` checked);
* the tail of the nominal sums after ``L`` terms is ``sum_i |F_i| |w_i|^L phi_i`` exactly
  bounded, and the rounding of the powers and of the products is counted term by term.

The route declines (returns ``None``) when the decomposition cannot be verified: a defective or
nearly defective ``A`` (``V`` ill conditioned), or an eigensolver output without exact
conjugate symmetry. The caller then uses :mod:`~robust_oco_cert.impulse_sums`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .impulse_sums import SumsState, inflate
from .rounding import UNIT_ROUNDOFF, gamma_n

__all__ = ["modal_sums", "MODAL_MIN_STATES"]

#: Systems with fewer states use the blocked-powers engine only.
MODAL_MIN_STATES = 40

#: Steps summed per batch (one matrix product of ``(BATCH, n) @ (n, p m)``); the stopping
#: rule is checked after each.
BATCH = 512

#: Relative rounding error of one complex multiplication (``sqrt(2) gamma_2 < 3 u``).
CMUL = 3.0 * UNIT_ROUNDOFF

#: Largest accepted ``||G||_inf`` (inverse check) and ``||Phi |E|||_inf`` (Neumann series).
MAX_CONTRACTION = 0.5

#: Largest ``p m`` (entries of one Markov parameter) handled; larger systems use blocked powers.
MAX_ENTRIES = 4096

_U = UNIT_ROUNDOFF
_SPLIT = 134217729.0  # 2^27 + 1, Dekker's splitting constant
_TINY = np.finfo(float).tiny  # covers an underflow in an error-free product


def _cgamma(n: int) -> float:
    """Return the rounding factor of a complex inner product of length ``n`` (``|Re| + |Im|``).

    Each of its real and imaginary parts is a real inner product of ``2 n`` terms.
    """
    return float(gamma_n(2 * n + 8))


# ------------------------------------------------------------------ error-free products


def _two_sum(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Knuth's TwoSum: ``s + e = a + b`` exactly, ``s = fl(a + b)``."""
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


def _two_prod(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dekker's product: ``p + e = a b`` exactly, ``p = fl(a b)`` (no overflow)."""
    p = a * b
    ca, cb = _SPLIT * a, _SPLIT * b
    ah = ca - (ca - a)
    bh = cb - (cb - b)
    al, bl = a - ah, b - bh
    return p, ((ah * bh - p) + ah * bl + al * bh) + al * bl


def _slices(A: np.ndarray, axis: int, tau: int) -> list[np.ndarray] | None:
    """Exact split ``A = S_1 + S_2 + rest`` into slices of at most ``54 - tau`` bits.

    Along ``axis`` (rows: 1, columns: 0) each line is cut at ``2^(e + tau)``, ``2^e`` above its
    largest entry: ``S = fl(fl(sigma + a) - sigma)`` is exact and a multiple of
    ``2^(e + tau - 53)``, and ``a - S`` is the exact rounding error of ``sigma + a``. Returns
    ``[S_1, S_2, rest]`` or ``None`` if the grid would underflow.
    """
    out = []
    R = A
    for _ in range(2):
        mx = np.max(np.abs(R), axis=axis, keepdims=True)
        e = np.frexp(np.where(mx > 0, mx, 1.0))[1]  # mx < 2^e
        if np.any((mx > 0) & (e + tau - 53 < -1000)):
            return None
        sigma = np.ldexp(1.0, e + tau) * (mx > 0)
        S = (sigma + R) - sigma
        out.append(S)
        R = R - S
    out.append(R)
    return out


def _exact_product(A: np.ndarray, Y: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Floating-point matrices whose exact sum is ``A Y`` up to an entrywise bound.

    Slices of ``A`` (by rows) and ``Y`` (by columns) of ``54 - tau`` bits with
    ``2 (54 - tau) + log2(n) <= 52`` have products whose partial sums are exact multiples of one
    grid below ``2^53`` units, so BLAS computes them without rounding, in any order (Ozaki,
    Ogita, Oishi, Rump, Numer. Algorithms 59, 2012). The last slices are bounded by
    ``gamma_n``.
    """
    n = A.shape[1]
    tau = math.ceil((56 + math.log2(max(n, 2))) / 2)
    sa, sy = _slices(A, 1, tau), _slices(Y, 0, tau)
    if sa is not None and sy is not None:  # the products' grids must stay normal, no overflow
        amax = [float(np.max(np.abs(x))) for x in sa[:2] + sy[:2]]
        amin = [float(np.min(np.abs(x[x != 0]), initial=np.inf)) for x in sa[:2] + sy[:2]]
        if max(amax) > 2.0**450 or min(amin) < 2.0**-400:
            sa = None
    if sa is None or sy is None:  # extreme entries: plain product, bounded by gamma_n
        P = A @ Y
        return [P], inflate(float(gamma_n(n + 2)) * (np.abs(A) @ np.abs(Y)), n + 4)
    terms = [sa[i] @ sy[j] for i in range(2) for j in range(2)]
    A12 = sa[0] + sa[1]  # exact: 2 (54 - tau) + 1 bits
    rest = [sa[2] @ Y, A12 @ sy[2]]
    g = float(gamma_n(n + 2))
    bound = g * (np.abs(sa[2]) @ np.abs(Y) + np.abs(A12) @ np.abs(sy[2]))
    return terms + rest, inflate(bound, n + 4)


def _accurate_sum(terms: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Sum of floating-point arrays with error ``<= u |S| + gamma_k^2 sum |t|`` (Sum2).

    Returns the sum and that bound (Ogita, Rump, Oishi, SIAM J. Sci. Comput. 26, 2005).
    """
    s, err = terms[0], np.zeros_like(terms[0])
    mag = np.abs(terms[0])
    for t in terms[1:]:
        s, e = _two_sum(s, t)
        err = err + e
        mag = mag + np.abs(t)
    k = len(terms)
    out = s + err
    g = float(gamma_n(k))
    return out, inflate(_U * np.abs(out) + 2.0 * g * g * mag, k + 4)


def _residual(A: np.ndarray, V: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``R = A V - V diag(w)`` (complex ``V``, ``w``) from error-free parts, and its error bound."""
    parts = []
    wr, wi = w.real[None, :], w.imag[None, :]
    Vr, Vi = np.ascontiguousarray(V.real), np.ascontiguousarray(V.imag)
    # Re(V w) = Vr wr - Vi wi, Im(V w) = Vr wi + Vi wr
    for Y, (X1, y1, s1), (X2, y2, s2) in ((Vr, (Vr, wr, -1.0), (Vi, wi, 1.0)),
                                        (Vi, (Vr, wi, -1.0), (Vi, wr, -1.0))):
        terms, rem = _exact_product(A, Y)
        for X, y, sign in ((X1, y1, s1), (X2, y2, s2)):
            p, e = _two_prod(X, np.broadcast_to(y, X.shape))
            terms += [sign * p, sign * e]
        total, err = _accurate_sum(terms)
        parts.append((total, err + rem))
    return parts[0][0] + 1j * parts[1][0], inflate(parts[0][1] + parts[1][1]) + 8.0 * _TINY


def _updated_residual(A: np.ndarray, R: np.ndarray, eR: np.ndarray, V: np.ndarray,
                      Vl: np.ndarray, w: np.ndarray, w_new: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Return the residual of ``(V + Vl, w_new)`` from that of ``(V, w)``, and its error bound.

    ``A (V + Vl) - (V + Vl) w_new = R + A Vl - Vl w_new - V dw``, ``dw = w_new - w`` (computed,
    within ``u |dw|``); the three small terms are rounded once each.
    """
    n = A.shape[0]
    dw = w_new - w
    AVl, Wl, Vd = A @ Vl, Vl * w_new[None, :], V * dw[None, :]
    e_small = inflate(float(gamma_n(n + 2)) * (np.abs(A) @ _cabs(Vl))
                      + CMUL * (_cabs(Vl) * np.abs(w_new)[None, :]
                                + _cabs(V) * (2.0 * np.abs(dw))[None, :]), n + 4)
    out, errs = [], []
    for part in ("real", "imag"):
        terms = [getattr(x, part) for x in (R, AVl)] + [-getattr(x, part) for x in (Wl, Vd)]
        total, err = _accurate_sum(terms)
        out.append(total)
        errs.append(err)
    return out[0] + 1j * out[1], inflate(eR + e_small + errs[0] + errs[1]) + 8.0 * _TINY


def _refine(E: np.ndarray, w: np.ndarray, V: np.ndarray, real: np.ndarray,
            pairs: np.ndarray) -> np.ndarray:
    """First-order correction ``Vl = V Q`` of the eigenvectors, ``Q_il = E_il / (w_l - w_i)``.

    Newton's step for ``(Lambda + E)(I + Q) = (I + Q)(Lambda + diag E)``; it needs no proof,
    the residual of ``V + Vl`` is evaluated afresh. Clustered pairs (a large ``Q_il``) are left
    uncorrected; the conjugate symmetry is imposed exactly.
    """
    d = w[None, :] - w[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        Q = np.where(np.abs(d) > 0, E / d, 0.0)
    Q[~(np.abs(Q) <= 1e-4)] = 0.0
    np.fill_diagonal(Q, 0.0)
    Vl = V @ Q
    Vl[:, real] = Vl[:, real].real
    Vl[:, pairs + 1] = np.conj(Vl[:, pairs])
    return Vl


def _exact_complex_product(Z: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``Z Y`` for complex ``Z``, ``Y`` from error-free parts, and an entrywise error bound."""
    out, errs = [], []
    for pairs in (((Z.real, Y.real, 1.0), (Z.imag, Y.imag, -1.0)),
                  ((Z.real, Y.imag, 1.0), (Z.imag, Y.real, 1.0))):
        terms: list[np.ndarray] = []
        rem = np.zeros((Z.shape[0], Y.shape[1]))
        for P, Q, sign in pairs:
            t, r = _exact_product(np.ascontiguousarray(P), np.ascontiguousarray(Q))
            terms += [sign * x for x in t]
            rem = rem + r
        total, err = _accurate_sum(terms)
        out.append(total)
        errs.append(err + rem)
    return out[0] + 1j * out[1], inflate(errs[0] + errs[1])


def _inverse_error(V: np.ndarray, X: np.ndarray, Vl: np.ndarray | None = None
                   ) -> np.ndarray | None:
    """Entrywise bound ``Y >= |V^-1 - X|`` for an approximate inverse ``X`` (None: not verified).

    ``V`` is ``V + Vl`` when ``Vl`` is given.

    ``G = I - X V`` with ``||G||_inf = theta < 1`` gives ``V^-1 = (I - G)^-1 X`` and
    ``|V^-1 - X| <= |G| |X| + |G| 1 t^T``, ``t_j = max_i (|G| |X|)_ij / (1 - theta)``.
    """
    n = V.shape[0]
    aX, aV = _cabs(X), _cabs(V)
    G = np.eye(n) - X @ V
    if Vl is not None:
        G -= X @ Vl
        aV = aV + _cabs(Vl)
    Gb = inflate(_cabs(G) + _cgamma(n + 2) * (aX @ aV + np.eye(n)), n + 4)
    rows = inflate(Gb.sum(axis=1), n + 2)
    theta = float(rows.max())
    if not theta < MAX_CONTRACTION:
        return None
    GX = inflate(Gb @ aX, n + 4)
    t = inflate(GX.max(axis=0) / (1.0 - theta), 4)
    return inflate(GX + rows[:, None] * t[None, :], 4)


def _solve_bound(X: np.ndarray, Y: np.ndarray, S: np.ndarray, eS: np.ndarray) -> np.ndarray:
    """Bound on ``|V^-1 S_true|`` given ``|S_true - S| <= eS`` and ``|V^-1 - X| <= Y``.

    ``|fl(X S)| + 2 gamma |X| |S| + |X| eS + Y (|S| + eS)``: the computed product carries the
    size of ``V^-1 S`` itself, the rest is of second order.
    """
    n = X.shape[1]
    aX, aS = _cabs(X), _cabs(S)
    return inflate(_cabs(X @ S) + (_cgamma(n) * aX + Y) @ aS + (aX + Y) @ eS, n + 6)


def _cabs(Z: np.ndarray) -> np.ndarray:
    """``|Re Z| + |Im Z| >= |Z|`` (exact in floating point, unlike ``hypot``)."""
    return np.abs(Z.real) + np.abs(Z.imag) if np.iscomplexobj(Z) else np.abs(Z)


# ------------------------------------------------------------------ modal structure


def _conjugate_pairs(w: np.ndarray, V: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Return the indices of the real modes and of the first mode of each conjugate pair.

    LAPACK returns a real matrix's complex eigenpairs as ``(w, conj w)`` with eigenvectors
    ``(v, conj v)``, exactly; anything else declines the route.
    """
    n = w.size
    real, pairs = [], []
    i = 0
    while i < n:
        if w[i].imag == 0:
            if np.any(V[:, i].imag):
                return None
            real.append(i)
            i += 1
        elif (w[i].imag > 0 and i + 1 < n and w[i + 1] == np.conj(w[i])
              and np.array_equal(V[:, i + 1], np.conj(V[:, i]))):
            pairs.append(i)
            i += 2
        else:
            return None
    return np.array(real, dtype=int), np.array(pairs, dtype=int)


def _conjugate_rows(Z: np.ndarray, real: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """``Z`` with rows of real modes made real and each pair's second row ``conj`` of the first."""
    Z = Z.copy()
    Z[real] = Z[real].real
    Z[pairs + 1] = np.conj(Z[pairs])
    return Z


def _pow_up(r: np.ndarray, L: int) -> np.ndarray:
    """Upper bound on ``r^L`` (``r >= 0``) by squaring, each product rounded up."""
    out = np.ones_like(r)
    base = r.copy()
    k, nmul = L, 0
    while k:
        if k & 1:
            out = out * base
            nmul += 1
        k >>= 1
        if k:
            base = base * base
            nmul += 1
    return out * (1.0 + 2.0 * float(gamma_n(nmul + 1)))


class _Modal:
    """Verified modal data of ``(A, B, C)``: nominal weights and the perturbation bound."""

    def __init__(self, A: np.ndarray, B: np.ndarray, C: np.ndarray,
                 w: np.ndarray, V: np.ndarray, Vl: np.ndarray, R: np.ndarray, eR: np.ndarray,
                 X: np.ndarray, Y: np.ndarray, real: np.ndarray, pairs: np.ndarray) -> None:
        n, m = B.shape
        p = C.shape[0]
        # the basis is V + Vl; dB = V^-1 (B - V Bt), dC = C V - Ct, E = V^-1 R, each from an
        # accurate residual
        Bt = X @ B
        Bt = _conjugate_rows(Bt + X @ ((B - V @ Bt) - Vl @ Bt), real, pairs)  # one refinement
        VB, eVB = _exact_complex_product(V, Bt)
        S = (B - VB) - Vl @ Bt
        eS = inflate(eVB + 2.0 * _U * (_cabs(B - VB) + _cabs(S))
                     + _cgamma(n) * (_cabs(Vl) @ _cabs(Bt)), n + 4) + 8.0 * _TINY
        dB = _solve_bound(X, Y, S, eS)
        CV, eCV = _exact_complex_product(C.astype(complex), V)
        Ct = CV + C @ Vl
        dC = inflate(eCV + _U * _cabs(Ct) + float(gamma_n(n + 2)) * (np.abs(C) @ _cabs(Vl)),
                     n + 4) + 8.0 * _TINY
        Ct = _conjugate_rows(Ct.T, real, pairs).T
        dC[:, pairs + 1] = dC[:, pairs]
        E = _solve_bound(X, Y, R, eR)
        r = inflate(np.abs(w), 4)
        if not np.all(r < 1.0):
            raise _Decline
        phi = inflate(1.0 / (1.0 - r), 3)
        M = phi[:, None] * E
        mrow = inflate(M.sum(axis=1), n + 2)
        theta = float(mrow.max())
        if not theta < MAX_CONTRACTION:
            raise _Decline
        # N(h - g) <= |dC| Psi b + |c| (Nu o E) b + |c| Phi E Phi E Psi b + |c| Phi dB
        b = _cabs(Bt) + dB
        cabs = _cabs(Ct)
        Pb = phi[:, None] * b
        w_psi = Pb + mrow[:, None] * inflate(Pb.max(axis=0) / (1.0 - theta), 4)[None, :]
        gap = np.abs(w[:, None] - w[None, :]) * (1.0 - 4.0 * _U)
        with np.errstate(divide="ignore"):
            sep = (phi[:, None] + phi[None, :]) / gap
        Nu = inflate(np.minimum(phi[:, None] * phi[None, :], sep), 4)
        second = phi[:, None] * (E @ (phi[:, None] * (E @ w_psi)))
        err = dC @ w_psi + cabs @ ((Nu * E) @ b + second) + cabs @ (phi[:, None] * dB)
        self.error = inflate(err, n + 12)
        # nominal weights, one row per real mode and two (Re, Im) per pair representative
        reps = np.concatenate([real, pairs])
        factor = np.concatenate([np.ones(real.size), 2.0 * np.ones(pairs.size)])
        F = Ct.T[reps][:, :, None] * Bt[reps][:, None, :]  # (nrep, p, m)
        F = F.reshape(reps.size, p * m)
        self.W = np.vstack([F[: real.size].real, 2.0 * F[real.size:].real,
                            -2.0 * F[real.size:].imag])
        self.lam = w[reps]
        self.nreal = real.size
        # |F_i| majorant (U_i) and per-mode constants, for the tail and the rounding
        self.U_c = (factor[:, None] * cabs.T[reps]) * inflate(1.0 + 2 * CMUL, 2)  # (nrep, p)
        self.U_b = _cabs(Bt)[reps]  # (nrep, m)
        self.r, self.phi = r[reps], phi[reps]
        self.n, self.p, self.m = n, p, m

    def weighted(self, coef: np.ndarray) -> np.ndarray:
        """``sum_i coef_i U_i`` as a ``(p, m)`` bound (rounded up)."""
        return inflate((self.U_c * coef[:, None]).T @ self.U_b, self.lam.size + 4)

    def rounding(self, L: int) -> np.ndarray:
        """Bound on the rounding of the computed nominal sums of the first ``L`` terms.

        The computed ``w^k`` (:meth:`batches`) takes at most ``N_k = k + k / BATCH + 2``
        complex products, so its relative error is ``eps_k <= CMUL N_k (1 + CMUL N_L)``; the
        product ``Q @ W`` and the weights ``F`` add ``gamma_(n+2) + 4 u``. Summed with the
        weights ``|w_i|^k``: ``sum_k eps_k r^k <= c ((1 + 1/BATCH) r phi^2 + 2 phi)``.
        """
        N_L = L + L / BATCH + 2
        c = CMUL * (1.0 + CMUL * N_L)
        eps_L = c * N_L
        gam = float(gamma_n(self.n + 2)) + 4.0 * _U
        coef = (gam * (1.0 + eps_L) * self.phi
                + c * ((1.0 + 1.0 / BATCH) * self.r * self.phi**2 + 2.0 * self.phi))
        return self.weighted(inflate(coef, 8))

    def tail(self, L: int) -> np.ndarray:
        """Bound on ``sum_{k >= L} |g[k]|`` of the nominal system (exact, no truncation)."""
        return self.weighted(inflate(_pow_up(self.r, L) * self.phi, 4))

    def batches(self, stop: int):
        """Yield ``sum |g[k]|`` over each batch of ``k < stop`` and the number of terms so far.

        ``w^k`` is computed as ``w^(k mod K) (w^K)^(k div K)``: at most ``k + k / K + 2``
        complex products (see :meth:`rounding`).
        """
        lam = self.lam
        K = BATCH
        base = np.cumprod(np.vstack([np.ones((1, lam.size), complex),
                                     np.broadcast_to(lam, (K - 1, lam.size))]), axis=0)
        step = base[-1] * lam  # lam^K
        head = np.ones(lam.size, complex)
        nr = self.nreal
        k = 0
        while k < stop:
            P = base[: min(stop - k, K)] * head[None, :]
            Q = np.hstack([P[:, :nr].real, P[:, nr:].real, P[:, nr:].imag])
            k += P.shape[0]
            yield np.abs(Q @ self.W).sum(axis=0).reshape(self.p, self.m), k
            head = head * step


class _Decline(Exception):
    """The modal route cannot verify its decomposition."""


def modal_sums(A: np.ndarray, B: np.ndarray, C: np.ndarray, max_terms: int,
               done: Callable[[SumsState], bool]) -> SumsState | None:
    """Certified ``sum_k |C A^k B|`` entrywise by the modal route, or ``None`` if declined.

    Sums are taken in batches of :data:`BATCH` terms until ``done(state)`` holds, the tail has
    fallen below a twentieth of the margin (more terms cannot narrow the gap), or ``max_terms``
    terms are summed.
    """
    if B.shape[1] * C.shape[0] > MAX_ENTRIES:
        return None
    try:
        w, V = np.linalg.eig(A)
        w, V = w.astype(complex), V.astype(complex)  # real when every eigenvalue is
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(V))):
            return None
        structure = _conjugate_pairs(w, V)
        if structure is None:
            return None
        X = np.linalg.inv(V)
        real, pairs = structure
        R0, eR0 = _residual(A, V, w)
        E0 = X @ R0
        Vl = _refine(E0, w, V, real, pairs)
        w_new = w + np.diag(E0)  # the eigenvalues' first-order correction, same symmetry
        w_new[real] = w_new[real].real
        w_new[pairs + 1] = np.conj(w_new[pairs])
        R, eR = _updated_residual(A, R0, eR0, V, Vl, w, w_new)
        Y = _inverse_error(V, X, Vl)
        if Y is None:
            return None
        modal = _Modal(A, B, C, w_new, V, Vl, R, eR, X, Y, real, pairs)
    except (_Decline, np.linalg.LinAlgError):
        return None
    acc = np.zeros((modal.p, modal.m))
    state = SumsState(acc, modal.tail(0), modal.error, 0)
    for part, L in modal.batches(max_terms):
        acc = acc + part
        margin = inflate(modal.error + modal.rounding(L) + float(gamma_n(L + 2)) * acc, 8)
        state = SumsState(acc, modal.tail(L), margin, L)
        if done(state) or np.all(state.tail <= 0.05 * margin):
            break
    return state
