"""The learned gains as an operator: Theorem 3 (l-inf) and its l2 counterpart.

The OCO controller applies the FIR ``u_oco[t] = M_t W_t`` with the stacked gains
``M_t = [M_t^[0] ... M_t^[H-1]]`` (eq. stackedM) and ``W_t = [w_t; ...; w_{t-H+1}]``
(eq. stackedW). Theorem 3: ``||M_LTV||_{inf->inf} = sup_t ||M_t||_{inf->inf}``; in l2,
``||M_LTV||_{2->2} <= sqrt(H) sup_t ||M_t||_2``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._validation import as_finite_array, check_count
from .exceptions import DimensionError, InputError
from .oco import MAX_H
from .projections import induced_inf_norm

__all__ = ["fir_induced_norm", "fir_worst_case_input", "fir_ltv_l2_bound", "check_H"]


def check_H(H: Any) -> int:
    """``H`` as an int if it is a FIR length ``1 <= H <= MAX_H`` (as for the OCO controller)."""
    return check_count(H, "H", minimum=1, maximum=MAX_H)


def _as_gain_sequence(M_seq: Any) -> np.ndarray:
    M = as_finite_array(M_seq, "M_seq")
    if M.ndim == 2:
        M = M[None]
    if M.ndim != 3 or 0 in M.shape:
        raise DimensionError(
            f"M_seq must be a non-empty sequence of stacked gains, shape (T, nu, nx*H); found "
            f"{M.shape}"
        )
    return M


def fir_induced_norm(M_seq: Any) -> float:
    """Theorem 3 (eq. MltvEquality): ``||M_LTV||_{inf->inf} = sup_t ||M_t||_{inf->inf}``.

    ``M_seq`` has shape ``(T, nu, nx*H)`` (or one ``(nu, nx*H)`` gain): ``M_seq[t]`` is the
    stacked ``[M_t^[0] ... M_t^[H-1]]`` of eq. (stackedM).

    The value is always an upper bound on the induced norm of the FIR operator
    ``u_oco[t] = M_t W_t`` on signals that start at time 0, and equals it when the maximum is
    attained at some ``t >= H - 1`` (always for a constant gain, and for the sequences of
    Theorem 3, which run for all ``t``). At ``t < H - 1`` the taps that reach before time 0
    multiply zeros, so a maximum attained only there overstates the operator's norm
    (:func:`fir_worst_case_input` gives the largest reachable value). Certificates are sound
    either way: they constrain this bound.

    Returns
    -------
    float
        ``max_t ||M_t||_{inf->inf}``, the largest absolute row sum over all steps: the bound that
        the certified ``beta`` constrains.

    Examples
    --------
    >>> M = [[[0.5, -0.25]], [[1.0, 0.5]]]   # T = 2 steps, nu = nx = 1, H = 2
    >>> fir_induced_norm(M)
    1.5
    """
    M = _as_gain_sequence(M_seq)
    return float(max(induced_inf_norm(Mt) for Mt in M))


def fir_worst_case_input(M_seq: Any, nx: int) -> tuple[np.ndarray, int]:
    """Input ``w_hat`` with ``||w_hat||_inf = 1`` attaining Theorem 3's bound (direction (B)).

    Returns ``(w_hat, t0)``: ``w_hat`` of shape ``(t0 + 1, nx)`` (zero before time 0) such that
    ``u_oco[t0] = M_t0 W_t0``, where ``W_t0`` stacks ``w_hat[t0], ..., w_hat[t0-H+1]``
    (eq. stackedW), has the largest ``||u_oco[t0]||_inf`` that any such input can produce:
    ``sup_t ||M_t||`` whenever that is attained at some ``t >= H - 1`` (always for a constant
    gain). At ``t < H - 1`` the taps that reach before time 0 see zeros, so ``t0`` is chosen
    by the row sums of the taps that can be reached (the first ``t + 1``).

    Returns
    -------
    w_hat : ndarray, shape (t0 + 1, nx)
        Signs ``+-1`` at the times ``t0 - H + 1, ..., t0`` that are ``>= 0``, zero before.
    t0 : int
        The time at which ``||u_oco[t0]||_inf`` is the largest reachable.

    Examples
    --------
    >>> M = [[[0.5, -0.25]], [[1.0, 0.5]]]   # as in fir_induced_norm: the peak 1.5 is at t = 1
    >>> w_hat, t0 = fir_worst_case_input(M, nx=1)
    >>> t0, w_hat[:, 0].tolist()   # u_oco[1] = 1.0 w_hat[1] + 0.5 w_hat[0] = 1.5
    (1, [1.0, 1.0])
    """
    M = _as_gain_sequence(M_seq)
    if isinstance(nx, bool) or not isinstance(nx, int | np.integer) or nx < 1:
        raise InputError(f"nx must be a positive integer; found {nx!r}")
    if M.shape[2] % nx:
        raise DimensionError(f"M_seq has {M.shape[2]} columns, not a multiple of nx = {nx}")
    T, nu, H = M.shape[0], M.shape[1], M.shape[2] // nx
    taps = np.abs(M).reshape(T, nu, H, nx).sum(axis=3)  # row sums of each tap M_t^[lag]
    reach = np.cumsum(taps, axis=2)[np.arange(T), :, np.minimum(np.arange(T), H - 1)]
    t0 = int(np.argmax(reach.max(axis=1)))
    i = int(np.argmax(reach[t0]))
    signs = np.where(M[t0, i] >= 0, 1.0, -1.0).reshape(H, nx)  # sign(0) = 0 would lose the peak
    w = np.zeros((t0 + 1, nx))
    for lag in range(min(H, t0 + 1)):
        w[t0 - lag] = signs[lag]
    return w, t0


def fir_ltv_l2_bound(gains: Any, H: int) -> float:
    """Return ``sqrt(H) * max_t ||M_t||_2``, an upper bound on ``||M_LTV||_{2->2}``.

    For the OCO FIR ``u_t = M_t W_t`` with ``W_t = [w_t; ...; w_{t-H+1}]``:
    ``||u||^2 = sum_t |M_t W_t|^2 <= sup_t ||M_t||_2^2 sum_t |W_t|^2
    <= H sup_t ||M_t||_2^2 ||w||^2``, because every ``w_s`` appears in at most ``H`` windows
    (proof in ``docs/conservatism.md``). The bound is attained by a constant gain with equal
    taps (``nu = nx = 1``: ``m sum_i z^-i`` at ``z = 1``).

    Parameters
    ----------
    gains : array_like, shape (T, nu, nx*H) or (nu, nx*H)
        Stacked gains ``M_t = [M_t^[0] ... M_t^[H-1]]``.
    H : int
        Number of taps.

    Returns
    -------
    float
        ``sqrt(H) max_t ||M_t||_2`` (largest singular value over the steps), an upper bound on
        ``||M_LTV||_{2->2}``.

    Examples
    --------
    >>> round(fir_ltv_l2_bound(np.ones((5, 1, 3)), 3), 12)   # ||[1 1 1]||_2 sqrt(3) = 3
    3.0
    """
    H = check_H(H)
    G = as_finite_array(gains, "gains")
    if G.ndim == 2:
        G = G[None]
    if G.ndim != 3 or G.shape[2] % H or 0 in G.shape:
        raise DimensionError(
            f"gains must have a non-empty shape (T, nu, nx*H) with nx*H divisible by H = {H}; "
            f"found {G.shape}"
        )
    return math.sqrt(H) * float(np.max(np.linalg.norm(G, ord=2, axis=(1, 2))))
