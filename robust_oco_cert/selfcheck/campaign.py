"""Run one campaign case, or a whole campaign on any executor."""

from __future__ import annotations

import dataclasses
import json
import math
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor
from typing import Any

import numpy as np

from .._validation import check_positive
from ..certificate import BlockMap, Certificate
from ..exceptions import (
    CertificateFormatError,
    HorizonError,
    InputError,
    NumericalError,
    SolverError,
)
from ..lft import Interconnection, build_lft, closed_loop_with_delta
from ..norms import linf_induced_norm
from ..rounding import UNIT_ROUNDOFF
from ..search import certify, known_delta_beta, max_beta, small_gain
from ..systems import DiscreteSystem
from .attacks import ADVERSARIES, DELTA_KINDS, a_priori_bounds, closed_loop_runs, random_delta
from .cases import Case, generate_case
from .results import (
    ALL_CATEGORIES,
    CATEGORIES,
    CMP_RTOL,
    COUNTERS,
    METHOD_RTOL,
    CampaignOptions,
    CampaignReport,
    CaseResult,
    CaseSpec,
    case_spec,
)
from .truth import (
    TruthBracket,
    ball_vertices,
    brute_force_rate,
    definition_step,
    scaled_norm,
    structured_truth_bracket,
    theorem2_beta,
    truth_bracket,
)

#: Largest ``beta u T`` at which a closed-loop run still simulates the certified loop: the
#: simulator's rounding (``u`` per step, of the estimate ``w_hat`` among others) reaches the
#: gains multiplied by ``beta``, so for larger ``beta`` a double-precision run is a different
#: loop from the one certified (a certified beta that large arises where the loop does not
#: depend on the gains, e.g. ``delta = 0`` with the one-step estimator: the cap).
FLOAT_SIMULATION_LIMIT = 1e-6

#: Margin above 1 of ``ρ(Π)^{1/k}`` that counts as a diverging product (rounding of products of
#: at most 12 small matrices and of one eigenvalue computation).
JSR_MARGIN = 1e-10

# --------------------------------------------------------------------------------------------
# one case
# --------------------------------------------------------------------------------------------


class _Tally:
    """Mutable counters while a case runs (frozen into a :class:`CaseResult`)."""

    def __init__(self) -> None:
        self.counts = dict.fromkeys(COUNTERS, 0)
        self.findings: list[str] = []
        self.worst = 0.0

    def bad(self, counter: str, message: str) -> None:
        self.counts[counter] += 1
        self.findings.append(message)


def _choose_delta(rng: np.random.Generator, N_up: np.ndarray, nu: int, eps: float) -> float:
    a1 = N_up[:nu, :nu].sum(axis=1)
    dmax = (1.0 - eps) / float(a1.max()) if float(a1.max()) > 0 else 2.0
    u = rng.random()
    if u < 0.1:
        return 0.0
    if u < 0.2:
        return dmax * rng.uniform(1.01, 2.0)  # nothing certifiable
    return dmax * rng.uniform(0.02, 0.98)


def _beta_bad(N_lo: np.ndarray, nu: int, delta: float) -> float | None:
    """Return a ``beta`` for which even the lower truth bound gives ``inf_s ||P~11|| > 1.01``.

    ``None`` when every ``beta`` passes (the gains do not enter the loop through ``P11``).
    """
    top = theorem2_beta(N_lo, nu, delta, -0.01)  # largest beta with inf_s ||P~11|| <= 1.01
    if math.isnan(top):
        return 1.0
    if top == math.inf:
        return None
    return max(2.0 * top, np.finfo(float).tiny)


def _check_certificate_truth(
    tally: _Tally, cert: Certificate, truth: TruthBracket, nu: int, label: str
) -> None:
    if not cert.certified:
        return
    s = cert.d_scales[0] / cert.d_scales[1]
    if not (0.0 < s < math.inf and cert.beta >= 0 and cert.delta >= 0):
        tally.bad("certificate_violations",
                  f"{label} certificate claims Theorem 2 with scale s={s!r}, beta={cert.beta!r}, "
                  f"delta={cert.delta!r}")
        return
    with np.errstate(invalid="ignore", over="ignore"):
        lo = scaled_norm(truth.lo, nu, cert.delta, cert.beta, s)
        hi = scaled_norm(truth.hi, nu, cert.delta, cert.beta, s)
    if not lo < 1.0 + 1e-15:  # NaN included
        tally.bad("certificate_violations",
                  f"{label} certificate is false: the true N gives ||P~11|| >= {lo:.15g} at "
                  f"beta={cert.beta!r}, s={s!r}")
    elif hi >= 1.0:
        tally.counts["oracle_undecided"] += 1


def _tamper(tally: _Tally, cert: Certificate, beta_bad: float) -> None:
    """Forge certificates that claim a ``beta`` no certificate of this form can reach."""
    forged = dataclasses.replace(cert, beta=beta_bad)
    tally.counts["tampers"] += 1
    if forged.verify(recompute_norms=False):
        tally.bad("tamper_accepted", f"verify accepted beta={beta_bad!r} on the stored N")
    s = cert.d_scales[0] / cert.d_scales[1]
    g = scaled_norm(cert.N_upper, cert.nu, cert.delta, beta_bad, s)
    sneaky = dataclasses.replace(cert, beta=beta_bad, N_upper=cert.N_upper * (0.5 / g),
                                 scaled_norm_upper=0.5)
    tally.counts["tampers"] += 1
    if sneaky.verify():
        tally.bad("tamper_accepted",
                  f"verify accepted beta={beta_bad!r} with N_upper scaled by {0.5 / g:.3g}")
    # the same forgery as a file with a recomputed digest
    body = sneaky.to_dict()
    from .._json import content_digest  # integrity, not authenticity: forge it

    body["sha256"] = content_digest(body)
    tally.counts["tampers"] += 1
    try:
        if Certificate.from_json(json.dumps(body)).verify():
            tally.bad("tamper_accepted", "verify accepted a forged JSON certificate")
    except CertificateFormatError as exc:  # pragma: no cover - a digest we made must match
        tally.bad("tamper_accepted", f"forged JSON did not even parse: {exc}")
    # a block map that hides the first u_oco column and w_hat row in a block of bound zero
    n_out = cert.N_upper.shape[0]
    nu = cert.nu
    hidden = BlockMap(np.r_[np.zeros(nu, int), 1, np.full(n_out - nu - 1, 2)],
                      np.r_[np.zeros(nu, int), 1, np.full(nu - 1, 2)],
                      np.array([cert.delta, 0.0]))
    moved = dataclasses.replace(cert, beta=beta_bad, blocks=hidden,
                                d_scales=(cert.d_scales[0], 1e9, cert.d_scales[1]))
    tally.counts["tampers"] += 1
    if moved.verify(recompute_norms=False):
        tally.bad("tamper_accepted", "verify accepted a block map that hides an M channel")
    # altered text without a new digest must not parse
    text = cert.to_json()
    altered = json.loads(text)
    altered["beta"] = beta_bad
    tally.counts["tampers"] += 1
    try:
        Certificate.from_json(json.dumps(altered))
        tally.bad("tamper_accepted", "from_json accepted a certificate with a stale digest")
    except CertificateFormatError:
        pass


def _closed_loop(
    tally: _Tally, case: Case, lft: Interconnection, nb_norm: Any, cert: Certificate,
    delta: float, opts: CampaignOptions, rng: np.random.Generator,
) -> None:
    nu = lft.nu
    N12 = linf_induced_norm(lft.P12, rtol=1e-3, max_horizon=opts.max_horizon).entrywise_upper
    H = int(rng.integers(1, 4))
    levels = [(cert.beta, cert)]
    b2 = 0.9 * cert.beta
    c2 = certify(lft, delta, b2, norm_bound=nb_norm)
    if c2.certified:
        levels.append((b2, c2))
    T = opts.T * (10 if case.description.startswith("lightly damped") else 1)
    for beta, _ in levels:
        if beta * UNIT_ROUNDOFF * T > FLOAT_SIMULATION_LIMIT:
            tally.findings.append(
                f"closed loop not run at beta={beta!r}: beta u T = {beta * UNIT_ROUNDOFF * T:.2g}"
                f" > {FLOAT_SIMULATION_LIMIT:g}, beyond what a double-precision run resolves")
    levels = [(b, c) for b, c in levels if b * UNIT_ROUNDOFF * T <= FLOAT_SIMULATION_LIMIT]
    known_delta: DiscreteSystem | None = None
    for beta, c in levels:
        deltas, advs = [], []
        for kind in DELTA_KINDS:
            for adv in ADVERSARIES:
                deltas.append(random_delta(rng, kind, nu, delta) if delta > 0 else
                              DiscreteSystem(np.zeros((0, 0)), np.zeros((0, nu)),
                                             np.zeros((nu, 0)), np.zeros((nu, nu))))
                advs.append(adv)
        if known_delta is None and delta > 0:
            known_delta = deltas[len(ADVERSARIES) * DELTA_KINDS.index("iir")]
        out = closed_loop_runs(case.A, case.B, case.Ksys, case.estimator,
                               betas=np.full(len(advs), beta), deltas=deltas, adversaries=advs,
                               H=H, T=T, rng=rng)
        bp, bw = a_priori_bounds(c, N12, nu)
        dmax = np.maximum(out["peak_d"], 1e-300)
        ratio = np.maximum(out["peak_p"] / (bp * dmax), out["peak_w"] / (bw * dmax))
        tally.counts["cl_runs"] += len(advs)
        finite = np.isfinite(ratio)
        if finite.any():
            tally.worst = max(tally.worst, float(ratio[finite].max()))
        for r in np.flatnonzero(~(ratio <= 1.0)):
            tally.bad("divergences",
                      f"closed loop diverged at beta={beta!r} (Delta {DELTA_KINDS[r // 4]}, "
                      f"gains {advs[r]}, H={H}): peak/bound = {ratio[r]:.3g}")
    if known_delta is not None:
        _known_delta(tally, case, lft, cert, known_delta, H, T, opts, rng)


def _known_delta(
    tally: _Tally, case: Case, lft: Interconnection, cert: Certificate, Delta: DiscreteSystem,
    H: int, T: int, opts: CampaignOptions, rng: np.random.Generator,
) -> None:
    """Known-Delta certificate for one admissible ``Delta``: true, consistent, and it holds.

    ``beta_known = (1 - eps) / ||T||`` with ``T = T_{w_hat <- u_oco}`` of the loop with the
    true plant. The robust certificate covers every causal operator of gain ``<= beta`` for
    this ``Delta``, and above ``1 / ||T||`` some LTV operator destabilises the loop
    (Khammash-Pearson), so the robust ``beta`` may not exceed the top of the known-Delta
    bracket. A priori bound: ``||w_hat|| <= ||T_{w_hat <- d}|| ||d|| / (1 - beta ||T||)``.
    """
    loop = closed_loop_with_delta(lft, Delta)
    try:
        kd = known_delta_beta(lft, Delta, rtol=1e-6)
    except NumericalError:  # declined (e.g. a lightly damped true loop): nothing claimed
        return
    tb = truth_bracket(loop.T, rel_tail=1e-9, max_horizon=opts.oracle_max_horizon)
    if tb.decided:
        t_lo = float(tb.lo.sum(axis=1).max())
        if math.isfinite(kd.beta) and kd.beta * t_lo >= 1.0:
            tally.bad("certificate_violations",
                      f"known-Delta beta={kd.beta!r} but the true ||T|| >= {t_lo!r}")
    if cert.beta > kd.beta_upper * (1 + 1e-9):
        tally.bad("certificate_violations",
                  f"robust beta={cert.beta!r} exceeds the known-Delta bracket top "
                  f"{kd.beta_upper!r} for an admissible Delta (Khammash-Pearson)")
    if not (0 < kd.beta < math.inf):
        return
    Td = linf_induced_norm(loop.block("w_hat", "d"), rtol=1e-3,
                           max_horizon=opts.max_horizon).upper
    bound = Td / (1.0 - kd.beta * kd.norm_bound.upper) * (1 + 1e-9)
    advs = list(ADVERSARIES)
    out = closed_loop_runs(case.A, case.B, case.Ksys, case.estimator,
                           betas=np.full(len(advs), kd.beta), deltas=[Delta] * len(advs),
                           adversaries=advs, H=H, T=T, rng=rng)
    ratio = out["peak_w"] / (bound * np.maximum(out["peak_d"], 1e-300))
    tally.counts["cl_runs"] += len(advs)
    finite = np.isfinite(ratio)
    if finite.any():
        tally.worst = max(tally.worst, float(ratio[finite].max()))
    for r in np.flatnonzero(~(ratio <= 1.0)):
        tally.bad("divergences", f"known-Delta loop diverged at beta={kd.beta!r} (gains "
                                 f"{advs[r]}, H={H}): peak/bound = {ratio[r]:.3g}")


def _exact_boundary(tally: _Tally, case: Case) -> tuple[float, float]:
    """Check the exact boundary of a ``jsr`` case against an independent brute-force search.

    :func:`~robust_oco_cert.boundary.stability_boundary` claims stability for every gain
    sequence with ``‖M_t‖_{∞→∞} ≤ β`` (certified end) and instability at ``β_upper`` (a periodic
    witness). The truth builds the loop from its definitions (:func:`definition_step`) and
    enumerates every vertex product up to period 12 (:func:`brute_force_rate`): at the
    certified ``β`` (and at half of it) no product may have ``ρ(Π) > 1``; the witness's own
    gains, in the independent loop, must have ``ρ(Π) > 1`` at ``β_upper``; ``verify()`` must
    accept the bracket and reject it with ``β`` raised above the witness.
    """
    from ..boundary import stability_boundary  # the code under test

    A, B, K, E, D, H = case.A, case.B, case.K, case.estimator, case.uncertainty, case.H
    assert E is not None and D is not None
    b = stability_boundary((A, B), K, D, H=H, estimator=E, n_constant=0, T=10)
    nu, nw = B.shape[1], A.shape[0] * H
    if not b.verify():
        tally.bad("verify_failures", f"verify() rejects its own bracket [{b.beta!r}, "
                                     f"{b.beta_upper!r}] [{case.description}]")
    for beta in (b.beta, 0.5 * b.beta):
        mats = [definition_step(A, B, K, E, D, H, M) for M in ball_vertices(nu, nw, beta)]
        rate, seq = brute_force_rate(mats)
        tally.worst = max(tally.worst, rate)
        if rate > 1.0 + JSR_MARGIN:
            tally.bad("certificate_violations",
                      f"beta={beta!r} <= certified {b.beta!r}, but the vertex product {seq} "
                      f"has rho^(1/k) = {rate!r} > 1 [{case.description}]")
    if math.isfinite(b.beta_upper):
        P = np.eye(A.shape[0] + E.Ae.shape[0] + D.A.shape[0] + A.shape[0] * (H - 1))
        for M in b.witness_gains:
            P = definition_step(A, B, K, E, D, H, M) @ P
        rho = float(np.abs(np.linalg.eigvals(P)).max()) ** (1.0 / b.witness_period)
        if not rho > 1.0:
            tally.bad("certificate_violations",
                      f"witness at beta_upper={b.beta_upper!r} has rho^(1/p) = {rho!r} <= 1 in "
                      f"the loop written from the definitions [{case.description}]")
        if not b.beta <= b.beta_upper:
            tally.bad("certificate_violations", f"certified {b.beta!r} above the witness "
                                                f"{b.beta_upper!r}")
        tally.counts["tampers"] += 1
        if dataclasses.replace(b, beta=1.01 * b.beta_upper).verify():
            tally.bad("tamper_accepted", f"verify() accepted beta = 1.01 beta_upper = "
                                         f"{1.01 * b.beta_upper!r} above its own witness")
    return b.beta, b.beta_upper


def run_case(spec: CaseSpec, options: CampaignOptions | None = None) -> CaseResult:
    """Generate the case of ``spec`` and run every check of the module docstring on it.

    Never raises: a clean :class:`~robust_oco_cert.HorizonError` or
    :class:`~robust_oco_cert.exceptions.NumericalError` from the norm computation gives
    ``outcome="declined"``; any other exception gives ``outcome="error"`` with the traceback's
    last line in ``detail``.
    """
    opts = CampaignOptions() if options is None else options
    t0 = time.perf_counter()
    tally = _Tally()
    delta = beta = beta_upper = math.nan
    status = ""
    try:
        case = generate_case(spec)
        if spec.category == "jsr":
            try:
                beta, beta_upper = _exact_boundary(tally, case)
            except NumericalError as exc:
                return CaseResult(spec, "declined", f"NumericalError: {exc} [{case.description}]",
                                  seconds=time.perf_counter() - t0)
            return CaseResult(spec, "checked", "", beta=beta, beta_upper=beta_upper,
                              status="certified", seconds=time.perf_counter() - t0,
                              findings=tuple(tally.findings), worst_bound_ratio=tally.worst,
                              **tally.counts)
        rng = np.random.default_rng([spec.seed, 1])
        lft = build_lft((case.A, case.B), case.K, estimator=case.estimator)
        field = spec.category == "field"
        rtol = opts.rtol_for(spec.category)
        try:
            nb = (linf_induced_norm(lft.P11) if field else
                  linf_induced_norm(lft.P11, rtol=rtol, max_horizon=opts.max_horizon))
        except NumericalError as exc:  # HorizonError included
            kind = "HorizonError" if isinstance(exc, HorizonError) else "NumericalError"
            return CaseResult(spec, "declined", f"{kind}: {exc} [{case.description}]",
                              seconds=time.perf_counter() - t0)
        nu = lft.nu
        # 1. norm bounds against the independent truth
        if field:
            truth = structured_truth_bracket(lft, rel_tail=1e-3 * rtol,
                                             max_work=opts.field_oracle_work)
        else:
            truth = truth_bracket(lft.P11, rel_tail=1e-3 * rtol,
                                  max_horizon=opts.oracle_max_horizon)
        tally.counts["norm_entries"] += nb.entrywise_upper.size
        if not truth.decided:
            tally.counts["oracle_undecided"] += 1
        else:
            low = nb.entrywise_upper < truth.lo * (1 - CMP_RTOL)
            high = nb.entrywise_lower > truth.hi * (1 + CMP_RTOL)
            for i, j in zip(*np.nonzero(low | high), strict=True):
                tally.bad("norm_violations",
                          f"N[{i},{j}] certified in [{nb.entrywise_lower[i, j]!r}, "
                          f"{nb.entrywise_upper[i, j]!r}] but the truth is in "
                          f"[{truth.lo[i, j]!r}, {truth.hi[i, j]!r}] [{case.description}]")
        if not nb.lower <= nb.upper:
            tally.bad("norm_violations", f"lower {nb.lower!r} > upper {nb.upper!r}")
        if truth.decided and spec.index % 3 == 0 and not field:  # per-row tails, on a third
            try:
                pr = linf_induced_norm(lft.P11, rtol=rtol, max_horizon=opts.max_horizon,
                                       tail="per_row")
            except NumericalError:
                pr = None
            if pr is not None:
                tally.counts["norm_entries"] += pr.entrywise_upper.size
                bad_pr = ((pr.entrywise_upper < truth.lo * (1 - CMP_RTOL))
                          | (pr.entrywise_lower > truth.hi * (1 + CMP_RTOL)))
                for i, j in zip(*np.nonzero(bad_pr), strict=True):
                    tally.bad("norm_violations",
                              f"per-row tail: N[{i},{j}] certified in "
                              f"[{pr.entrywise_lower[i, j]!r}, {pr.entrywise_upper[i, j]!r}] but "
                              f"the truth is in [{truth.lo[i, j]!r}, {truth.hi[i, j]!r}]")
        # 2. three methods
        eps = opts.strictness
        delta = _choose_delta(rng, nb.entrywise_upper, nu, eps)
        res = {m: max_beta(lft, delta, method=m, norm_bound=nb, strictness=eps)
               for m in ("perron", "bisection")}
        try:
            res["lp"] = max_beta(lft, delta, method="lp", norm_bound=nb, strictness=eps,
                                 solver=opts.lp_solver)
        except SolverError as exc:
            tally.counts["lp_failures"] += 1
            tally.findings.append(f"LP solver failure (not a violation): {exc}")
        ref = res["perron"]
        beta, beta_upper, status = ref.beta, ref.beta_upper, ref.status
        extra: list[tuple[str, Certificate]] = []
        for m, r in res.items():
            if r.status != ref.status:
                tally.bad("method_disagreements",
                          f"{m} says {r.status!r} ({r.reason}), perron says {ref.status!r}")
            elif r.status == "certified":
                if not math.isclose(r.beta, ref.beta, rel_tol=METHOD_RTOL, abs_tol=0.0) and not (
                        math.isinf(r.beta) and math.isinf(ref.beta)):
                    tally.bad("method_disagreements",
                              f"{m} beta={r.beta!r} vs perron {ref.beta!r} "
                              f"(rel {abs(r.beta / ref.beta - 1):.2g})")
        # fixed beta: certify() below the certified beta passes for every method (with the
        # GP for the lp method), above the top of the bracket it must not
        if ref.status == "certified" and math.isfinite(ref.beta):
            b_in = ref.beta * float(rng.uniform(0.1, 1.0))
            for m in ("perron", "bisection", "lp"):
                try:
                    c = certify(lft, delta, b_in, method=m, norm_bound=nb,
                                solver=opts.lp_solver if m == "lp" else None)
                except SolverError as exc:
                    tally.counts["lp_failures"] += 1
                    tally.findings.append(f"GP solver failure (not a violation): {exc}")
                    continue
                if not c.certified:
                    tally.bad("method_disagreements",
                              f"certify({m}) rejects beta={b_in!r} below the certified "
                              f"{ref.beta!r}: {c.reason}")
                elif not c.verify(recompute_norms=False):
                    tally.bad("verify_failures", f"certify({m}) returned an unverifiable "
                                                 f"certificate at beta={b_in!r}")
                extra.append((f"certify({m})", c))
            if math.isfinite(ref.beta_upper):
                c = certify(lft, delta, ref.beta_upper * 1.01, norm_bound=nb)
                if c.certified:
                    extra.append(("certify above the bracket", c))
        # Theorem 1 just below its limit
        if delta * nb.upper < 0.99:
            b1 = 0.99 / nb.upper if nb.upper > 0 else 1.0
            c1 = small_gain(lft, delta, b1, norm_bound=nb)
            if not c1.certified:
                tally.bad("method_disagreements",
                          f"small_gain rejects beta={b1!r} < 1/||P11||: {c1.reason}")
            elif truth.decided:
                true_lo = float(truth.lo.sum(axis=1).max())
                if true_lo * max(delta, b1) >= 1.0 + 1e-15:
                    tally.bad("certificate_violations",
                              f"Theorem 1 certificate false: ||P11|| >= {true_lo!r}")
        # 3. truth of the answers
        if truth.decided:
            b_true_hi = theorem2_beta(truth.lo, nu, delta, eps)  # >= beta*(true N)
            b_true_lo = theorem2_beta(truth.hi, nu, delta, eps)  # <= beta*(true N)
            for m, r in res.items():
                if r.status == "certified":
                    if not math.isnan(b_true_hi) and r.beta > b_true_hi * (1 + CMP_RTOL):
                        tally.bad("certificate_violations",
                                  f"{m}: certified beta={r.beta!r} exceeds Theorem 2's beta for "
                                  f"the true N (<= {b_true_hi!r})")
                    elif math.isnan(b_true_hi):
                        tally.bad("certificate_violations",
                                  f"{m}: certified beta={r.beta!r} though the true N admits none")
                    if r.certificate is not None and math.isfinite(r.beta):
                        _check_certificate_truth(tally, r.certificate, truth, nu, m)
            for label, c in extra:
                _check_certificate_truth(tally, c, truth, nu, label)
            top = ref.beta_upper
            if not math.isnan(b_true_lo) and not (top >= b_true_lo * (1 - CMP_RTOL)):
                tally.bad("certificate_violations",
                          f"top of bracket beta_upper={top!r} below Theorem 2's beta for the "
                          f"true N (>= {b_true_lo!r})")
        # 4. verify and tampering
        cert = ref.certificate
        if ref.status == "certified" and cert is not None:
            for label, c in (("genuine", cert),
                             ("JSON round trip", Certificate.from_json(cert.to_json()))):
                if not c.verify():
                    tally.bad("verify_failures", f"verify rejected the {label} certificate: "
                                                 f"{c.verify().reason}")
            if truth.decided:
                bad = _beta_bad(truth.lo, nu, delta)
                if bad is not None:
                    _tamper(tally, cert, bad)
        # 5. closed loop
        if (opts.closed_loop and not field and ref.status == "certified" and cert is not None
                and 0 < ref.beta < math.inf):
            _closed_loop(tally, case, lft, nb, cert, delta, opts, rng)
    except Exception as exc:  # noqa: BLE001 - every unexpected exception is a finding
        tb = traceback.format_exception(type(exc), exc, exc.__traceback__)
        where = "".join(tb[-3:]).strip().replace("\n", " | ")
        tally.findings.append(f"unexpected {type(exc).__name__}: {exc} at {where}")
        return CaseResult(spec, "error", f"{type(exc).__name__}: {exc}", delta=delta, beta=beta,
                          beta_upper=beta_upper, status=status, seconds=time.perf_counter() - t0,
                          findings=tuple(tally.findings), **tally.counts,
                          worst_bound_ratio=tally.worst)
    return CaseResult(spec, "checked", "", delta=delta, beta=beta, beta_upper=beta_upper,
                      status=status,
                      seconds=time.perf_counter() - t0, findings=tuple(tally.findings),
                      worst_bound_ratio=tally.worst, **tally.counts)


# --------------------------------------------------------------------------------------------
# the campaign
# --------------------------------------------------------------------------------------------


def _case_counts(cases: int | Mapping[str, int], categories: Sequence[str]) -> dict[str, int]:
    if isinstance(cases, Mapping):
        counts = {str(k): int(v) for k, v in cases.items()}
    else:
        if isinstance(cases, bool) or not isinstance(cases, int | np.integer):
            raise InputError(f"cases must be an int or a mapping category -> int; found {cases!r}")
        counts = dict.fromkeys(categories, int(cases))
    for cat, k in counts.items():
        if cat not in ALL_CATEGORIES:
            raise InputError(f"unknown category {cat!r}; expected one of {ALL_CATEGORIES}")
        if k < 0:
            raise InputError(f"number of cases for {cat!r} must be >= 0; found {k}")
    return counts


def run_campaign(
    cases: int | Mapping[str, int],
    *,
    categories: Sequence[str] = CATEGORIES,
    seed: int = 0,
    options: CampaignOptions | None = None,
    executor: Executor | None = None,
    progress: Callable[[CaseResult], None] | None = None,
) -> CampaignReport:
    """Run ``cases`` random cases per category (or a mapping category -> count).

    Parameters
    ----------
    cases : int or mapping
        Cases per category, or ``{category: count}``.
    categories : sequence of str
        Used when ``cases`` is an int (default every category of :data:`CATEGORIES`; the
        costly ``"field"`` category of :data:`ALL_CATEGORIES` only when named).
    seed : int
        Base seed; case ``i`` of category ``c`` is seeded from ``(seed, c, i)`` only.
    options : CampaignOptions, optional
        Tolerances, horizons, closed loop on/off.
    executor : concurrent.futures.Executor, optional
        Runs :func:`run_case` through ``executor.submit`` (e.g. a ``ProcessPoolExecutor`` or a
        Dask ``Client.get_executor()``); default serial, in this process.
    progress : callable, optional
        Called with each :class:`CaseResult` as it is collected (in case order).

    Returns
    -------
    CampaignReport
    """
    opts = CampaignOptions() if options is None else options
    check_positive(opts.rtol, "options.rtol")
    counts = _case_counts(cases, categories)
    specs = [case_spec(cat, i, seed) for cat, k in counts.items() for i in range(k)]
    t0 = time.perf_counter()
    results: list[CaseResult] = []
    if executor is None:
        for s in specs:
            results.append(run_case(s, opts))
            if progress is not None:
                progress(results[-1])
        name = "serial"
    else:
        if not isinstance(executor, Executor):
            raise InputError(
                f"executor must be a concurrent.futures.Executor; found {type(executor).__name__}"
            )
        futures = [executor.submit(run_case, s, opts) for s in specs]
        for f in futures:
            results.append(f.result())
            if progress is not None:
                progress(results[-1])
        name = type(executor).__name__
    return CampaignReport(tuple(results), opts, int(seed), time.perf_counter() - t0, name)
