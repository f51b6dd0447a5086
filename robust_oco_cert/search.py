"""Certificates at fixed ``(delta, beta)`` and the largest certified ``beta``: one call per task.

:func:`small_gain` (Theorem 1), :func:`certify` (Theorem 2 at fixed ``beta``),
:func:`max_beta` (the largest ``beta`` Theorem 2 certifies) and :func:`known_delta_beta` (the
largest ``beta`` for a known ``Delta(z)``) take the norm (``norm="linf"`` or ``"l2"``), the
uncertainty structure (``blocks``) and a frequency weight (``weight``) as arguments and dispatch
through a registry, the way ``qpsolvers.solve_qp(..., solver=)`` does. The chain of reasoning,
each link checkable:

1. l-inf: ``N`` -- entrywise l1 norms of the impulse response of ``P11`` -- is bracketed
   rigorously by :func:`~robust_oco_cert.norms.linf_induced_norm` (no solver involved); Theorem
   2 with block-scalar D-scales reduces to the row sums of a scaled ``N``
   (:mod:`~robust_oco_cert.dscales`, :mod:`~robust_oco_cert.structured_linf`).
2. l2: the scaled condition is a KYP LMI (:mod:`~robust_oco_cert.kyp`).
3. Every answer is a :class:`~robust_oco_cert.certificate.Certificate`, re-checked from the
   stored numbers by :meth:`~robust_oco_cert.certificate.Certificate.verify` before it is
   returned.
4. Theorem 3: ``||M_LTV||_{inf->inf} = sup_t ||M_t||_{inf->inf}``, so the certified ``beta`` is
   the bound to impose on every stacked gain ``M_t`` (eq. constraint-set); in l2,
   ``||M_t||_2 <= beta / sqrt(H)`` (:func:`~robust_oco_cert.fir.fir_ltv_l2_bound`).

``beta`` computed from the *upper* bounds of ``N`` is certified; ``beta_upper`` computed from
the *lower* bounds is the top of the bracket: no certificate of this form (same ``delta``, same
D-scale structure) can exceed it. In l2 no proven top is computed (``beta_upper`` is ``nan``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ._validation import check_nonnegative, check_options, check_positive
from .certificate import CERTIFIED, NOT_CERTIFIED, BlockMap, Certificate
from .dscales import (
    DEFAULT_STRICTNESS,
    DSCALE_METHODS,
    BlockSums,
    best_scale,
    block_sums,
    largest_beta_from_sums,
    perron_beta,
    pick_scale,
    scale_interval,
    scaled_row_sums,
)
from .exceptions import DimensionError, InputError
from .hinf import HinfBound, hinf_norm
from .kyp import SDP_SOLVERS, lmi_certificate_at
from .kyp_search import L2Search, lmi_beta_search
from .lft import Interconnection, closed_loop_with_delta
from .norms import NormBound, check_rtol, linf_induced_norm
from .search_results import BetaResult, KnownDeltaResult
from .structure import Structure, check_interconnection, structure_of
from .structured_linf import structured_beta
from .systems import as_system

__all__ = [
    "BetaResult",
    "KnownDeltaResult",
    "small_gain",
    "certify",
    "max_beta",
    "known_delta_beta",
    "NORMS",
    "BETA_CAP",
    "KNOWN_DELTA_ATOL",
]

#: The induced norms a certificate can be in.
NORMS = ("linf", "l2")
#: Absolute slack of the norm bracket of ``T`` in :func:`known_delta_beta`.
KNOWN_DELTA_ATOL = 1e-12
#: Where every finite ``beta`` passes Theorem 2 but ``beta = inf`` only in the limit of the
#: D-scales (e.g. ``B = 0``), :func:`max_beta` certifies this finite cap instead.
BETA_CAP = 1e12
#: Relative tolerance of the l2 bisection on ``beta`` when ``rtol=None``.
L2_RTOL = 1e-6


# --------------------------------------------------------------------------------------------
# inputs


def _check_strictness(strictness: Any) -> float:
    if strictness is None:
        return DEFAULT_STRICTNESS
    out = check_positive(strictness, "strictness")
    if out >= 1:
        raise InputError(f"strictness must be in (0, 1) (the test is ||P~11|| <= 1 - strictness); "
                         f"found {out!r}")
    return out


def _norms_of(lft: Interconnection, rtol: float | None, norm_bound: Any) -> NormBound:
    if norm_bound is not None:
        if not isinstance(norm_bound, NormBound):
            raise InputError(
                "norm_bound must be the NormBound of lft.P11 (from linf_induced_norm); found "
                f"{type(norm_bound).__name__}"
            )
        if norm_bound.entrywise_upper.shape != (lft.nu + lft.nx, 2 * lft.nu):
            raise DimensionError(
                f"norm_bound has shape {norm_bound.entrywise_upper.shape}; expected "
                f"{(lft.nu + lft.nx, 2 * lft.nu)} (the bounds of lft.P11)"
            )
        return norm_bound
    return linf_induced_norm(lft.P11, rtol=rtol)


def _check_solver_use(method: str, solver: Any) -> None:
    """``solver=`` picks the cvxpy solver of ``method="lp"``; elsewhere it would be ignored."""
    if solver is not None and method != "lp":
        raise InputError(f"solver={solver!r} applies to method='lp' only; method={method!r} "
                         "uses no solver")


def _refuse(norm: str, **given: Any) -> None:
    """Options that have no meaning for ``norm`` must be left out (never silently ignored)."""
    for name, value in given.items():
        if value is not None:
            raise InputError(f"{name}={value!r} has no meaning with norm={norm!r}; leave it out")


def _structured(blocks: Any, weight: Any) -> bool:
    return blocks is not None or weight is not None


def _row_name(i: int, nu: int) -> str:
    return f"p[{i}]" if i < nu else f"w_hat[{i - nu}]"


# --------------------------------------------------------------------------------------------
# Theorems 1 and 2 at fixed (delta, beta)


def small_gain(
    lft: Interconnection,
    delta: float,
    beta: float,
    *,
    rtol: float | None = None,
    norm_bound: NormBound | None = None,
) -> Certificate:
    """Theorem 1: certified iff ``||P11||_{inf->inf} * max(delta, beta) < 1``.

    ``||Gamma||_{inf->inf} = max(delta, beta)`` for the block-diagonal ``Gamma``.

    Returns
    -------
    Certificate
        ``theorem="theorem1"``, unit D-scales. ``"certified"`` means that the certified upper
        bound ``scaled_norm_upper`` on ``||P11||_{inf->inf} max(delta, beta)`` (row sums of the
        upper bounds on ``N``, rounding included) is ``< 1``: every ``Delta`` with
        ``||Delta||_{inf->inf} <= delta`` and every gain sequence with
        ``sup_t ||M_t||_{inf->inf} <= beta`` give a loop of finite l-inf gain. Otherwise
        ``"not certified"`` with the ``reason`` (a result, not an exception).

    Examples
    --------
    >>> from robust_oco_cert import lai_seiler
    >>> small_gain(lai_seiler().lft(), delta=0.1, beta=0.5).certified
    True
    """
    lft = check_interconnection(lft)
    delta = check_nonnegative(delta, "delta")
    beta = check_nonnegative(beta, "beta", allow_inf=True)
    nb = _norms_of(lft, check_rtol(rtol), norm_bound)
    cert = Certificate(CERTIFIED, "", "theorem1", delta, beta, (1.0, 1.0), math.inf,
                       np.array(nb.entrywise_upper), lft.nu, P11=lft.P11, norm_rtol=nb.rtol,
                       method="theorem1")
    v = cert.verify(recompute_norms=False)
    reason = "" if v else f"||P11|| max(delta, beta) <= {v.scaled_norm_upper:.6g} is not < 1"
    return Certificate(CERTIFIED if v else NOT_CERTIFIED, reason, "theorem1", delta, beta,
                       (1.0, 1.0), v.scaled_norm_upper, np.array(nb.entrywise_upper), lft.nu,
                       P11=lft.P11, norm_rtol=nb.rtol, method="theorem1")


def certify(
    lft: Interconnection,
    delta: float,
    beta: float,
    *,
    norm: str = "linf",
    blocks: Sequence[int] | None = None,
    weight: Any = None,
    method: str | None = None,
    rtol: float | None = None,
    solver: str | None = None,
    norm_bound: NormBound | None = None,
) -> Certificate:
    """Theorem 2 (scaled small gain, eq. P11til) at fixed ``delta`` and ``beta``.

    Finds the best D-scales and returns a :class:`~robust_oco_cert.certificate.Certificate`
    whose claim is re-checked by its ``verify()`` before it is returned.

    Parameters
    ----------
    lft : Interconnection
        From :func:`~robust_oco_cert.lft.build_lft`.
    delta, beta : float
        Bounds on ``||Delta||`` and ``||M_LTV||`` in ``norm``.
    norm : {"linf", "l2"}
        The induced norm (see :func:`max_beta`).
    blocks, weight
        l2 only here (the structured l-inf search is :func:`max_beta`): as in :func:`max_beta`.
    method : {"perron", "lp", "bisection"}, optional
        l-inf: how the best D-scale is found (see :mod:`~robust_oco_cert.dscales`); default
        ``"perron"``.
    rtol : float, optional
        l-inf: tolerance of the bounds on ``N`` (default: that of
        :func:`~robust_oco_cert.norms.linf_induced_norm`).
    solver : str, optional
        cvxpy solver: of ``method="lp"`` (l-inf) or the SDP (l2, ``"CLARABEL"`` or ``"SCS"``).
    norm_bound : NormBound, optional
        l-inf: precomputed bounds of ``lft.P11``.

    Returns
    -------
    Certificate
        ``"certified"`` means that every ``Delta`` in the class and every gain sequence with
        ``||M_LTV|| <= beta`` give a loop of finite gain (l-inf: ``scaled_norm_upper``, from
        the upper bounds on ``N``, rounding included, is ``< 1``; l2: the KYP LMI passes its
        solver-free check). Otherwise ``"not certified"`` with the ``reason`` (a result, not
        an exception).

    Examples
    --------
    >>> from robust_oco_cert import lai_seiler
    >>> ex = lai_seiler()
    >>> cert = certify(ex.lft(), delta=7.33, beta=0.05)
    >>> cert.certified, bool(cert.verify())
    (True, True)
    """
    lft = check_interconnection(lft)
    check_options(norm, "norm", NORMS)
    beta = check_nonnegative(beta, "beta", allow_inf=norm == "linf")
    if norm == "l2":
        _refuse(norm, method=method, norm_bound=norm_bound)
        st = structure_of(lft, delta, blocks, weight, "delta", norm="l2")
        return _l2_certificate(lft, st, lmi_certificate_at(st, beta, _sdp_solver(solver)))
    if _structured(blocks, weight):
        raise InputError("certify(norm='linf') takes one full uncertainty block; for blocks= "
                         "or weight= use max_beta(..., blocks=, weight=)")
    delta = check_nonnegative(delta, "delta")
    method = "perron" if method is None else check_options(method, "method", DSCALE_METHODS)
    _check_solver_use(method, solver)
    nb = _norms_of(lft, check_rtol(rtol), norm_bound)
    bs = block_sums(nb.entrywise_upper, lft.nu)
    if beta == math.inf:
        s = 1.0
    else:
        s, _ = best_scale(bs, delta, beta, method=method, solver=solver)
    return _certificate_at(lft, nb, bs, delta, beta, s, method)


def _sdp_solver(solver: Any) -> str:
    if solver is None:
        return "CLARABEL"
    if not isinstance(solver, str):
        raise InputError(f"solver must be a cvxpy solver name or None; found {solver!r}")
    return check_options(solver.upper(), "solver", SDP_SOLVERS)


def _certificate_at(
    lft: Interconnection, nb: NormBound, bs: BlockSums, delta: float, beta: float, s: float,
    method: str,
) -> Certificate:
    d = (float(s), 1.0)
    draft = Certificate(CERTIFIED, "", "theorem2", delta, beta, d, math.inf,
                        np.array(nb.entrywise_upper), lft.nu, P11=lft.P11, norm_rtol=nb.rtol,
                        method=method)
    v = draft.verify(recompute_norms=False)
    gamma = v.scaled_norm_upper
    reason = ""
    if not v:
        rows = scaled_row_sums(bs, delta, beta, s) if math.isfinite(gamma) else None
        where = "" if rows is None else f" (largest row: {_row_name(int(np.argmax(rows)), lft.nu)})"
        reason = f"best D-scales give ||P~11|| <= {gamma:.9g}, not < 1{where}"
    return Certificate(CERTIFIED if v else NOT_CERTIFIED, reason, "theorem2", delta, beta, d,
                       gamma, np.array(nb.entrywise_upper), lft.nu, P11=lft.P11,
                       norm_rtol=nb.rtol, method=method)


def _l2_certificate(lft: Interconnection, st: Structure, found: Any) -> Certificate:
    """Build the l2 :class:`Certificate` of ``(lmi, d_scales, scaled_hinf, reason)``."""
    lmi, d, hb, reason = found
    delta = float(np.max(st.delta))
    beta = float(lmi.scales[-1]) if lmi is not None else math.nan
    d = tuple(1.0 if not math.isfinite(x) else float(x) for x in d)
    up = math.nan if hb is None else hb.upper
    if lmi is None:
        return Certificate(NOT_CERTIFIED, reason, "theorem2", delta, 0.0, d, up, None, lft.nu,
                           P11=st.P11, method="kyp-lmi", norm="l2", weighted=st.weighted)
    cert = Certificate(CERTIFIED, reason, "theorem2", delta, beta, d, up, None, lft.nu,
                       P11=st.P11, method="kyp-lmi", norm="l2", lmi=lmi, weighted=st.weighted)
    v = cert.verify()
    if not v:
        raise AssertionError(f"internal error: an l2 certificate failed its own check: {v.reason}")
    return cert


# --------------------------------------------------------------------------------------------
# largest beta


def max_beta(
    lft: Interconnection,
    delta: float | Sequence[float],
    *,
    norm: str = "linf",
    blocks: Sequence[int] | None = None,
    weight: Any = None,
    method: str | None = None,
    solver: str | None = None,
    rtol: float | None = None,
    strictness: float | None = None,
    H: int | None = None,
    delta_lower: float | None = None,
    norm_bound: NormBound | None = None,
) -> BetaResult:
    """Largest ``beta`` with a Theorem 2 certificate for ``||Delta|| <= delta``.

    Parameters
    ----------
    lft : Interconnection
        From :func:`~robust_oco_cert.lft.build_lft`.
    delta : float or sequence of float
        Bound on the uncertainty's induced norm (one per block with ``blocks``; with a
        ``weight``, the bound on ``Delta~ = Delta W_Delta^{-1}``, 1 for a normalised weight).
    norm : {"linf", "l2"}
        ``"linf"``: the paper's induced l-inf version (``delta`` bounds
        ``||Delta||_{inf->inf}``, ``beta`` the row sums of every ``M_t``). ``"l2"``: the
        induced l2 version by a KYP LMI (``delta`` bounds the H-infinity norm of ``Delta``,
        ``beta`` bounds ``||M_LTV||_{2->2}``, i.e. ``||M_t||_2 <= beta / sqrt(H)``).
    blocks : sequence of int, optional
        Sizes of the diagonal blocks of ``Delta = diag(Delta_1, ..., Delta_k)`` acting on
        consecutive input channels; default one full ``nu x nu`` block.
    weight : system, UncertaintyWeight or sequence of them, optional
        Frequency weight ``W_Delta`` (``Delta = Delta~ W_Delta``), one per block when there
        are several (:func:`~robust_oco_cert.structure.weighted_P11`).
    method : str, optional
        l-inf, one block: ``"perron"`` (closed form, default), ``"lp"`` (cvxpy LP, re-verified
        without the solver) or ``"bisection"`` (exact interval test); several blocks or a
        weight: ``"perron"`` or ``"lp"``. Not for l2 (one method, the LMI).
    solver : str, optional
        cvxpy solver: of ``method="lp"`` (l-inf), of the SDP (l2: ``"CLARABEL"``, the default,
        or ``"SCS"``).
    rtol : float, optional
        l-inf: tolerance of the bounds on ``N`` (``None``: that of
        :func:`~robust_oco_cert.norms.linf_induced_norm`); l2: relative width of the bisection
        bracket on ``beta`` (``None``: ``1e-6``).
    strictness : float, optional
        l-inf: ``eps`` of ``||P~11|| <= 1 - eps`` (default ``DEFAULT_STRICTNESS``).
    H : int, optional
        l2: FIR length of the OCO gains, for ``beta_step = beta / sqrt(H)`` (default 1).
    delta_lower : float, optional
        l-inf, one block: lower bound on the true ``delta`` for the top of the bracket
        (default ``delta``).
    norm_bound : NormBound, optional
        l-inf, one block: precomputed bounds of ``lft.P11``.

    Returns
    -------
    BetaResult
        ``beta``: the largest ``beta`` found together with its verified Theorem 2
        ``certificate``: every ``Delta`` of the class and every gain sequence with
        ``||M_LTV|| <= beta`` give a loop of finite gain. ``beta_upper``: top of the bracket.
        ``status="not certified"``, ``beta = nan`` and no certificate when no ``beta >= 0`` is
        certifiable (e.g. ``delta`` alone violates the small-gain condition).

    Examples
    --------
    >>> from robust_oco_cert import lai_seiler
    >>> res = max_beta(lai_seiler().lft(), delta=7.3273234326)
    >>> round(res.beta, 6), res.status
    (0.053437, 'certified')
    >>> round(max_beta(lai_seiler().lft(), 5.3, norm="l2", rtol=1e-3).beta, 2)
    0.67
    """
    lft = check_interconnection(lft)
    check_options(norm, "norm", NORMS)
    kind = norm + ("-structured" if _structured(blocks, weight) and norm == "linf" else "")
    return _MAX_BETA[kind](lft, delta, blocks=blocks, weight=weight, method=method,
                           solver=solver, rtol=rtol, strictness=strictness, H=H,
                           delta_lower=delta_lower, norm_bound=norm_bound)


def _max_beta_linf(lft: Interconnection, delta: Any, *, method: Any, solver: Any, rtol: Any,
                   strictness: Any, H: Any, delta_lower: Any, norm_bound: Any,
                   **_: Any) -> BetaResult:
    _refuse("linf", H=H)
    delta = check_nonnegative(delta, "delta")
    strictness = _check_strictness(strictness)
    dl = delta if delta_lower is None else check_nonnegative(delta_lower, "delta_lower")
    if dl > delta:
        raise InputError(f"delta_lower = {dl!r} exceeds delta = {delta!r}")
    method = "perron" if method is None else check_options(method, "method", DSCALE_METHODS)
    _check_solver_use(method, solver)
    nb = _norms_of(lft, check_rtol(rtol), norm_bound)
    bs_up = block_sums(nb.entrywise_upper, lft.nu)
    bs_lo = block_sums(nb.entrywise_lower, lft.nu)
    beta, s, reason = largest_beta_from_sums(bs_up, delta, method=method, strictness=strictness,
                                             solver=solver)
    top = _bracket_top(bs_lo, dl)

    def fail(why: str, s: float = math.nan) -> BetaResult:
        return BetaResult(NOT_CERTIFIED, why, math.nan, top, delta, "linf", (s, 1.0), None, (),
                          method, math.nan, norm_bound=nb)

    if math.isnan(beta):
        return fail(reason)
    cert = _certificate_at(lft, nb, bs_up, delta, beta, s, method)
    if not cert.certified and 0 < beta < math.inf:
        # rounding at the optimum: step back (relative strictness * 2^k, at least 2 ulp, never
        # to a negative beta, which would pass every check) until the check passes
        step = max(strictness, float(np.finfo(float).eps))
        for k in range(1, 60):
            if step * 2.0**k >= 1.0:
                break
            b = beta * (1.0 - step * 2.0**k)
            cert = _certificate_at(lft, nb, bs_up, delta, b, s, method)
            if cert.certified:
                beta = b
                break
    if not cert.certified and beta == math.inf:
        # every finite beta passes, but only as d1/d2 -> inf (or 0): no single certificate
        # covers beta = inf, so certify the cap BETA_CAP (sound, and far beyond any gain used)
        s_lo, s_hi = scale_interval(bs_up, delta, BETA_CAP, 1.0 - strictness)
        if s_lo <= s_hi and s_hi > 0:
            cert = _certificate_at(lft, nb, bs_up, delta, BETA_CAP, pick_scale(s_lo, s_hi),
                                   method)
        if not cert.certified:
            return fail(cert.reason)
        beta, s = BETA_CAP, cert.d_scales[0]
        reason = (f"every finite beta passes Theorem 2, but only in the limit of the D-scales "
                  f"(the learned gains close no loop through P11 once scaled): certified at the "
                  f"cap beta = {BETA_CAP:g}; certify(lft, delta, beta) for a larger finite beta")
    if not cert.certified:
        return fail(cert.reason, s)
    rows = scaled_row_sums(bs_up, delta, beta, s)  # finite: beta = inf passes only if b = 0
    binding = tuple(_row_name(int(i), lft.nu) for i in np.flatnonzero(rows >= rows.max() - 1e-6))
    return BetaResult(CERTIFIED, reason, beta, top, delta, "linf", (float(s), 1.0), cert,
                      binding, method, beta, norm_bound=nb)


def _bracket_top(bs_lo: BlockSums, delta_lower: float) -> float:
    """Sup of the betas with ``inf_s ||P~11|| <= 1`` for the lower bounds of ``N``, rounded up.

    Every certificate has ``||P~11|| < 1`` with ``N_upper >= N >= N_lower``, so none exceeds
    this. Not the search itself: it uses ``1 - strictness`` and steps back to a verified beta,
    both of which put the top *below* that sup (2.3e-8 relative for the paper's example, where
    a verifiable certificate then exceeded the reported top).
    """
    if np.any(delta_lower * bs_lo.a1 >= 1.0):
        return math.nan
    return perron_beta(bs_lo, delta_lower, 1.0) * (1.0 + 1e-14)  # a few rounded operations


def _max_beta_linf_structured(lft: Interconnection, delta: Any, *, blocks: Any, weight: Any,
                              method: Any, solver: Any, rtol: Any, strictness: Any, H: Any,
                              delta_lower: Any, norm_bound: Any) -> BetaResult:
    _refuse("linf with blocks= or weight=", H=H, delta_lower=delta_lower,
            norm_bound=norm_bound)
    st = structure_of(lft, delta, blocks, weight, "delta", norm="linf")
    method = "perron" if method is None else check_options(method, "method", ("perron", "lp"))
    margin = _check_strictness(strictness)
    nb = linf_induced_norm(st.P11, rtol=rtol, tail="per_row")
    r = structured_beta(nb.entrywise_upper, st.row_blocks(), st.col_blocks(), st.delta,
                        N_lower=nb.entrywise_lower, method=method, solver=solver, margin=margin)
    top = math.nan if r.beta_upper_bound is None else r.beta_upper_bound
    dmax = float(np.max(st.delta))
    bm = BlockMap(st.row_of, st.col_of, st.delta)
    beta = BETA_CAP if math.isinf(r.beta) else r.beta
    d = tuple(float(x) for x in r.d_scales)
    cert = Certificate(CERTIFIED, r.reason, "theorem2", dmax, beta, d, r.scaled_norm,
                       np.array(nb.entrywise_upper), lft.nu, strictness=margin, P11=st.P11,
                       norm_rtol=nb.rtol, method=method, blocks=bm, weighted=st.weighted)
    v = cert.verify(recompute_norms=False) if r.certified else None
    if not v:
        why = r.reason if not r.certified else v.reason  # type: ignore[union-attr]
        return BetaResult(NOT_CERTIFIED, why, math.nan, top, dmax, "linf",
                          tuple(math.nan for _ in d), None, (), method, math.nan, norm_bound=nb)
    cert = Certificate(CERTIFIED, r.reason, "theorem2", dmax, beta, d, v.scaled_norm_upper,
                       np.array(nb.entrywise_upper), lft.nu, strictness=margin, P11=st.P11,
                       norm_rtol=nb.rtol, method=method, blocks=bm, weighted=st.weighted)
    return BetaResult(CERTIFIED, r.reason, beta, top, dmax, "linf", d, cert, (), method, beta,
                      norm_bound=nb)


def _max_beta_l2(lft: Interconnection, delta: Any, *, blocks: Any, weight: Any, method: Any,
                 solver: Any, rtol: Any, strictness: Any, H: Any, delta_lower: Any,
                 norm_bound: Any) -> BetaResult:
    _refuse("l2", method=method, strictness=strictness, delta_lower=delta_lower,
            norm_bound=norm_bound)
    sdp = _sdp_solver(solver)
    r: L2Search = lmi_beta_search(lft, delta, H=1 if H is None else H, blocks=blocks,
                                  weight=weight, rtol=L2_RTOL if rtol is None else check_rtol(rtol),
                                  solver=sdp)
    st = structure_of(lft, delta, blocks, weight, "delta", norm="l2")
    d = tuple(1.0 if not math.isfinite(x) else float(x) for x in r.d_scales)
    dmax = float(np.max(st.delta))
    if not r.certified:
        return BetaResult(NOT_CERTIFIED, r.reason, math.nan, math.nan, dmax, "l2", d, None, (),
                          "kyp-lmi", math.nan, r.beta_infeasible, norm_bound=r.scaled_hinf,
                          solver=sdp)
    cert = _l2_certificate(lft, st, (r.lmi, r.d_scales, r.scaled_hinf, r.reason))
    return BetaResult(CERTIFIED, r.reason, r.beta, math.nan, dmax, "l2", d, cert, (),
                      "kyp-lmi", r.beta_step, r.beta_infeasible, norm_bound=r.scaled_hinf,
                      solver=sdp)


#: The searches behind :func:`max_beta`, by norm and structure.
_MAX_BETA: dict[str, Callable[..., BetaResult]] = {
    "linf": _max_beta_linf,
    "linf-structured": _max_beta_linf_structured,
    "l2": _max_beta_l2,
}


# --------------------------------------------------------------------------------------------
# known Delta


def known_delta_beta(
    lft: Interconnection,
    uncertainty: Any,
    *,
    norm: str = "linf",
    rtol: float | None = None,
    strictness: float | None = None,
) -> KnownDeltaResult:
    """Certified ``beta`` for the loop with a *known* ``Delta(z)`` absorbed into the plant.

    Parameters
    ----------
    lft : Interconnection
        From :func:`~robust_oco_cert.lft.build_lft`.
    uncertainty : system
        The uncertainty ``Delta(z)`` (``G~ = G (I + Delta)``).
    norm : {"linf", "l2"}
        ``||T||``: induced l-inf norm (:func:`~robust_oco_cert.norms.linf_induced_norm`) or
        H-infinity norm (:func:`~robust_oco_cert.hinf.hinf_norm`).
    rtol : float, optional
        Tolerance of the norm bracket (default: that of the norm function).
    strictness : float, optional
        ``beta = (1 - strictness) / upper(||T||)`` (default ``DEFAULT_STRICTNESS``).

    Returns
    -------
    KnownDeltaResult
        ``beta = (1 - strictness) / upper(||T_{w_hat <- u_oco}||)`` (``inf`` when ``T``
        vanishes): by small gain, every causal operator ``M_LTV`` of gain ``<= beta`` (in
        particular every gain sequence with ``sup_t ||M_t||_{inf->inf} <= beta`` in l-inf)
        keeps the loop of the true plant stable. ``beta_upper = 1 / lower(||T||)``.

    Raises
    ------
    UnstableSystemError
        If the baseline does not stabilise the true plant ``G (I + Delta)``.

    Examples
    --------
    >>> from robust_oco_cert import lai_seiler
    >>> ex = lai_seiler()
    >>> kd = known_delta_beta(ex.lft(), ex.Delta)   # the paper's F - 1
    >>> round(kd.beta, 4), kd.beta <= kd.beta_upper
    (1.1789, True)
    >>> round(known_delta_beta(ex.lft(), ex.Delta, norm="l2").beta, 4)
    1.6142
    """
    lft = check_interconnection(lft)
    check_options(norm, "norm", NORMS)
    strictness = _check_strictness(strictness)
    rtol = check_rtol(rtol)
    Dsys = as_system(uncertainty, "uncertainty")
    loop = closed_loop_with_delta(lft, Dsys)
    if norm == "l2":
        nb: NormBound | HinfBound = hinf_norm(loop.T) if rtol is None else \
            hinf_norm(loop.T, rtol=rtol)
    else:
        # atol: T vanishes identically for Delta = 0 with the one-step estimator ([0, tiny])
        nb = linf_induced_norm(loop.T, rtol=rtol, atol=KNOWN_DELTA_ATOL)
    beta = math.inf if nb.upper == 0 else (1.0 - strictness) / nb.upper
    top = math.inf if nb.lower == 0 else 1.0 / nb.lower
    return KnownDeltaResult(beta, top, norm, nb, loop.spectral_radius, uncertainty=Dsys)

