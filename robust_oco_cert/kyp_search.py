"""The largest ``beta`` of the l2 scaled small-gain test, and the best scaled H-infinity norm.

Bisection on ``beta`` (or on ``gamma``) over the KYP LMI of :mod:`~robust_oco_cert.kyp`, every
candidate verified without the solver; reached through ``max_beta(..., norm="l2")``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._json import json_float
from ._validation import check_options, check_positive, read_only
from .bounded_real import KYPCheck
from .exceptions import InputError, NumericalError, SolverError
from .fir import check_H
from .hinf import HinfBound, hinf_norm
from .kyp import (
    SDP_SOLVERS,
    LMIAttempt,
    LMIData,
    independent_check,
    lmi_d_scales,
    lmi_data,
    solve_lmi,
)
from .lft import Interconnection
from .rounding import round_up
from .structure import Structure, structure_of
from .systems import DiscreteSystem

__all__ = ["L2Search", "ScaledNormL2", "lmi_beta_search", "scaled_norm_l2"]

#: Bound on the tries of :func:`scaled_norm_l2` to find a verified gamma above ``||P11 S||_inf``
#: (factor 1.5 each: up to about 3e3 times it).
_MAX_EXPANSIONS = 20
#: Bound on the bisection steps of :func:`lmi_beta_search` and :func:`scaled_norm_l2`.
_MAX_BISECTIONS = 200


@dataclass(frozen=True, eq=False)
class L2Search:
    """Result of :func:`lmi_beta_search`: the largest certified ``||M_LTV||_{2->2}``.

    Attributes
    ----------
    status : str
        ``"certified"`` or ``"not certified"``.
    reason : str
        Why (e.g. the uncertainty loop alone fails the scaled test).
    beta : float
        Certified bound: every causal operator ``M_LTV`` with ``||M_LTV||_{2->2} <= beta`` keeps
        ``F_U(P, Gamma)`` l2-stable for every LTI ``Delta`` in the (block, weighted) class.
        ``0.0`` when not certified.
    beta_step : float
        Per-step spectral-norm bound ``beta / sqrt(H)`` on the stacked ``M_t``.
    beta_infeasible : float
        Smallest tested ``beta`` at which the SDP found no certificate (the solver's claim, not
        certified); ``inf`` if none failed up to ``beta_max``.
    H : int
        FIR length used in ``beta_step``.
    delta : tuple of float
        Bounds of the uncertainty blocks (``||Delta_b||_inf <= delta_b``, or of ``Delta~_b`` when
        weighted).
    blocks : tuple of int
        Sizes of the uncertainty blocks.
    weighted : bool
        Whether a frequency weight was absorbed into ``P``.
    d_scales : ndarray
        ``d_b`` per block of ``Gamma`` (uncertainty blocks, then ``M_LTV``), normalised to
        ``d_M = 1``.
    multipliers : ndarray
        ``mu_b`` of the LMI (see module docstring).
    X : ndarray
        The LMI's ``X``.
    lmi_check : KYPCheck or None
        Solver-free verification of the LMI with the returned multipliers.
    scaled_hinf : HinfBound or None
        H-infinity bracket of the scaled ``P~11``, computed independently of the LMI: its lower
        end must be ``< 1`` (else the certificate is contradicted and
        :class:`~robust_oco_cert.exceptions.NumericalError` is raised); its upper end is
        ``< 1`` too unless the margin at the bisection's end is below the bracket width
        (``1e-8`` relative).
    scaled_hinf_control : float or None
        python-control's value for the same system.
    independent_agree : bool
        ``|control - hinf.lower| <= 1e-6 * control``.
    sdp_solves : int
        Number of SDPs solved.
    solver : str
        The SDP solver.

    Examples
    --------
    >>> from robust_oco_cert import build_lft
    >>> cert = lmi_beta_search(build_lft((0.9, 0.1), 0.15), 5.3, H=4, rtol=1e-2)   # ||F - 1||
    >>> cert.status, round(cert.beta, 2), round(cert.beta_step / cert.beta, 6)   # 1/sqrt(H)
    ('certified', 0.67, 0.5)
    >>> cert.beta <= cert.beta_infeasible, cert.verify()
    (True, True)
    """

    status: str
    reason: str
    beta: float
    beta_step: float
    beta_infeasible: float
    H: int
    delta: tuple[float, ...]
    blocks: tuple[int, ...]
    weighted: bool
    d_scales: np.ndarray
    multipliers: np.ndarray
    X: np.ndarray
    lmi_check: KYPCheck | None
    scaled_hinf: HinfBound | None
    scaled_hinf_control: float | None
    independent_agree: bool
    sdp_solves: int
    solver: str
    lmi: LMIData | None = field(default=None, repr=False)

    @property
    def certified(self) -> bool:
        """``status == "certified"``."""
        return self.status == "certified"

    @property
    def norm(self) -> str:
        """The induced norm of the certificate: ``"l2"``."""
        return "l2"

    def verify(self) -> bool:
        """Recompute, without the solver, the LMI check and the H-infinity norm of ``P~11``.

        ``True`` iff the LMI with the stored multipliers passes its floating-point check and no
        frequency evaluated by :func:`~robust_oco_cert.hinf.hinf_norm` contradicts it.
        """
        if not self.certified or self.lmi is None:
            return False
        return self.lmi.verify() == ""

    def __repr__(self) -> str:
        if not self.certified:
            return f"L2Search(not certified: {self.reason})"
        up = self.scaled_hinf.upper if self.scaled_hinf else float("nan")
        return (
            f"L2Search(beta={self.beta:.8g} (||M_LTV||_2->2), beta_step="
            f"{self.beta_step:.8g} (||M_t||_2, H={self.H}), beta_infeasible="
            f"{self.beta_infeasible:.8g}, d={np.round(self.d_scales, 6).tolist()}, "
            f"scaled H-inf upper={up:.9g})"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "norm": "l2", "status": self.status, "reason": self.reason,
            "beta": json_float(self.beta), "beta_step": json_float(self.beta_step),
            "beta_infeasible": json_float(self.beta_infeasible), "H": self.H,
            "delta": list(self.delta), "blocks": list(self.blocks), "weighted": self.weighted,
            "d_scales": [json_float(float(v)) for v in self.d_scales],
            "multipliers": [json_float(float(v)) for v in self.multipliers],
            "lmi_check": None if self.lmi_check is None else self.lmi_check.to_dict(),
            "scaled_hinf": None if self.scaled_hinf is None else
            {"lower": self.scaled_hinf.lower, "upper": self.scaled_hinf.upper},
            "scaled_hinf_control": json_float(self.scaled_hinf_control),
            "independent_agree": self.independent_agree, "sdp_solves": self.sdp_solves,
            "solver": self.solver,
        }


def lmi_beta_search(
    lft: Interconnection,
    delta_l2: Any,
    *,
    H: int = 1,
    blocks: Sequence[int] | None = None,
    weight: Any = None,
    rtol: float = 1e-6,
    beta_max: float = 1e6,
    solver: str = "CLARABEL",
) -> L2Search:
    """Largest ``beta`` certified by the scaled small-gain theorem in the induced l2 norm.

    Theorem 2 of the paper (eq. (P11til)) with ``||Delta_b||_{2->2} <= delta_b`` (the H-infinity
    norm, e.g. ``hinf_norm(Delta).upper``) and ``||M_LTV||_{2->2} <= beta``, with constant
    block-scalar D-scales: the KYP LMI of the module docstring, bisection on ``beta``, every
    candidate verified without the solver.

    Parameters
    ----------
    lft : Interconnection
        From :func:`~robust_oco_cert.lft.build_lft`.
    delta_l2 : float or sequence of float
        H-infinity bound of each uncertainty block (one value is used for every block). With a
        ``weight``, the bound on ``Delta~ = Delta W_Delta^{-1}`` (1 for a normalised weight).
    H : int, optional
        FIR length of the OCO gains, for ``beta_step = beta / sqrt(H)``.
    blocks : sequence of int, optional
        Sizes of the diagonal blocks of ``Delta = diag(Delta_1, ..., Delta_k)`` acting on
        consecutive input channels; default one full ``nu x nu`` block.
    weight : system, UncertaintyWeight or sequence of them, optional
        Frequency weight ``W_Delta`` (``Delta = Delta~ W_Delta``), one per block when there are
        several blocks (block diagonal). Absorbed on the ``p`` channel (:func:`weighted_P11`).
    rtol : float, optional
        Relative width of the final bisection bracket.
    beta_max : float, optional
        Bisection stops (certified) if ``beta_max`` itself is certified.
    solver : {"CLARABEL", "SCS"}, optional
        SDP solver through cvxpy.

    Returns
    -------
    L2Search
        ``status="not certified"`` (with the reason) if no ``beta >= 0`` passes, i.e. the
        uncertainty loop alone fails the scaled test; that is a result, not an exception.

    Raises
    ------
    InputError, DimensionError
        On bad arguments.
    SolverError
        If the SDP solver fails (an exception or a status other than optimal, inaccurate
        optimal or infeasible), or if its answer at ``beta = 0`` contradicts the certified
        condition ``delta ||P_pq||_inf < 1`` of a single uncertainty block. A failing solver is
        never reported as "not certified".

    Examples
    --------
    >>> from robust_oco_cert import lai_seiler, hinf_norm
    >>> ex = lai_seiler()
    >>> cert = lmi_beta_search(ex.lft(), hinf_norm(ex.Delta).upper)
    >>> cert.certified, round(cert.beta, 3), cert.verify()
    (True, 0.669, True)
    """
    st = structure_of(lft, delta_l2, blocks, weight, "delta_l2", norm="l2")
    H = check_H(H)
    rtol = check_positive(rtol, "rtol")
    beta_max = check_positive(beta_max, "beta_max")
    check_options(solver, "solver", SDP_SOLVERS)
    counter = [0]

    def attempt(beta: float) -> LMIAttempt:
        return solve_lmi(st, st.scales(beta), solver, counter)

    a0 = attempt(0.0)
    if not a0.ok:
        return _not_certified(st, H, counter[0], solver, _reason_l2(st, a0, solver))
    lo, lo_att = 0.0, a0
    hi = 1.0
    infeasible = math.inf
    while True:
        a = attempt(hi)
        if not a.ok:
            infeasible = hi
            break
        lo, lo_att = hi, a
        if hi >= beta_max:
            break
        hi = min(4.0 * hi, beta_max)
    if math.isfinite(infeasible):
        while lo == 0.0:  # shrink until something passes
            mid = 0.125 * hi
            if mid < 1e-12:
                break
            a = attempt(mid)
            if a.ok:
                lo, lo_att = mid, a
            else:
                hi = mid
        for _ in range(_MAX_BISECTIONS):
            if lo == 0.0 or hi - lo <= rtol * hi:
                break
            mid = math.sqrt(lo) * math.sqrt(hi) if hi / lo > 4 else 0.5 * (lo + hi)
            if not lo < mid < hi:  # adjacent floats: rtol is below rounding
                break
            a = attempt(mid)
            if a.ok:
                lo, lo_att = mid, a
            else:
                hi = mid
        infeasible = hi
    ind = independent_check(lo_att)
    if not ind.consistent:
        raise NumericalError(
            f"the LMI certificate at beta = {lo:.6g} passed its floating-point check but the "
            f"scaled system's H-infinity norm is >= {ind.hinf.lower if ind.hinf else math.nan} "
            ">= 1; please report this"
        )
    reason = (
        f"scaled small gain in l2 holds with constant D-scales up to beta = {lo:.6g}"
        if math.isfinite(infeasible) else f"certified up to beta_max = {beta_max:g}"
    )
    if lo == 0.0:
        reason = ("only beta = 0 is certified (the uncertainty loop alone passes; no beta > "
                  "1e-12 does)")
    return L2Search(
        status="certified", reason=reason, beta=lo, beta_step=lo / math.sqrt(H),
        beta_infeasible=infeasible, H=H, delta=tuple(float(v) for v in st.delta),
        blocks=st.sizes, weighted=st.weighted, d_scales=read_only(lmi_d_scales(lo_att)),
        multipliers=read_only(lo_att.mu if lo_att.mu is not None else []),
        X=read_only(lo_att.X if lo_att.X is not None else np.zeros((0, 0))),
        lmi_check=lo_att.check, scaled_hinf=ind.hinf, scaled_hinf_control=ind.control,
        independent_agree=ind.agree, sdp_solves=counter[0], solver=solver,
        lmi=lmi_data(st, lo_att),
    )


def _reason_l2(st: Structure, a0: LMIAttempt, solver: str) -> str:
    """Why ``beta = 0`` failed, claiming no more than is proven without the solver.

    The diagonal blocks ``P_pq,b`` are invariant under the block-scalar D-scaling, so
    ``delta_b ||P_pq,b||_inf >= 1`` (certified lower bound) proves that no D-scales exist. With
    one uncertainty block that condition is also sufficient (the scaling cancels): if
    ``delta ||P_pq||_inf < 1`` is certified, the SDP's failure contradicts it and is raised.
    """
    rows, cols = st.row_blocks(), st.col_blocks()
    parts, proven, below = [], [], True
    for b in range(st.k - 1):
        Pb = st.P11[rows[b], cols[b]]
        if Pb.nstates:
            hb = hinf_norm(Pb)
            lo, up = st.delta[b] * hb.lower, st.delta[b] * hb.upper
        else:
            lo = up = st.delta[b] * float(np.linalg.norm(Pb.D, 2))
        parts.append(f"delta_{b} ||P_pq,{b}||_inf = {lo:.6g}" if f"{up:.6g}" == f"{lo:.6g}"
                     else f"delta_{b} ||P_pq,{b}||_inf in [{lo:.6g}, {up:.6g}]")
        if lo >= 1.0:
            proven.append(b)
        below = below and up < 1.0
    if proven:
        return ("no beta >= 0 is certified: the scaled test fails already for the uncertainty "
                "loop alone (M_LTV = 0): delta_b ||P_pq,b||_inf >= 1 (certified lower bound, "
                "not changed by D-scales) for block(s) "
                f"{', '.join(str(b) for b in proven)}; " + ", ".join(parts))
    what = (f"the SDP solver {solver} found no D-scales" if not a0.t > 0.0 else
            "the SDP's D-scales failed the solver-free LMI check")
    if st.k == 2 and below:
        err, verdict = ((SolverError, "the SDP's answer contradicts it") if not a0.t > 0.0 else
                        (NumericalError, "the certificate could not be verified"))
        raise err(
            f"at beta = 0 {what}, but the scaled test for one uncertainty block is "
            f"delta ||P_pq||_inf < 1 and {parts[0]} < 1 (certified, hinf_norm): {verdict}; "
            f"try another solver= (one of {SDP_SOLVERS})"
        )
    return (f"no beta >= 0 is certified: at beta = 0 (M_LTV = 0) {what} (not proven "
            "impossible: the certified necessary conditions delta_b ||P_pq,b||_inf < 1 do not "
            "decide it); " + ", ".join(parts))


def _not_certified(st: Structure, H: int, solves: int, solver: str, reason: str
                   ) -> L2Search:
    return L2Search(
        status="not certified", reason=reason, beta=0.0, beta_step=0.0, beta_infeasible=0.0,
        H=H, delta=tuple(float(v) for v in st.delta), blocks=st.sizes, weighted=st.weighted,
        d_scales=read_only(np.full(st.k, np.nan)), multipliers=read_only(np.full(st.k, np.nan)),
        X=read_only(np.zeros((0, 0))), lmi_check=None, scaled_hinf=None,
        scaled_hinf_control=None, independent_agree=True, sdp_solves=solves, solver=solver,
    )


@dataclass(frozen=True, eq=False)
class ScaledNormL2:
    """Result of :func:`scaled_norm_l2`: ``inf_D ||D^{-1} P11 S D||_inf`` at fixed scales.

    Attributes
    ----------
    gamma : float
        Verified: with the returned D-scales the LMI for ``P~11 / gamma`` passes the solver-free
        check, so ``inf_D ||P~11||_inf <= ||P~11||_inf < gamma``.
    gamma_infeasible : float
        Largest tested ``gamma`` at which no verified D-scales were found (the SDP's claim, not
        certified; ``0`` if every tested ``gamma`` passed). Not a proven lower bound on the
        infimum; ``scaled_hinf`` may even lie below it when the LMI check failed at that
        ``gamma`` for want of margin.
    d_scales : ndarray
        Block scalings (last block normalised to 1).
    scaled_hinf : HinfBound
        Certified bracket of ``||P~11||_inf`` at the returned D-scales, by
        :func:`~robust_oco_cert.hinf.hinf_norm` independently of the LMI; its lower end is
        ``< gamma`` (checked).
    scaled_hinf_control : float
        python-control's value for the same system (not certified; compared, not checked).
    sdp_solves : int
        Number of SDPs solved.
    independent_agree : bool
        ``|control - hinf.lower| <= 1e-6 * control`` (relative, on ``P~11 / gamma``).

    Examples
    --------
    >>> from robust_oco_cert import build_lft
    >>> sn = scaled_norm_l2(build_lft((0.9, 0.1), 0.15), 5.3, 0.5, rtol=1e-3)
    >>> float(sn.d_scales[-1]), round(sn.scaled_hinf_control, 4)   # d_M = 1; python-control
    (1.0, 0.9372)
    """

    gamma: float
    gamma_infeasible: float
    d_scales: np.ndarray
    scaled_hinf: HinfBound
    scaled_hinf_control: float
    sdp_solves: int
    independent_agree: bool = True

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "gamma": self.gamma, "gamma_infeasible": self.gamma_infeasible,
            "d_scales": self.d_scales.tolist(),
            "scaled_hinf": {"lower": self.scaled_hinf.lower, "upper": self.scaled_hinf.upper},
            "scaled_hinf_control": self.scaled_hinf_control, "sdp_solves": self.sdp_solves,
            "independent_agree": self.independent_agree,
        }

    def __repr__(self) -> str:
        return (
            f"ScaledNormL2(gamma={self.gamma:.9g}, gamma_infeasible={self.gamma_infeasible:.9g}, "
            f"hinf=[{self.scaled_hinf.lower:.9g}, {self.scaled_hinf.upper:.9g}], "
            f"control={self.scaled_hinf_control:.9g})"
        )


def scaled_norm_l2(
    lft: Interconnection,
    delta_l2: Any,
    beta: float,
    *,
    blocks: Sequence[int] | None = None,
    weight: Any = None,
    rtol: float = 1e-7,
    solver: str = "CLARABEL",
) -> ScaledNormL2:
    """Best constant-D-scaled H-infinity norm ``inf_D ||D^{-1} P11 S D||_inf`` (SDP + bisection).

    ``||P~11|| < gamma`` iff the scaled test passes for the scales ``S / gamma``, so the infimum
    is found by bisection on ``gamma`` over the verified LMI of :func:`lmi_beta_search`. What is
    proven is ``gamma``: the LMI for ``P~11 / gamma`` with the returned D-scales passes the
    solver-free check. The same scaled system is then bracketed independently by
    :func:`~robust_oco_cert.hinf.hinf_norm`: if its certified lower end is ``>= gamma`` the two
    contradict each other and :class:`~robust_oco_cert.exceptions.NumericalError` is raised. Its
    bracket is returned as ``scaled_hinf``. python-control's value is only reported
    (``scaled_hinf_control``, ``independent_agree``). ``gamma_infeasible``, the bottom of the
    bisection bracket, is the SDP's claim and is not checked.

    Parameters
    ----------
    lft, delta_l2
        As in :func:`lmi_beta_search`.
    beta : float
        Bound on ``||M_LTV||_{2->2}`` (``> 0``).
    blocks, weight
        As in :func:`lmi_beta_search`.
    rtol : float, optional
        Relative width of the bisection bracket on ``gamma``.
    solver
        As in :func:`lmi_beta_search`.

    Returns
    -------
    ScaledNormL2

    Raises
    ------
    SolverError
        If the SDP solver fails (exception or unusable status), or finds no verified D-scales
        even well above ``||P11 S||_inf`` (where ``D = I`` works), so no bracket exists.
    NumericalError
        If the independent H-infinity bracket contradicts the verified LMI.

    Examples
    --------
    >>> from robust_oco_cert import build_lft
    >>> sn = scaled_norm_l2(build_lft((0.9, 0.1), 0.15), 5.3, 0.5, rtol=1e-3)
    >>> round(sn.scaled_hinf.lower, 4), sn.gamma_infeasible <= sn.scaled_hinf.lower <= sn.gamma
    (0.9372, True)
    """
    st = structure_of(lft, delta_l2, blocks, weight, "delta_l2", norm="l2")
    beta = check_positive(beta, "beta")
    rtol = check_positive(rtol, "rtol")
    check_options(solver, "solver", SDP_SOLVERS)
    if np.any(st.delta == 0):
        raise InputError("scaled_norm_l2 needs positive delta for every block")
    s = st.scales(beta)
    counter = [0]
    P = st.P11
    Pn = DiscreteSystem(P.A, P.B * s[st.col_of][None, :], P.C, P.D * s[st.col_of][None, :])
    hi0 = hinf_norm(Pn).upper * (1.0 + 1e-6)  # D = I is a candidate
    if not (0.0 < hi0 < math.inf):
        raise NumericalError(f"||P11 S||_inf <= {hi0!r}: no positive, finite gamma to bisect from")
    # D = I passes in exact arithmetic at hi0; allow the SDP some slack, but bounded: a loop
    # without end ran to gamma = inf (and a NaN bracket) when every solve failed
    hi, hi_att = hi0, solve_lmi(st, s / hi0, solver, counter)
    for _ in range(_MAX_EXPANSIONS):
        if hi_att.ok:
            break
        hi *= 1.5
        hi_att = solve_lmi(st, s / hi, solver, counter)
    if not hi_att.ok:
        raise SolverError(
            f"the SDP solver {solver} found no verified D-scales even at gamma = {hi:.6g} "
            f"({hi / hi0:.3g} times ||P11 S||_inf, where D = I already works): cannot bracket "
            f"the scaled norm; try another solver= (one of {SDP_SOLVERS})"
        )
    lo = 0.0
    for _ in range(_MAX_BISECTIONS):
        if hi - lo <= rtol * hi or hi < 1e-12 * hi0:  # converged, or tends to 0
            break
        mid = 0.5 * (lo + hi) if lo > 0 else 0.5 * hi
        if not lo < mid < hi:  # adjacent floats: rtol is below rounding
            break
        a = solve_lmi(st, s / mid, solver, counter)
        if a.ok:
            hi, hi_att = mid, a
        else:
            lo = mid
    # the proven claim is the solver-free LMI check of hi_att: ||P~11 / gamma||_inf < 1. The
    # certified H-infinity bracket of the same scaled system, computed independently, must
    # not contradict it (its lower end is an evaluated sigma_max, rounded down)
    ind = independent_check(hi_att)
    assert ind.hinf is not None and ind.control is not None
    if not ind.consistent:
        raise NumericalError(
            f"the LMI check certified ||P~11||_inf < gamma = {hi:.9g}, but hinf_norm finds "
            f"||P~11||_inf >= {ind.hinf.lower * hi:.9g} at the same D-scales; please report this"
        )
    # the scaled system of the attempt is P~11 / gamma; rescale to P~11 (rounded outwards)
    hb = ind.hinf
    scaled = HinfBound(lower=float(np.nextafter(hb.lower * hi, 0.0)),
                       upper=float(round_up(hb.upper * hi, 1)),
                       peak_frequency=hb.peak_frequency,
                       method=hb.method + " (times gamma)", system=hb.system,
                       certificate=hb.certificate, check=hb.check, rtol=hb.rtol,
                       evaluations=hb.evaluations)
    return ScaledNormL2(gamma=hi, gamma_infeasible=lo, d_scales=read_only(lmi_d_scales(hi_att)),
                        scaled_hinf=scaled, scaled_hinf_control=ind.control * hi,
                        sdp_solves=counter[0], independent_agree=ind.agree)
