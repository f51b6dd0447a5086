"""Independent extended-precision truth for the soundness campaign (no code of the toolkit)."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from ..lft import Estimator, Interconnection
from ..systems import DiscreteSystem

#: Unit roundoff of ``numpy.longdouble`` (64-bit mantissa on x86-64; 2**-53 where it is double).
_U_LD = float(np.finfo(np.longdouble).eps) / 2.0

# --------------------------------------------------------------------------------------------
# independent truth: extended-precision impulse response + crude safe tail
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TruthBracket:
    """Independent entrywise bracket ``lo <= N <= hi`` (``decided`` False if not reached)."""

    lo: np.ndarray
    hi: np.ndarray
    horizon: int
    decided: bool


def _power_tail_factors(
    A: np.ndarray, C: np.ndarray, max_power: int = 10_000_000
) -> tuple[np.ndarray, float] | None:
    """Return ``g_i >= sum_{r<m} ||c_i A^r||_2`` and ``f = ||A^m||_F <= 1/2``.

    Then ``sum_k |c_i A^k x| <= g_i ||x||_2 / (1 - f)`` (split ``k = r + q m``;
    submultiplicativity). ``None`` if no ``m`` below ``max_power`` has ``||A^m||_F <= 1/2``.
    """
    n = A.shape[0]
    P = np.eye(n)
    CP = C.copy()
    g = np.zeros(C.shape[0])
    for _ in range(max_power):
        f = float(np.linalg.norm(P))
        if f <= 0.5:
            # 1 % covers the rounding of this float64 estimate (a few ulps per power)
            return 1.01 * g, f
        g += np.sqrt((CP * CP).sum(axis=1))
        CP = CP @ A
        P = P @ A
    return None


def truth_bracket(
    sys: DiscreteSystem, *, rel_tail: float = 1e-12, max_horizon: int = 2**22, chunk: int = 512,
    max_power: int = 10_000_000,
) -> TruthBracket:
    """Independent bracket on ``N_ij = sum_k |h_ij[k]|`` (not the algorithm under test).

    The Markov parameters are summed in ``numpy.longdouble`` (powers ``A^j`` for a chunk of
    ``j`` at once) until the tail bound ``g_i ||A^K b_j||_2 / (1 - f)`` of
    :func:`_power_tail_factors` is below ``rel_tail`` times the largest partial row sum. The
    rounding allowance is the first-order bound ``gamma (|C| S + g S_A) + gamma_K acc``
    (``S = sum |X_k|``, ``S_A = sum ||A| |X_k|||``, ``gamma = (n + 2) u_ld``), doubled.

    Parameters
    ----------
    sys : DiscreteSystem
        Schur-stable system.
    rel_tail : float
        Target tail, relative to the largest partial row sum.
    max_horizon : int
        If the tail is not small enough by then, ``decided`` is ``False`` (no claim).
    chunk : int
        Number of powers ``A^j`` held at once (memory ``16 chunk n^2`` bytes).
    max_power : int
        Largest power tried for the tail factor ``f`` (``decided`` is ``False`` beyond).
    """
    A, B, C, D = sys.A, sys.B, sys.C, sys.D
    n, m = B.shape
    absD = np.abs(D)
    if n == 0 or not np.any(B) or not np.any(C):
        return TruthBracket(absD.copy(), absD.copy(), 1, True)
    factors = _power_tail_factors(A, C, max_power)
    if factors is None:
        return TruthBracket(np.zeros_like(absD), np.full_like(absD, np.inf), 0, False)
    g, f = factors
    ld = np.longdouble
    A_, C_ = A.astype(ld), C.astype(ld)
    P = np.empty((chunk, n, n), dtype=ld)
    P[0] = np.eye(n, dtype=ld)
    for j in range(1, chunk):
        P[j] = A_ @ P[j - 1]
    Ach = A_ @ P[-1]
    absA, absC = np.abs(A), np.abs(C)
    X = B.astype(ld)
    acc = np.zeros((C.shape[0], m), dtype=ld)
    S = np.zeros((n, m))
    SA = np.zeros(m)
    K = 0
    gamma = (n + 2) * _U_LD
    while True:
        Xs = P @ X  # A^(K+j) B, j < chunk
        acc += np.abs(C_ @ Xs).sum(axis=0)
        Xf = np.abs(Xs.astype(float))
        S += Xf.sum(axis=0)
        SA += np.sqrt(((absA @ Xf) ** 2).sum(axis=1)).sum(axis=0)
        X = Ach @ X
        K += chunk
        xnorm = np.sqrt((X.astype(float) ** 2).sum(axis=0))
        tail = np.outer(g, xnorm) / (1.0 - f)
        top = float(acc.max())
        if np.all(tail <= rel_tail * top) or not np.any(X):
            break
        if K >= max_horizon:
            return TruthBracket(np.zeros_like(absD), np.full_like(absD, np.inf), K, False)
    accf = acc.astype(float)
    err = 2.0 * (gamma * (absC @ S + np.outer(g, SA) / (1.0 - f)) + (K + 2) * _U_LD * accf)
    err = err * (1.0 + 1e-6) + 1e-300
    lo = np.maximum(np.nextafter(accf + absD - err - 4 * _U_LD * (accf + absD), -np.inf), 0.0)
    hi = np.nextafter(accf + absD + err + tail + 4 * _U_LD * (accf + absD + tail), np.inf)
    return TruthBracket(lo, hi, K + 1, True)


def structured_truth_bracket(
    lft: Interconnection, *, rel_tail: float = 1e-12, max_work: float = 2e9
) -> TruthBracket:
    """Independent bracket on ``N`` of ``P11`` with the one-step estimator, by its structure.

    With the one-step estimator the states of ``P11`` are either ``[x; x_e]`` with
    ``x+ = A_cl x + B q + B u``, ``x_e+ = -A_cl x - B u``, outputs ``p = -K x + u`` and
    ``w_hat = x + x_e``, or (the realization :func:`~robust_oco_cert.build_lft` uses)
    ``[x; zeta]``, ``zeta = x + x_e``, with ``zeta+ = B q`` and ``w_hat = zeta``. If the
    floating-point matrices of ``lft.P11`` have exactly one of these patterns (checked entry by
    entry: the same ``A_cl`` and ``B`` in both places, zero blocks exactly zero), then exactly

    * ``w_hat_t = B q_{t-1}``: ``N_{w_hat, q} = |B|`` and ``N_{w_hat, u} = 0``;
    * ``p <- q`` is the ``nx``-state system ``(A_cl, B, -K, 0)`` and ``p <- u`` the same plus
      the feedthrough ``I``: ``N_{p, u} = N_{p, q} + |D_{p, u}|``,

    so only the ``nu x nu`` block ``N_{p, q}`` needs a long sum: :func:`truth_bracket` of that
    ``nx``-state system (extended precision), instead of the ``2 nx``-state ``P11``.
    ``decided`` is ``False`` if the pattern does not hold or the sum would exceed ``max_work``
    multiply-adds (``horizon nx^2 nu``, and ``nx^3`` per power for the tail factor).
    """
    P = lft.P11
    nx, nu = lft.nx, lft.nu
    A, B, C, D = P.A, P.B, P.C, P.D
    undecided = TruthBracket(np.zeros(D.shape), np.full(D.shape, np.inf), 0, False)
    if A.shape != (2 * nx, 2 * nx) or D.shape != (nu + nx, 2 * nu):
        return undecided
    Acl, Bq, Cp = A[:nx, :nx], B[:nx, :nu], C[:nu, :nx]
    eye = np.eye(nx)
    common = (
        not A[:nx, nx:].any() and not A[nx:, nx:].any() and np.array_equal(B[:nx, nu:], Bq)
        and not C[:nu, nx:].any() and np.array_equal(C[nu:, nx:], eye)
        and not D[:nu, :nu].any() and not D[nu:].any()
    )
    x_xe = (np.array_equal(A[nx:, :nx], -Acl) and not B[nx:, :nu].any()
            and np.array_equal(B[nx:, nu:], -Bq) and np.array_equal(C[nu:, :nx], eye))
    x_zeta = (not A[nx:, :nx].any() and np.array_equal(B[nx:, :nu], Bq)
              and not B[nx:, nu:].any() and not C[nu:, :nx].any())
    pattern = common and (x_xe or x_zeta)
    if not pattern:
        return undecided
    sub = DiscreteSystem(Acl, Bq, Cp, np.zeros((nu, nu)))
    tb = truth_bracket(sub, rel_tail=rel_tail, max_horizon=max(int(max_work / (nx * nx * nu)), 1),
                       chunk=int(min(512, max(8, 2**22 // (nx * nx)))),
                       max_power=max(int(max_work / nx**3), 1))
    if not tb.decided:
        return TruthBracket(undecided.lo, undecided.hi, tb.horizon, False)
    absDu = np.abs(D[:nu, nu:])
    lo, hi = np.zeros(D.shape), np.zeros(D.shape)
    lo[:nu, :nu], hi[:nu, :nu] = tb.lo, tb.hi
    lo[:nu, nu:] = np.maximum(np.nextafter(tb.lo + absDu, -np.inf), 0.0)
    hi[:nu, nu:] = np.nextafter(tb.hi + absDu, np.inf)
    lo[nu:, :nu] = hi[nu:, :nu] = np.abs(Bq)
    return TruthBracket(lo, hi, tb.horizon, True)


def theorem2_beta(N: np.ndarray, nu: int, delta: float, strictness: float) -> float:
    """Largest ``beta`` with ``inf_s ||P~11|| <= 1 - strictness`` for the entrywise ``N``.

    Independent closed form (derived afresh, not the code of :mod:`~robust_oco_cert.dscales`):
    for a fixed scale ``s`` the largest ``beta`` is ``min(alpha s, min_k g_k(s))`` with
    ``alpha = min_{R1} (1 - eps - delta a_i) / b_i`` and the decreasing lines
    ``g_k(s) = (1 - eps - delta a_k s) / b_k`` of ``R2``; ``s`` is also capped by the rows of
    ``R2`` without ``b``. The maximum over ``s`` of this concave piecewise-linear function is at
    the first crossing. ``nan`` when no ``beta >= 0`` works, ``inf`` when every one does.
    """
    N = np.asarray(N, dtype=float)
    a, b = N[:, :nu].sum(axis=1), N[:, nu:].sum(axis=1)
    a1, b1, a2, b2 = a[:nu], b[:nu], a[nu:], b[nu:]
    one = 1.0 - strictness
    if np.any(delta * a1 >= one):
        return math.nan
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # inf is meant
        cap = np.where((b2 == 0) & (delta * a2 > 0), one / (delta * a2), math.inf)
        s_max = float(cap.min(initial=math.inf))
        alpha = float(np.where(b1 > 0, (one - delta * a1) / b1, math.inf).min(initial=math.inf))
    pos = b2 > 0
    if alpha == math.inf:
        return float((one / b2[pos]).min()) if pos.any() else math.inf
    if not pos.any():
        return alpha * s_max
    # at the crossing alpha s = g_k(s) the value is alpha s: evaluate that side, because
    # (1 - eps - delta a_k s) / b_k cancels catastrophically when b_k is at rounding level
    s_c = one / float((alpha * b2[pos] + delta * a2[pos]).max())
    if s_c <= s_max:
        return alpha * s_c
    return float(min(alpha * s_max, ((one - delta * a2[pos] * s_max) / b2[pos]).min()))


def scaled_norm(N: np.ndarray, nu: int, delta: float, beta: float, s: float) -> float:
    """``max_i sum_j N_ij s_j d_c(j) / d_r(i)`` with ``d1 = s``, ``d2 = 1`` (0 * inf = 0)."""
    N = np.asarray(N, dtype=float)
    a, b = N[:, :nu].sum(axis=1), N[:, nu:].sum(axis=1)
    bb = np.where(b == 0, 0.0, beta * b)
    rows = np.concatenate([delta * a[:nu] + bb[:nu] / s, delta * a[nu:] * s + bb[nu:]])
    return float(rows.max())


# --------------------------------------------------------------------------------------------
# independent truth of the exact boundary: the loop from its definitions, every sign pattern
# --------------------------------------------------------------------------------------------
#: Products of one length enumerated at most by :func:`brute_force_rate` (``2^12``: every
#: sign pattern up to period 12 for two vertices; shorter periods for more vertices).
BRUTE_FORCE_PRODUCTS = 2**12


def definition_step(
    A: np.ndarray, B: np.ndarray, K: np.ndarray, estimator: Estimator, Delta: DiscreteSystem,
    H: int, M: np.ndarray,
) -> np.ndarray:
    """Matrix of one step of the homogeneous OCO loop, written from the definitions.

    State ``z = [x; x^e; x_Δ; ŵ_{t−1}; …; ŵ_{t−H+1}]`` and, with ``d = 0``:
    ``ŵ_t = C_e x^e + D_e1 x`` (no feedthrough from ``u``),
    ``u_t = −K x_t + Σ_i M^{[i]} ŵ_{t−i}``, ``p = u``, ``q = C_Δ x_Δ + D_Δ p``,
    ``x⁺ = A x + B (p + q)``, ``x^e⁺ = A_e x^e + B_e1 x + B_e2 u``, ``x_Δ⁺ = A_Δ x_Δ + B_Δ p``.
    The matrix is assembled column by column by stepping the basis vectors.
    """
    nx, nu = B.shape
    ne, nd, nm = estimator.Ae.shape[0], Delta.A.shape[0], nx * (H - 1)
    nz = nx + ne + nd + nm
    out = np.empty((nz, nz))
    for c in range(nz):
        z = np.zeros(nz)
        z[c] = 1.0
        x, xe, xd = z[:nx], z[nx:nx + ne], z[nx + ne:nx + ne + nd]
        past = z[nx + ne + nd:]
        w = estimator.Ce @ xe + estimator.De1 @ x
        window = np.concatenate((w, past))
        u = -K @ x + M @ window
        q = Delta.C @ xd + Delta.D @ u
        out[:, c] = np.concatenate((A @ x + B @ (u + q),
                                    estimator.Ae @ xe + estimator.Be1 @ x + estimator.Be2 @ u,
                                    Delta.A @ xd + Delta.B @ u, window[:nm]))
    return out


def ball_vertices(nu: int, nw: int, beta: float) -> list[np.ndarray]:
    """Every vertex of ``{M ∈ R^{nu×nw} : ‖M‖_{∞→∞} ≤ β}``: one entry ``±β`` in each row."""
    rows = [(j, s) for j in range(nw) for s in (1.0, -1.0)]
    out = []
    for choice in itertools.product(rows, repeat=nu):
        M = np.zeros((nu, nw))
        for r, (j, s) in enumerate(choice):
            M[r, j] = s * beta
        out.append(M)
    return out


def brute_force_rate(mats: list[np.ndarray], max_period: int = 12) -> tuple[float, tuple[int, ...]]:
    """Largest ``ρ(Π)^{1/k}`` over every product of ``mats`` of length ``k ≤`` the limit.

    The limit is ``max_period``, lowered so that at most :data:`BRUTE_FORCE_PRODUCTS` products
    of one length are formed. Returns the rate and the index sequence (first factor applied
    first) attaining it.
    """
    V = np.array(mats)
    m, n = V.shape[0], V.shape[1]
    k_max = max(1, min(max_period, int(math.floor(math.log(BRUTE_FORCE_PRODUCTS) / math.log(m))
                                       if m > 1 else max_period)))
    best, best_seq = -1.0, (0,)
    P = np.eye(n)[None]
    codes = np.zeros((1, 0), dtype=int)
    for k in range(1, k_max + 1):
        P = np.einsum("vij,pjk->vpik", V, P).reshape(-1, n, n)
        codes = np.concatenate((np.tile(codes, (m, 1)),
                                np.repeat(np.arange(m), codes.shape[0])[:, None]), axis=1)
        rho = np.abs(np.linalg.eigvals(P)).max(axis=1)
        i = int(np.argmax(rho))
        if float(rho[i]) ** (1.0 / k) > best:
            best, best_seq = float(rho[i]) ** (1.0 / k), tuple(int(c) for c in codes[i])
    return best, best_seq
