r"""The bounded-real inequality: its solver-free check and candidate certificates ``X``.

A matrix ``X = X'`` certifies ``||G||_inf < gamma`` for ``G(z) = C (zI - A)^{-1} B + D`` when

.. math::

    L(X, \gamma) = \begin{bmatrix} A'XA - X + C'C & A'XB + C'D \\
                  B'XA + D'C & B'XB + D'D - \gamma^2 I \end{bmatrix} \prec 0,
    \qquad X \succ 0

holds. :func:`kyp_lmi_check` *verifies* that in floating point: after an exact diagonal scaling
``S L S`` by powers of two (which changes no sign of an eigenvalue), the largest computed
eigenvalue plus a bound on the rounding error made in forming ``L`` (Higham's ``gamma_n``
bounds, doubled for second-order terms, in the Frobenius norm of ``S E S``) plus the backward
error of the symmetric eigensolver must be negative, and likewise for ``-X``. The scaling
matters when the blocks of ``L`` differ in size by many orders (lightly damped or repeated
poles: ``gamma^2`` far above the margin left in the state block). ``X > 0`` with the top-left
block of ``L`` negative definite is a Lyapunov certificate that ``A`` is Schur stable; then for
``|z| = 1`` and ``x = (zI - A)^{-1} B u``, ``[x; u]* L [x; u] < 0`` reads
``|G(z) u|^2 < gamma^2 |u|^2``.

Candidates ``X`` come from the stabilising solution of the discrete Riccati equation of a
slightly perturbed problem (:func:`riccati_candidates`, no optimisation solver) or, when that
does not verify (nearly all-pass or non-minimal systems make the Riccati equation
ill-conditioned), from a maximum-margin SDP (:func:`sdp_candidate`, cvxpy + Clarabel). Only the
verification counts, so neither Riccati nor solver error can break a certificate.

References
----------
.. [1] S. Boyd, L. El Ghaoui, E. Feron, V. Balakrishnan, *Linear Matrix Inequalities in System
   and Control Theory*, SIAM, 1994 (bounded-real lemma). doi:10.1137/1.9781611970777
.. [2] N. J. Higham, *Accuracy and Stability of Numerical Algorithms*, 2nd ed., SIAM, 2002.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._solvers import solve, solver_name
from ._validation import as_matrix
from .exceptions import InputError, SolverError
from .rounding import UNIT_ROUNDOFF, gamma_n
from .systems import DiscreteSystem

__all__ = ["KYPCheck", "kyp_lmi_check", "riccati_candidates", "sdp_candidate"]

#: Newton steps refining the Riccati candidate (tried when scipy's own does not verify).
_NEWTON_STEPS = 3


@dataclass(frozen=True, eq=False)
class KYPCheck:
    """Solver-free check of a matrix inequality ``L < 0`` formed in floating point.

    Both matrices are checked after an exact diagonal scaling by powers of two (``S L S``,
    ``T X T``), which leaves the signs of the eigenvalues unchanged; the values below are those
    of the scaled matrices.

    Attributes
    ----------
    max_eigenvalue : float
        Largest eigenvalue of the computed ``S L S``.
    error_bound : float
        Bound on ``||S (L_computed - L_exact) S||_2`` plus the eigensolver's backward error.
    x_min_eigenvalue : float
        Smallest eigenvalue of ``T X T``.
    x_error_bound : float
        Eigensolver backward-error bound for ``T X T``.
    """

    max_eigenvalue: float
    error_bound: float
    x_min_eigenvalue: float
    x_error_bound: float

    @property
    def lmi_certified(self) -> bool:
        """``L_exact < 0``: ``max_eigenvalue + error_bound < 0``."""
        return self.max_eigenvalue + self.error_bound < 0.0

    @property
    def x_positive(self) -> bool:
        """``X_exact > 0``: ``x_min_eigenvalue - x_error_bound > 0``."""
        return self.x_min_eigenvalue - self.x_error_bound > 0.0

    @property
    def certified(self) -> bool:
        """Both inequalities hold (certified, see :func:`kyp_lmi_check`)."""
        return self.lmi_certified and self.x_positive

    @property
    def margin(self) -> float:
        """Verified margin ``-(max_eigenvalue + error_bound)`` (positive when certified)."""
        return -(self.max_eigenvalue + self.error_bound)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values."""
        return {
            "max_eigenvalue": self.max_eigenvalue, "error_bound": self.error_bound,
            "x_min_eigenvalue": self.x_min_eigenvalue, "x_error_bound": self.x_error_bound,
            "lmi_certified": self.lmi_certified, "x_positive": self.x_positive,
        }


def kyp_lmi_check(
    A: Any, B: Any, C: Any, D: Any, X: Any, out_weight: Any, in_weight: Any
) -> KYPCheck:
    """Verify ``L = [A B]' X [A B] + [C D]' Wo [C D] - blkdiag(X, Wi) < 0`` and ``X > 0``.

    ``Wo`` (``p x p``) and ``Wi`` (``m x m``) are symmetric weights (diagonal in this package).
    With ``Wo = I`` and ``Wi = gamma^2 I`` it is the bounded-real inequality of the module
    docstring; with ``Wo = Lambda``, ``Wi = S^{-1} Lambda S^{-1}`` it is the scaled small-gain
    inequality of :mod:`robust_oco_cert.kyp`.

    The matrix is formed in floating point as ``Z' (X Z) + W' (Wo W) - blkdiag(X, Wi)`` with
    ``Z = [A B]``, ``W = [C D]`` and symmetrised. Its exact value differs from the computed one by
    at most ``E = 2 gamma_{2k+4} (|Z|' |X| |Z| + |W|' |Wo| |W| + |blkdiag(X, Wi)|)`` entrywise
    (``k = max(n, p)``; two products, two sums, the symmetrisation; doubled for second-order
    terms). With ``S`` the diagonal of powers of two nearest ``diag(E)^(-1/2)`` (exact: checked),
    ``lambda_max(S L_exact S) <= lambda_max(S L_computed S) + ||S E S||_F``, and ``L_exact < 0``
    iff ``S L_exact S < 0`` (Sylvester); the symmetric eigensolver adds at most
    ``10 N u ||S L S||_F`` (``N`` the order of ``L``). ``X`` is scaled likewise by
    ``diag(X)^(-1/2)``. Without the scaling, the error of the largest block (``gamma^2`` in the
    bounded-real inequality) would swamp the small margin of the state block.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices (``n x n``, ``n x m``, ``p x n``, ``p x m``).
    X : array_like, shape (n, n)
        Candidate certificate (symmetrised before use).
    out_weight, in_weight : array_like
        ``Wo`` (``p x p``) and ``Wi`` (``m x m``).

    Returns
    -------
    KYPCheck

    Examples
    --------
    >>> chk = kyp_lmi_check([[0.5]], [[1.0]], [[1.0]], [[0.0]], [[2.0]], [[1.0]], [[4.1]])
    >>> chk.certified   # ||1/(z - 0.5)||_inf = 2 < sqrt(4.1)
    True
    """
    A_ = as_matrix(A, "A")
    n = A_.shape[0]
    B_ = as_matrix(B, "B", shape=(n, None))
    m = B_.shape[1]
    C_ = as_matrix(C, "C", shape=(None, n))
    p = C_.shape[0]
    D_ = as_matrix(D, "D", shape=(p, m))
    X_ = as_matrix(X, "X", shape=(n, n))
    X_ = 0.5 * (X_ + X_.T)
    Wo = as_matrix(out_weight, "out_weight", shape=(p, p))
    Wi = as_matrix(in_weight, "in_weight", shape=(m, m))
    Z = np.hstack([A_, B_])
    W = np.hstack([C_, D_])
    import scipy.linalg as sla  # lazy: scipy.linalg is a large part of the package's import time

    blk = sla.block_diag(X_, Wi)
    L = Z.T @ (X_ @ Z) + W.T @ (Wo @ W) - blk
    L = 0.5 * (L + L.T)
    absZ, absW = np.abs(Z), np.abs(W)
    E = absZ.T @ (np.abs(X_) @ absZ) + absW.T @ (np.abs(Wo) @ absW) + np.abs(blk)
    E *= 2.0 * gamma_n(2 * max(n, p, 1) + 4)
    lmax, err = _scaled_max_eigenvalue(L, E)
    if n:
        xmin, xerr = _scaled_max_eigenvalue(-X_, np.zeros_like(X_))
        xmin = -xmin
    else:
        xmin, xerr = math.inf, 0.0
    return KYPCheck(max_eigenvalue=lmax, error_bound=err, x_min_eigenvalue=xmin, x_error_bound=xerr)


def _pow2_scaling(d: np.ndarray) -> np.ndarray:
    """Powers of two ``s_i ~ d_i^(-1/2)`` (``1`` where ``d_i`` is zero or not finite)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.where((d > 0) & np.isfinite(d), -0.5 * np.log2(d), 0.0)
    return np.ldexp(1.0, np.clip(np.round(e), -500, 500).astype(int))


def _scaled_max_eigenvalue(L: np.ndarray, E: np.ndarray) -> tuple[float, float]:
    """``lambda_max`` of ``S L S`` and a bound on how far that of ``S L_exact S`` can lie above.

    ``L`` is a computed symmetric matrix with ``|L_exact - L| <= E`` entrywise. ``S`` is the
    diagonal power-of-two scaling that brings the diagonal of ``E`` (of ``|L|`` where ``E`` is
    zero) near one; by Sylvester's law of inertia ``L_exact < 0`` iff ``S L_exact S < 0``, and
    ``lambda_max(S L_exact S) <= lambda_max(S L S) + ||S E S||_F`` (Weyl). Scaling by powers of two
    is exact unless it under- or overflows; that is checked (the scaling is undone and compared),
    and ``S = I`` is used otherwise. The symmetric eigensolver adds at most ``10 N u ||S L S||_F``.
    """
    d = np.diag(E).copy()
    zero = ~(d > 0)
    d[zero] = np.abs(np.diag(L))[zero]
    s = _pow2_scaling(d)
    SLS = L * s[:, None] * s[None, :]
    if not np.array_equal(SLS / s[None, :] / s[:, None], L):
        s = np.ones_like(s)
        SLS = L
    SES = E * s[:, None] * s[None, :]
    err = float(np.linalg.norm(SES, "fro"))
    err += 10.0 * L.shape[0] * UNIT_ROUNDOFF * float(np.linalg.norm(SLS, "fro"))
    return float(np.linalg.eigvalsh(SLS)[-1]), err


def riccati_candidates(
    G: DiscreteSystem, gamma_p: float, eps: float
) -> Iterator[np.ndarray]:
    """Bounded-real Riccati solutions of ``[G; sqrt(eps) (zI-A)^{-1}B]`` at ``gamma_p``.

    Yields the stabilising solution computed by scipy, then (computed only if asked for) the
    same after Newton (Hewer) refinement steps; nothing if scipy finds no solution.

    If it exists, ``L(X, gamma) <= -blkdiag(eps I, (gamma^2 - gamma_p^2) I) < 0`` for every
    ``gamma > gamma_p`` in exact arithmetic (the Schur complement of the perturbed ``L`` at
    ``gamma_p`` vanishes and its lower-right block is negative definite). Near the norm the
    equation is ill-conditioned and scipy's solution can miss that small margin; each Newton
    step solves the Stein equation of the current closed loop for the residual.
    """
    import scipy.linalg as sla  # lazy, as in kyp_lmi_check

    A, B, C, D = G.A, G.B, G.C, G.D
    n, m = B.shape
    Q = C.T @ C + eps * np.eye(n)
    S = C.T @ D
    R = D.T @ D - gamma_p**2 * np.eye(m)
    try:
        with np.errstate(all="ignore"):
            X = _symmetric_or_none(sla.solve_discrete_are(A, B, Q, R, s=S))
    except (np.linalg.LinAlgError, ValueError):
        return
    if X is None:
        return
    yield X
    with np.errstate(all="ignore"), warnings.catch_warnings():
        # an ill-conditioned Stein solve is expected near the norm: only verification counts
        warnings.simplefilter("ignore", sla.LinAlgWarning)
        for _ in range(_NEWTON_STEPS):
            try:
                F = np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A + S.T)
                res = A.T @ X @ A - X + Q - (A.T @ X @ B + S) @ F
                X = _symmetric_or_none(
                    X + sla.solve_discrete_lyapunov((A - B @ F).T, 0.5 * (res + res.T)))
            except (np.linalg.LinAlgError, ValueError):
                return
            if X is None:
                return
    yield X


def _symmetric_or_none(X: np.ndarray) -> np.ndarray | None:
    """``(X + X') / 2``, or ``None`` if ``X`` has a non-finite entry."""
    return 0.5 * (X + X.T) if np.all(np.isfinite(X)) else None


def sdp_candidate(G: DiscreteSystem, gamma: float) -> np.ndarray | None:
    """Maximum-margin ``X`` of the bounded-real LMI at ``gamma`` by an SDP (cvxpy + Clarabel).

    Fallback when the Riccati candidate does not verify (nearly all-pass or non-minimal
    systems make that Riccati equation ill-conditioned); the SDP's answer is only a candidate,
    checked by :func:`kyp_lmi_check` like the Riccati one.
    """
    import cvxpy as cp

    A, B, C, D = G.A, G.B, G.C, G.D
    n, m = B.shape
    X = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    Z, W = np.hstack([A, B]), np.hstack([C, D])
    L = Z.T @ X @ Z + W.T @ W - cp.bmat(
        [[X, np.zeros((n, m))], [np.zeros((m, n)), gamma**2 * np.eye(m)]]
    )
    L = 0.5 * (L + L.T)
    prob = cp.Problem(cp.Maximize(t), [L + t * np.eye(n + m) << 0, X >> t * np.eye(n)])
    try:  # an inaccurate answer is simply not verified by the caller
        solve(prob, solver_name(None), what="the bounded-real SDP", hint="",
              tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    except (SolverError, InputError):  # a failed or missing solver: no candidate
        return None
    if X.value is None or t.value is None or not t.value > 0:
        return None
    Xv = np.asarray(X.value, dtype=float)
    return 0.5 * (Xv + Xv.T)
