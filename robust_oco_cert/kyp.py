"""The scaled small-gain test in the induced l2 norm as a KYP linear matrix inequality.

Theorem 2 of the paper (eq. (P11til)) holds in any induced norm. In l2,
``||Delta||_{2->2}`` is the H-infinity norm of ``Delta``
(:func:`~robust_oco_cert.hinf.hinf_norm`), the scaled condition
``||D^{-1} P11 S D||_inf < 1`` with constant block-scalar D-scales is a KYP linear matrix
inequality, solved as an SDP by cvxpy + Clarabel, and every answer is re-verified without the
solver (:class:`LMIData`).

The scaled l2 condition as an LMI
---------------------------------
Let ``P11 = (A, B, C, D)`` map ``[q; u_oco] -> [p; w_hat]``; block ``b`` of
``Gamma = diag(Delta_1, ..., Delta_k, M_LTV)`` reads the rows ``r(b)`` of ``P11``'s output and
drives the columns ``c(b)`` of its input, with norm bound ``s_b`` (``delta_b``, and ``beta`` for
``M_LTV``). With ``S = diag(s_b I)`` on the columns and block-scalar ``D = diag(d_b I)``,
``P~11 = D^{-1} P11 S D = (A, B S D, D^{-1} C, D^{-1} D S D)``. By the bounded-real lemma,
``||P~11||_inf < 1`` iff some ``X`` satisfies::

    [A  BSD]' X [A  BSD] + [C  DSD]' D^-2 [C  DSD] - blkdiag(X, I)  <  0.

The congruence with ``blkdiag(I, (SD)^{-1})`` and ``lambda_b = d_b^{-2}``,
``mu_b = lambda_b / s_b^2`` make it linear in ``(X, mu)``::

    L(X, mu) = [A  B]' X [A  B] + [C  D]' Lo [C  D] - blkdiag(X, Li)  <  0,
    Lo = diag(s_b^2 mu_b on the rows r(b)),   Li = diag(mu_b on the columns c(b)).

Units of beta
-------------
``beta`` bounds ``||M_LTV||_{2->2}``. For the OCO FIR ``u_t = M_t W_t`` with ``H`` taps,
``||M_LTV||_{2->2} <= sqrt(H) sup_t ||M_t||_2`` (Cauchy-Schwarz over the taps; proof in
``docs/conservatism.md``, :func:`fir_ltv_l2_bound`), so the per-step constraint is
``||M_t||_2 <= beta / sqrt(H)`` (``beta_step``), enforced by
:func:`~robust_oco_cert.projections.project_spectral_ball`. The l_inf certificates bound the
max row sum ``||M_t||_{inf->inf}`` (paper Theorem 3); for ``nu = nx H = 1`` the two coincide.

References
----------
.. [1] M. Lai, P. Seiler, "Robust online convex optimization for disturbance rejection",
   arXiv:2405.07037 (Theorems 1-3).
.. [2] A. Packard, J. Doyle, "The complex structured singular value", Automatica 29(1), 1993.
   doi:10.1016/0005-1098(93)90175-S
.. [3] S. Boyd et al., *Linear Matrix Inequalities in System and Control Theory*, SIAM, 1994.
.. [4] M. Khammash, J. B. Pearson, IEEE TAC 36(4), 1991 (l_inf structured robustness).
   doi:10.1109/9.75101
"""


from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._json import from_json_float, jsonable
from ._solvers import ProblemCache, solve
from ._validation import read_only
from .bounded_real import KYPCheck, kyp_lmi_check
from .exceptions import InputError, NumericalError, SolverError
from .hinf import HinfBound, control_hinf_norm, hinf_norm
from .rounding import round_up
from .structure import Structure
from .systems import DiscreteSystem

__all__ = ["LMIData", "LMIAttempt", "IndependentCheck", "solve_lmi", "lmi_data", "lmi_d_scales",
           "independent_check", "lmi_certificate_at", "SDP_SOLVERS", "CLARABEL_OPTIONS",
           "HINF_AGREEMENT_RTOL"]

#: Relative agreement required between :func:`hinf_norm` and python-control on a scaled system.
HINF_AGREEMENT_RTOL = 1e-6
#: Clarabel settings for the LMI (tighter than the defaults, so that verification succeeds
#: close to the boundary).
CLARABEL_OPTIONS: dict[str, float] = {
    "tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10, "max_iter": 300,
}
#: Solvers accepted by the l2 functions.
SDP_SOLVERS: tuple[str, ...] = ("CLARABEL", "SCS")


def _lmi_problem(key: tuple[Any, ...]) -> tuple[Any, Any, Any, Any, Any]:
    """Cvxpy problem for one ``(A, B, C, D, row_of, col_of)``; DPP in the squared scales."""
    import cvxpy as cp

    n, m, p, k, data = key
    arr = np.frombuffer(data, dtype=float)
    A = arr[: n * n].reshape(n, n)
    B = arr[n * n : n * n + n * m].reshape(n, m)
    o = n * n + n * m
    C = arr[o : o + p * n].reshape(p, n)
    o += p * n
    D = arr[o : o + p * m].reshape(p, m)
    o += p * m
    row_of = arr[o : o + p].astype(int)
    col_of = arr[o + p : o + p + m].astype(int)
    X = cp.Variable((n, n), symmetric=True, name="X")
    mu = cp.Variable(k, nonneg=True, name="mu")
    t = cp.Variable(name="t")
    s2 = cp.Parameter(k, nonneg=True, name="s2")
    Z = np.hstack([A, B])
    W = np.hstack([C, D])
    L = Z.T @ X @ Z
    for b in range(k):
        Wb = W[row_of == b]
        if Wb.size:
            L = L + (s2[b] * mu[b]) * (Wb.T @ Wb)
    Li = cp.diag(mu[col_of])
    L = L - cp.bmat([[X, np.zeros((n, m))], [np.zeros((m, n)), Li]])
    L = 0.5 * (L + L.T)
    cons = [L + t * np.eye(n + m) << 0, X >> 0, cp.sum(mu) == 1]
    prob = cp.Problem(cp.Maximize(t), cons)
    return prob, X, mu, t, s2


def _key(P: DiscreteSystem, row_of: np.ndarray, col_of: np.ndarray, k: int) -> tuple[Any, ...]:
    data = np.concatenate([P.A.ravel(), P.B.ravel(), P.C.ravel(), P.D.ravel(),
                           row_of.astype(float), col_of.astype(float)])
    return (P.nstates, P.ninputs, P.noutputs, k, data.tobytes())


#: The LMI problems, one per ``(P11, blocks)``, solved under one lock.
_LMI_PROBLEMS = ProblemCache(_lmi_problem)

#: Most states of ``P11`` for which the KYP LMI is built: ``certify_margin(norm="l2")``, a
#: bisection of 20 to 30 solves, took 10 s at 16 states and 190 s at 48 (2-core machine); the
#: solve time grows as the fourth to fifth power of the states.
LMI_MAX_STATES = 48


@dataclass(frozen=True, eq=False)
class LMIAttempt:
    """One solve of the LMI at fixed scales: whether its answer passed the solver-free check."""

    ok: bool
    t: float
    X: np.ndarray | None
    mu: np.ndarray | None  # per block (zero-scale blocks: nan)
    check: KYPCheck | None
    P: DiscreteSystem | None  # reduced P11 (zero-scale blocks removed)
    row_of: np.ndarray | None
    col_of: np.ndarray | None
    scales: np.ndarray


def _weights(scales: np.ndarray, mu: np.ndarray, row_of: np.ndarray,
             col_of: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``Lambda_o`` (rounded up: safe) and ``Lambda_i`` for multipliers ``mu``."""
    lam = round_up(scales * scales * mu)
    return np.diag(lam[row_of]), np.diag(mu[col_of])


def _reduce(st: Structure, scales: np.ndarray) -> tuple[DiscreteSystem, np.ndarray,
                                                          np.ndarray, np.ndarray]:
    """Remove the blocks with zero scale; return reduced P11, row/col maps, active blocks."""
    active = np.flatnonzero(scales > 0)
    rows = np.isin(st.row_of, active)
    cols = np.isin(st.col_of, active)
    P = st.P11[np.flatnonzero(rows), np.flatnonzero(cols)]
    remap = {int(b): i for i, b in enumerate(active)}
    row_of = np.array([remap[int(b)] for b in st.row_of[rows]], dtype=int)
    col_of = np.array([remap[int(b)] for b in st.col_of[cols]], dtype=int)
    return P, row_of, col_of, active


@dataclass(frozen=True, eq=False)
class LMIData:
    """The numbers an l2 certificate rests on: ``X`` and multipliers ``mu`` of the KYP LMI.

    The claim ``||Lambda_o^{1/2} P11 Lambda_i^{-1/2}||_inf < 1`` (module docstring) is checked by
    :meth:`verify` without any solver: :func:`~robust_oco_cert.hinf.kyp_lmi_check` with the
    stored ``X`` and ``mu`` (rounding included), and no frequency evaluated by
    :func:`~robust_oco_cert.hinf.hinf_norm` may contradict it.

    Attributes
    ----------
    P : DiscreteSystem
        ``P11`` without the blocks of zero bound (rows ``keep_rows``, columns ``keep_cols``).
    X : ndarray
        The LMI's ``X``.
    mu : ndarray
        Multiplier ``mu_b`` of each block of ``Gamma`` (``nan`` for removed blocks).
    scales : ndarray
        Bound ``s_b`` of each block (``delta_b``, then ``beta``).
    row_of, col_of : ndarray of int
        Block (among the kept ones) of each row and column of ``P``.
    keep_rows, keep_cols : ndarray of int
        Rows and columns of the full ``P11`` that ``P`` keeps.
    """

    P: DiscreteSystem
    X: np.ndarray
    mu: np.ndarray
    scales: np.ndarray
    row_of: np.ndarray
    col_of: np.ndarray
    keep_rows: np.ndarray
    keep_cols: np.ndarray

    def verify(self, P11: DiscreteSystem | None = None) -> str:
        """Recheck the LMI for the stored ``P`` or, given, for ``P11`` (full); ``""`` if it holds.

        Returns the reason the check fails otherwise.
        """
        P = self.P
        if P11 is not None:
            if P11.noutputs <= int(np.max(self.keep_rows, initial=-1)) or \
                    P11.ninputs <= int(np.max(self.keep_cols, initial=-1)):
                return (f"your P11 ({P11.noutputs} x {P11.ninputs}) lacks the channels of the "
                        "certificate's")
            P = P11[self.keep_rows, self.keep_cols]
            if P.nstates != self.X.shape[0] or (P.noutputs, P.ninputs) != (self.P.noutputs,
                                                                          self.P.ninputs):
                return (f"the certificate's LMI is for a P11 with {self.X.shape[0]} states and "
                        f"{self.P.noutputs} x {self.P.ninputs} channels; yours has "
                        f"{P.nstates} states and {P.noutputs} x {P.ninputs}")
        active = np.flatnonzero(self.scales > 0)
        if active.size == 0:  # every block removed: nothing is left to bound
            return ""
        if not (np.all(np.isfinite(self.mu[active])) and np.all(self.mu[active] > 0)
                and np.all(np.isfinite(self.X))):
            return "the stored multipliers must be positive and finite, X finite"
        Wo, Wi = _weights(self.scales[active], self.mu[active], self.row_of, self.col_of)
        chk = kyp_lmi_check(P.A, P.B, P.C, P.D, self.X, Wo, Wi)
        if not chk.certified:
            return "the KYP LMI with the stored X and multipliers fails its solver-free check"
        data = LMIData(P, self.X, self.mu, self.scales, self.row_of, self.col_of,
                       self.keep_rows, self.keep_cols)
        lower = _hinf_loose(_scaled_system(data)).lower
        if not lower < 1.0:
            return f"the scaled system has ||P~11||_inf >= {lower:.9g}, contradicting the LMI"
        return ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready arrays (``nan`` multipliers as ``None``)."""
        return {
            "P": {k: getattr(self.P, k).tolist() for k in "ABCD"},
            "X": self.X.tolist(), "mu": jsonable(self.mu), "scales": jsonable(self.scales),
            "row_of": self.row_of.tolist(), "col_of": self.col_of.tolist(),
            "keep_rows": self.keep_rows.tolist(), "keep_cols": self.keep_cols.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LMIData:
        """Inverse of :meth:`to_dict`."""
        P = d["P"]

        def ints(x: Any) -> np.ndarray:
            return read_only(np.asarray(x, dtype=int).reshape(-1), dtype=int)

        def floats(x: Any) -> np.ndarray:
            return read_only([from_json_float(v) for v in x])

        return cls(P=DiscreteSystem(P["A"], P["B"], P["C"], P["D"]),
                   X=read_only(np.asarray(d["X"], dtype=float).reshape(
                       len(P["A"]), len(P["A"]))),
                   mu=floats(d["mu"]), scales=floats(d["scales"]), row_of=ints(d["row_of"]),
                   col_of=ints(d["col_of"]), keep_rows=ints(d["keep_rows"]),
                   keep_cols=ints(d["keep_cols"]))


def lmi_data(st: Structure, att: LMIAttempt) -> LMIData | None:
    """Return the :class:`LMIData` of a successful attempt (``None`` without multipliers)."""
    if att.P is None or att.mu is None or att.X is None or att.row_of is None \
            or att.col_of is None:
        return None
    active = np.flatnonzero(att.scales > 0)
    return LMIData(P=att.P, X=read_only(att.X), mu=read_only(att.mu),
                   scales=read_only(att.scales), row_of=read_only(att.row_of, dtype=int),
                   col_of=read_only(att.col_of, dtype=int),
                   keep_rows=read_only(np.flatnonzero(np.isin(st.row_of, active)), dtype=int),
                   keep_cols=read_only(np.flatnonzero(np.isin(st.col_of, active)), dtype=int))


def solve_lmi(st: Structure, scales: np.ndarray, solver: str, counter: list[int]) -> LMIAttempt:
    """Solve the LMI at ``scales`` (cached problem) and check the answer without the solver."""
    import cvxpy as cp

    if st.P11.nstates > LMI_MAX_STATES:
        raise InputError(
            f"the l2 certificate solves a KYP LMI in the states of P11; it has "
            f"{st.P11.nstates}, at most {LMI_MAX_STATES} are handled (the SDP grows as the "
            "fourth to fifth power of the states); use the induced l-inf norm (norm='linf')"
        )
    P, row_of, col_of, active = _reduce(st, scales)
    s = scales[active]
    fail = LMIAttempt(False, -math.inf, None, None, None, P, row_of, col_of, scales)
    if active.size == 0:
        return LMIAttempt(True, math.inf, np.zeros((0, 0)), np.full(st.k, np.nan), None, P,
                        row_of, col_of, scales)
    counter[0] += 1
    opts = CLARABEL_OPTIONS if solver == "CLARABEL" else {"eps": 1e-9, "max_iters": 50_000}
    # a crash is not "no D-scales exist": solve() raises SolverError from it
    with _LMI_PROBLEMS.use(_key(P, row_of, col_of, active.size)) as (prob, X, mu, t, s2):
        s2.value = s * s
        status = solve(prob, solver, what="the scaled small-gain LMI",
                       hint=f"try another solver= (one of {SDP_SOLVERS})",
                       accept=(cp.OPTIMAL, cp.OPTIMAL_INACCURATE, cp.INFEASIBLE,
                               cp.INFEASIBLE_INACCURATE), **opts)
        tv = math.nan if t.value is None else float(t.value)
        Xv = None if X.value is None else np.array(X.value, dtype=float)
        muv = None if mu.value is None else np.array(mu.value, dtype=float)
    if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        # the solver's claim that this LMI has no solution: only ever used to lower beta (or
        # gamma) and reported as uncertified; at beta = 0 _reason_l2 checks it independently
        return fail
    if math.isnan(tv):
        raise SolverError(
            f"cvxpy SDP solver {solver} reported status {status!r} but no value for the "
            f"LMI margin t; try another solver= (one of {SDP_SOLVERS})"
        )
    if not tv > 0.0:
        return LMIAttempt(False, tv, None, None, None, P, row_of, col_of, scales)
    if Xv is None or muv is None:
        raise SolverError(
            f"cvxpy SDP solver {solver} reported status {status!r} but no multipliers; try "
            f"another solver= (one of {SDP_SOLVERS})"
        )
    Xv = 0.5 * (Xv + Xv.T)
    muv = np.maximum(muv, 0.0)
    Wo, Wi = _weights(s, muv, row_of, col_of)
    chk = kyp_lmi_check(P.A, P.B, P.C, P.D, Xv, Wo, Wi)
    mu_full = np.full(st.k, np.nan)
    mu_full[active] = muv
    return LMIAttempt(chk.certified, tv, Xv, mu_full, chk, P, row_of, col_of, scales)


def _scaled_system(att: LMIAttempt | LMIData) -> DiscreteSystem:
    """``P~11 = Lambda_o^{1/2} P11 Lambda_i^{-1/2}`` of an attempt (reduced blocks)."""
    assert att.P is not None and att.mu is not None and att.row_of is not None
    assert att.col_of is not None
    active = np.flatnonzero(att.scales > 0)
    mu, s = att.mu[active], att.scales[active]
    lam = s * s * mu
    ro = np.sqrt(lam[att.row_of])
    ci = 1.0 / np.sqrt(mu[att.col_of])
    P = att.P
    return DiscreteSystem(P.A, P.B * ci[None, :], ro[:, None] * P.C,
                          ro[:, None] * P.D * ci[None, :], P.dt)


def lmi_d_scales(att: LMIAttempt) -> np.ndarray:
    """Return ``d_b = lambda_b^{-1/2}`` normalised to ``d_M = 1`` (nan for removed blocks)."""
    assert att.mu is not None
    lam = att.scales**2 * att.mu
    d = 1.0 / np.sqrt(lam)
    ref = d[-1] if np.isfinite(d[-1]) else np.nanmax(d)
    return d / ref


# ============================================================================================
# results
# ============================================================================================


def _hinf_loose(S: DiscreteSystem) -> HinfBound:
    """:func:`hinf_norm` at ``rtol = 1e-8``, loosened tenfold while it cannot be certified."""
    rtol = 1e-8
    while True:
        try:
            return hinf_norm(S, rtol=rtol)
        except NumericalError:
            if rtol >= 1e-3:
                raise
            rtol *= 10.0


@dataclass(frozen=True, eq=False)
class IndependentCheck:
    """The scaled system's H-infinity bracket, computed independently of the LMI."""

    hinf: HinfBound | None
    control: float | None
    consistent: bool  # no evaluated frequency contradicts the LMI (hinf.lower < bound)
    agree: bool


def independent_check(att: LMIAttempt, *, bound: float = 1.0) -> IndependentCheck:
    """Bracket the scaled system of ``att`` by :func:`hinf_norm` and python-control."""
    if att.P is None or att.P.nstates == 0 or att.mu is None:
        return IndependentCheck(None, None, True, True)
    S = _scaled_system(att)
    hb = _hinf_loose(S)
    ref = control_hinf_norm(S)
    agree = abs(ref - hb.lower) <= HINF_AGREEMENT_RTOL * max(ref, 1e-300)
    return IndependentCheck(hb, ref, hb.lower < bound, agree)


def lmi_certificate_at(
    st: Structure, beta: float, solver: str
) -> tuple[LMIData | None, np.ndarray, HinfBound | None, str]:
    """Solve the LMI at one ``beta``: ``(lmi, d_scales, scaled_hinf, reason)``.

    ``lmi`` is ``None`` (with the ``reason``) when no D-scales passing the solver-free check
    were found at this ``beta``.
    """
    att = solve_lmi(st, st.scales(beta), solver, [0])
    if not att.ok:
        why = ("the SDP found no D-scales" if not att.t > 0.0 else
               "the SDP's D-scales failed the solver-free LMI check")
        return None, np.full(st.k, np.nan), None, f"not certified at beta = {beta:.6g}: {why}"
    ind = independent_check(att)
    if not ind.consistent:
        raise NumericalError(
            f"the LMI certificate at beta = {beta:.6g} passed its floating-point check but the "
            "scaled system's H-infinity norm is >= 1; please report this"
        )
    return lmi_data(st, att), lmi_d_scales(att), ind.hinf, ""
