"""The one-call API: :func:`certify_margin` and its :class:`MarginReport` (either norm)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._json import jsonable
from ._validation import check_count, check_nonnegative, check_options
from .certificate import CERTIFIED, Certificate, html_table
from .dscales import DEFAULT_STRICTNESS
from .exceptions import InputError, NumericalError, SolverError, UnstableSystemError
from .hinf import hinf_norm
from .kyp import LMI_MAX_STATES
from .lft import Estimator, Interconnection, build_lft
from .norms import NormBound, linf_induced_norm
from .rounding import directed
from .search import NORMS, known_delta_beta, max_beta
from .search_results import BetaResult, KnownDeltaResult
from .systems import as_system

__all__ = ["MarginReport", "certify_margin"]


@dataclass(frozen=True, eq=False)
class MarginReport:
    """Everything :func:`certify_margin` established, with a readable ``str()`` and a plot.

    Attributes
    ----------
    status, reason, beta, beta_upper, d_scales, binding_rows, certificate, norm, method
        As in :class:`~robust_oco_cert.search_results.BetaResult` (``result``).
    delta : float
        The uncertainty bound used.
    delta_source : str
        Where it came from (given, or the certified upper bound of the uncertainty's norm).
    theorem1_beta : float
        l-inf: the unscaled Theorem 1 ``beta`` (``nan`` when ``delta ||P11|| >= 1``, and in l2).
    known_delta : KnownDeltaResult or None
        With ``uncertainty=``: the known-Delta bound in the same norm.
    norm_bound : NormBound
        Certified bracket of ``||P11||_{inf->inf}``.
    lft : Interconnection
        The interconnection the report is about.
    result : BetaResult
        The search result behind the report.

    Examples
    --------
    >>> rep = certify_margin((0.9, 0.1), 0.15, delta=7.33)
    >>> rep.certified, round(rep.beta, 6), rep.delta_source
    (True, 0.052996, 'given')
    >>> print(str(rep).splitlines()[1])
      status                      : certified
    """

    status: str
    reason: str
    beta: float
    beta_upper: float
    delta: float
    delta_source: str
    norm: str
    d_scales: tuple[float, ...]
    binding_rows: tuple[str, ...]
    certificate: Certificate | None
    theorem1_beta: float
    known_delta: KnownDeltaResult | None
    method: str
    norm_bound: NormBound = field(repr=False)
    lft: Interconnection = field(repr=False)
    result: BetaResult = field(repr=False)

    @property
    def certified(self) -> bool:
        """Whether a ``beta`` was certified."""
        return self.status == CERTIFIED

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python (JSON-ready) representation."""
        nb = self.norm_bound
        return jsonable({
            "status": self.status,
            "reason": self.reason,
            "norm": self.norm,
            "beta": self.beta,
            "beta_upper": self.beta_upper,
            "beta_step": self.result.beta_step,
            "beta_infeasible": self.result.beta_infeasible,
            "delta": self.delta,
            "delta_source": self.delta_source,
            "d_scales": list(self.d_scales),
            "binding_rows": list(self.binding_rows),
            "theorem1_beta": self.theorem1_beta,
            "known_delta": None if self.known_delta is None else self.known_delta.to_dict(),
            "P11_norm": {"lower": nb.lower, "upper": nb.upper, "horizon": nb.horizon},
            "N_lower": nb.entrywise_lower,
            "N_upper": nb.entrywise_upper,
            "method": self.method,
            "certificate": None if self.certificate is None else self.certificate.to_dict(),
        })

    def __str__(self) -> str:
        # a certified value is printed rounded down, a bound on what is certifiable rounded up;
        # delta is both a bound on ||Delta|| and the radius of the guarantee: printed exactly
        def f(x: float, up: bool = False) -> str:
            if x is None or (isinstance(x, float) and math.isnan(x)):
                return "n/a"
            return directed(float(x), 6, up=up)

        nb = self.norm_bound
        l2 = self.norm == "l2"
        lines = [
            "robust_oco_cert margin report ("
            + ("induced l2 norm, Theorem 2 of Lai & Seiler, KYP LMI)" if l2 else
               "induced l-inf norm, Theorem 2 of Lai & Seiler)"),
            _wrap(f"  status                      : {self.status}"
                  + (f" -- {self.reason}" if self.reason else "")),
            f"  uncertainty bound delta     : {float(self.delta)!r}  ({self.delta_source}"
            + ("; H-inf norm)" if l2 else ")"),
        ]
        if l2:
            lines.append(f"  certified ||M_LTV||_2->2    : {f(self.beta)}")
            if self.certified:
                r = self.result
                verified = bool(self.certificate is not None and self.certificate.verify())
                lines += [
                    f"  per-step bound ||M_t||_2    : {f(r.beta_step)}  (= beta / sqrt(H); "
                    "impose with project_spectral_ball)",
                    f"  SDP infeasible from         : {f(r.beta_infeasible, up=True)}  (solver's "
                    "claim, "
                    "not certified: no proven bracket top in l2)",
                    f"  D-scales (d_Delta, d_M)     : {[round(x, 6) for x in self.d_scales]}",
                    f"  verified without solver     : {verified}",
                ]
        else:
            lines += [
                f"  ||P11|| (certified bracket) : [{directed(nb.lower, 9, up=False)}, "
                f"{directed(nb.upper, 9, up=True)}]  "
                f"(horizon {nb.horizon})",
                f"  certified beta (Theorem 2)  : {f(self.beta)}",
                f"  no certificate above        : {f(self.beta_upper, up=True)}  "
                + ("(Theorem 2 on the norms' lower bounds)" if self.certified
                   else "(nothing certified: see status)"),
                f"  Theorem 1 (unscaled) beta   : {f(self.theorem1_beta)}"
                + ("  (delta ||P11|| >= 1)" if math.isnan(self.theorem1_beta) else ""),
            ]
            if self.certified:
                d = self.d_scales
                lines.append(f"  D-scales (d1, d2)           : ({d[0]:.6g}, {d[-1]:.6g})   "
                             f"d2/d1 = {d[-1] / d[0]:.6g}")
                if self.binding_rows:
                    lines.append(f"  binding rows                : "
                                 f"{', '.join(self.binding_rows)}  "
                                 "(rows of P~11 at which the scaled test is tight)")
                if self.certificate is not None:
                    lines.append(f"  ||P~11|| at certified beta  : <= "
                                 f"{self.certificate.scaled_norm_upper:.12g}  "
                                 f"(margin {self.certificate.margin:.3g})")
        if self.known_delta is not None:
            kd = self.known_delta
            lines.append(f"  known-Delta beta            : {f(kd.beta)}  (bracket top "
                         f"{f(kd.beta_upper, up=True)}; exact for LTV operators of that gain)")
        if l2:
            lines.append("  units: l2 bounds are on ||M_LTV||_2->2; the l-inf report bounds the "
                         "row sums ||M_t||_inf->inf (they coincide when nu = nx*H = 1).")
        elif self.certified:
            lines.append("  meaning: OCO gains with sup_t ||M_t||_inf->inf <= certified beta keep "
                         "the loop\n           l-inf stable for every LTI Delta with "
                         "||Delta|| <= delta.")
        return "\n".join(lines)

    def _repr_pretty_(self, p: Any, cycle: bool) -> None:
        p.text(str(self))

    def _repr_html_(self) -> str:
        def f(x: float, up: bool = False) -> str:
            return "n/a" if math.isnan(x) else directed(float(x), 6, up=up)

        rows = [("status", self.status + (f" ({self.reason})" if self.reason else "")),
                ("norm", self.norm), ("delta", f"{float(self.delta)!r} ({self.delta_source})"),
                ("certified beta", f(self.beta)),
                ("no certificate above", f(self.beta_upper, up=True)),
                ("D-scales", ", ".join(f(x) for x in self.d_scales))]
        if self.known_delta is not None:
            rows.append(("known-Delta beta", f(self.known_delta.beta)))
        return html_table("robust_oco_cert margin report", rows)

    def plot(self, ax: Any = None, *, norms: Sequence[str] | None = None, points: int = 40,
             l2_points: int = 8) -> Any:
        """Plot the margin curve: the largest certified ``beta`` for each ``delta``.

        One curve per norm of ``norms`` (l2 is slower: an SDP bisection per point; a point at
        which the SDP solver fails is left out), from a small ``delta > 0`` to the largest
        ``delta`` at which the uncertainty loop alone passes; the report's point and, with a
        known uncertainty, the known-Delta ``beta`` (drawn at the certified bound of the
        uncertainty's norm) are marked. ``delta`` and ``beta`` are in
        each curve's own norm (l-inf: ``||Delta||_{inf->inf}`` and the row sums of ``M_t``; l2:
        the H-infinity norm and ``||M_LTV||_{2->2}``).

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Where to draw; default a new figure.
        norms : sequence of {"linf", "l2"}, optional
            The curves to draw (default both, or l-inf only when ``P11`` has more states than
            the l2 certificate handles, :data:`robust_oco_cert.kyp.LMI_MAX_STATES`; the plot
            then says so).
        points, l2_points : int
            Number of ``delta`` values of the l-inf and l2 curves.

        Returns
        -------
        matplotlib.axes.Axes
        """
        import matplotlib.pyplot as plt

        too_big = self.lft.P11.nstates > LMI_MAX_STATES
        omitted = norms is None and too_big
        if norms is None:
            norms = ("linf",) if too_big else NORMS
        for n in norms:
            check_options(n, "norms", NORMS)
        if "l2" in norms and too_big:
            raise InputError(
                f"norms: the l2 curve solves a KYP LMI in the {self.lft.P11.nstates} states of "
                f"P11, at most {LMI_MAX_STATES} are handled; use norms=('linf',)"
            )
        points = check_count(points, "points", minimum=2, maximum=10_000)
        l2_points = check_count(l2_points, "l2_points", minimum=2, maximum=1_000)
        if ax is None:
            _, ax = plt.subplots(figsize=(6.4, 4.2))
        lft = self.lft
        P = lft.P11
        pq = P[np.arange(lft.nu), np.arange(lft.nu)]  # p <- q: the uncertainty loop alone
        colors = {"linf": "C0", "l2": "C1"}
        for n in norms:
            if n == "linf":
                reach = linf_induced_norm(pq).upper if pq.nstates else \
                    float(np.abs(pq.D).sum(axis=1).max())
                count, nb = points, self.norm_bound
            else:
                reach = hinf_norm(pq).upper if pq.nstates else float(np.linalg.norm(pq.D, 2))
                count, nb = l2_points, None
            dmax = 0.999 / reach if reach > 0 else max(2.0 * self.delta, 1.0)
            deltas = np.linspace(dmax / count, dmax, count)  # delta = 0 gives the cap BETA_CAP
            betas = []
            for dl in deltas:
                try:
                    r = max_beta(lft, float(dl), norm_bound=nb) if n == "linf" else \
                        max_beta(lft, float(dl), norm="l2", rtol=1e-3)
                except SolverError:  # a point the SDP solver could not do: left out
                    betas.append(math.nan)
                    continue
                betas.append(r.beta if r.certified else math.nan)
            if n == "linf":
                ax.plot(deltas, betas, color=colors[n], label="certified beta, l-inf (Theorem 2)")
            else:  # few points: markers only, a line between them would not be certified
                ax.plot(deltas, betas, "o", ms=4, color=colors[n],
                        label="certified beta, l2 (KYP LMI)")
        if self.certified and self.norm in norms:
            ax.plot([self.delta], [self.beta], "o", color=colors[self.norm],
                    label=f"this report ({self.norm}): beta = {directed(self.beta, 4, up=False)}")
        if self.known_delta is not None:
            kd = self.known_delta
            ax.plot([self.delta], [kd.beta], "*", ms=12, color=colors[kd.norm],
                    label=f"known Delta ({kd.norm}): beta = {directed(kd.beta, 4, up=False)}")
        ax.set_xlabel("delta (bound on ||Delta|| in the curve's norm)")
        ax.set_ylabel("largest certified beta")
        ax.set_yscale("log")
        ax.set_xlim(left=0.0)
        ax.grid(True, which="both", alpha=0.3)
        if omitted:
            ax.text(0.02, 0.02, f"l2 not drawn: P11 has {self.lft.P11.nstates} states "
                    f"(> {LMI_MAX_STATES})", transform=ax.transAxes, fontsize=8)
        ax.legend(fontsize=8)
        ax.set_title("Certified margin: beta versus delta")
        return ax


def certify_margin(
    plant: Any,
    K: Any,
    *,
    delta: float | None = None,
    uncertainty: Any = None,
    estimator: Estimator | None = None,
    norm: str = "linf",
    blocks: Sequence[int] | None = None,
    weight: Any = None,
    method: str | None = None,
    solver: str | None = None,
    rtol: float | None = None,
    strictness: float | None = None,
    H: int | None = None,
) -> MarginReport:
    """Certify how large the learned OCO gains may be: the one-call API.

    Parameters
    ----------
    plant : tuple (A, B), DiscreteSystem, python-control StateSpace or scipy dlti
        Nominal plant ``x+ = A x + B v`` (eq. nominal-plant) whose output is its state
        (:func:`~robust_oco_cert.systems.as_plant`).
    K : array_like or system-like
        Baseline: static gain (``u = -K x``) or discrete LTI ``K(z)``.
    delta : float, optional
        Bound on ``||Delta||`` in ``norm``. If omitted, ``uncertainty`` must be given and the
        certified upper bound of its norm is used.
    uncertainty : system-like, optional
        The true uncertainty ``Delta(z)`` (``G~ = G (I + Delta)``); adds the known-Delta
        certificate.
    estimator : Estimator, optional
        Default: the one-step reconstruction eq. (what).
    norm : {"linf", "l2"}
        ``"linf"``: the paper's induced l-inf version. ``"l2"``: the induced l2 version by a
        KYP LMI (``delta`` bounds the H-infinity norm of ``Delta``, ``beta`` bounds
        ``||M_LTV||_{2->2}``, i.e. ``||M_t||_2 <= beta/sqrt(H)``). The numbers differ because
        the norms of ``Delta`` and ``P11`` differ (for the paper's ``F - 1``: 7.33 in l-inf,
        5.30 in H-infinity).
    blocks, weight, method, solver, rtol, strictness, H
        As in :func:`~robust_oco_cert.search.max_beta`.

    Returns
    -------
    MarginReport
        ``beta``: the certified ``beta`` (``nan`` if none) with its verified ``certificate``;
        the bracket top ``beta_upper`` (``nan`` in l2, where none is proven), D-scales,
        binding rows, the Theorem 1 ``beta`` and, with ``uncertainty``, the
        :class:`~robust_oco_cert.search_results.KnownDeltaResult`. If the baseline does not
        stabilise the true plant, the report says "not certified" with that reason (and
        ``known_delta = None``).

    Examples
    --------
    >>> from robust_oco_cert import lai_seiler
    >>> ex = lai_seiler()
    >>> rep = certify_margin(ex.plant, ex.K, uncertainty=ex.Delta)
    >>> rep.status, round(rep.beta, 4), round(rep.known_delta.beta, 4)
    ('certified', 0.0534, 1.1789)
    """
    check_options(norm, "norm", NORMS)
    if norm == "linf" and H is not None:
        raise InputError(f"H={H!r} has no meaning with norm='linf' (the l-inf certificate bounds "
                         "||M_t||_{inf->inf}, which covers every FIR length); leave it out")
    if delta is None and uncertainty is None:
        raise InputError("give delta (a bound on ||Delta||) or uncertainty (the uncertainty "
                         "system Delta(z))")
    lft = build_lft(plant, K, estimator=estimator)
    known = None
    unstable_true_loop = ""
    delta_lower = None
    covered = False  # is the given uncertainty certainly in the class ||Delta|| <= delta?
    if uncertainty is not None:
        Dsys = as_system(uncertainty, "uncertainty")
        Dsys.check_stable("the uncertainty Delta")  # names it, not "system", when unstable
        # with a weight, delta bounds the weighted uncertainty Delta W^-1 (eq. what of the
        # weighted P11), not Delta itself
        Dw = Dsys if weight is None else _weighted_uncertainty(Dsys, weight, blocks, lft.nu,
                                                               norm)
        nd = _hinf_loosening(Dw) if norm == "l2" else linf_induced_norm(Dw)
        what = "||Delta||_inf (H-inf)" if norm == "l2" else "||Delta||"
        if weight is not None:
            what = "||Delta W^-1||_inf (H-inf)" if norm == "l2" else "||Delta W^-1||"
        if delta is None:
            delta, source = nd.upper, f"certified upper bound of {what}"
            delta_lower = nd.lower
        else:
            delta = check_nonnegative(delta, "delta")
            if delta < nd.lower:
                raise InputError(
                    f"delta = {delta!r} is below {what} >= {nd.lower:.9g}: the given "
                    "uncertainty violates the stated bound"
                )
            source = "given (checked against the uncertainty)"
        covered = delta >= nd.upper
        try:
            known = known_delta_beta(lft, Dsys, norm=norm, rtol=rtol if norm == "linf" else None,
                                     strictness=strictness if norm == "linf" else None)
        except UnstableSystemError as exc:
            unstable_true_loop = str(exc)
    else:
        delta = check_nonnegative(delta, "delta")
        source = "given"
    nb = linf_induced_norm(lft.P11, rtol=None if norm == "l2" else rtol)
    if norm == "linf" and blocks is None and weight is None:
        res = max_beta(lft, delta, method=method, solver=solver, rtol=rtol,
                       strictness=strictness, delta_lower=delta_lower, norm_bound=nb)
    else:
        res = max_beta(lft, delta, norm=norm, blocks=blocks, weight=weight, method=method,
                       solver=solver, rtol=rtol, strictness=strictness, H=H)
    p11 = nb.upper
    eps = DEFAULT_STRICTNESS if strictness is None else strictness
    t1 = math.nan if norm == "l2" or delta * p11 >= 1 else \
        ((1 - eps) / p11 if p11 > 0 else math.inf)
    reason = res.reason
    if unstable_true_loop:
        if norm == "l2" and res.certified and covered:
            raise NumericalError(
                f"the l2 search certified beta = {res.beta:.6g} for ||Delta||_inf <= "
                f"{delta:.9g}, which contains the given uncertainty, but {unstable_true_loop}; "
                "please report this"
            )
        # the given Delta is destabilising at beta = 0, so Theorem 2 cannot certify it either
        reason = (reason + "; " if reason else "") + unstable_true_loop
    return MarginReport(res.status, reason, res.beta, res.beta_upper, delta, source, norm,
                        res.d_scales, res.binding_rows, res.certificate, t1, known, res.method,
                        nb, lft, res)


def _wrap(line: str) -> str:
    """Wrap a long report line at 96 columns, continuing under the value column."""
    import textwrap

    return "\n".join(textwrap.wrap(line, 96, subsequent_indent=" " * 32,
                                    break_on_hyphens=False))


def _weighted_uncertainty(Delta: Any, weight: Any, blocks: Any, nu: int, norm: str) -> Any:
    """``Delta W^{-1}``: the uncertainty a weighted certificate bounds (``W`` biproper)."""
    from .structure import _block_sizes, _weight_system
    from .systems import series
    from .weights import _inverse

    W = _weight_system(weight, _block_sizes(blocks, nu), norm)
    assert W is not None
    if abs(np.linalg.det(W.D)) == 0.0:
        raise InputError("the weight must be biproper (an invertible feedthrough) so that "
                         "Delta W^-1 exists")
    return series(_inverse(W), Delta)


def _hinf_loosening(D: Any) -> Any:
    """``hinf_norm(D)``, with a looser bracket when the default cannot be certified.

    ``Delta W^{-1}`` has near pole-zero cancellations (all-pass with the minimum-phase weight),
    whose bounded-real certificate may only verify with a gap of a few 1e-3; a looser bracket
    is still a valid bound.
    """
    for rtol in (None, 2e-2):
        try:
            return hinf_norm(D) if rtol is None else hinf_norm(D, rtol=rtol)
        except NumericalError:
            continue
    return hinf_norm(D, rtol=5e-2)
