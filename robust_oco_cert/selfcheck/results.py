"""Options, case specifications and results of the soundness campaign."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..dscales import DEFAULT_STRICTNESS
from ..exceptions import (
    CertificateFormatError,
    InputError,
)

#: Categories of random interconnections (``"jsr"``: small loops with a known ``Delta(z)`` for
#: the exact stability boundary).
CATEGORIES: tuple[str, ...] = (
    "siso",
    "mimo",
    "lightly_damped",
    "non_normal",
    "badly_scaled",
    "lti_baseline",
    "custom_estimator",
    "jsr",
)
#: Position of each category in the seed of its cases (categories are appended here, so the
#: cases of the older ones keep their seeds).
_SEED_ORDER: tuple[str, ...] = ("siso", "mimo", "lightly_damped", "non_normal", "badly_scaled",
                                "lti_baseline", "custom_estimator", "field", "jsr")
#: Every category: :data:`CATEGORIES` and ``"field"`` (flexible structures of 50-400 states
#: from :func:`~robust_oco_cert.examples.flexible_structure`; minutes per case, so only on
#: request).
ALL_CATEGORIES: tuple[str, ...] = (*CATEGORIES, "field")

#: Relative gap the norm bounds aim at by default; the truth of ``field`` is 1000x tighter.
FIELD_RTOL = 1e-9

#: Relative agreement required between the perron, bisection and lp answers for ``beta``.
METHOD_RTOL = 1e-8


#: Relative slack of the comparisons with the truth bracket (double rounding of the checks).
CMP_RTOL = 1e-12


# --------------------------------------------------------------------------------------------
# options, specs and results
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CampaignOptions:
    """Knobs of a campaign (frozen, picklable: it travels to the workers).

    Attributes
    ----------
    rtol : float
        ``rtol`` of the norm bounds for every category but ``lightly_damped``.
    rtol_lightly_damped : float
        ``rtol`` for ``lightly_damped`` (the horizon grows like ``log(rtol) / log(rho)``).
    max_horizon : int
        ``max_horizon`` passed to :func:`~robust_oco_cert.linf_induced_norm`.
    oracle_max_horizon : int
        Longest horizon of :func:`truth_bracket` before the case is "undecided".
    lp_solver : str or None
        cvxpy solver of the ``lp`` method (``None``: the package default, Clarabel).
    closed_loop : bool
        Run the closed-loop validation (never for ``field``: its a priori bounds need norms
        of the 800-state blocks of a 400-state plant).
    T : int
        Closed-loop horizon (steps).
    strictness : float
        ``strictness`` of ``max_beta``.
    field_oracle_work : float
        Budget of :func:`structured_truth_bracket` for a ``field`` case, in extended-precision
        multiply-adds (``horizon * n^2 * m``; 1.6e9 took 107 s on a loaded two-core machine
        for 50 states): a case whose truth needs more is counted ``undecided``. The norm
        bounds under test are computed at their *default* settings for ``field`` (what a user
        gets), not with ``rtol``.
    """

    rtol: float = 1e-8
    rtol_lightly_damped: float = 1e-6
    max_horizon: int = 2**20
    oracle_max_horizon: int = 2**22
    lp_solver: str | None = None
    closed_loop: bool = True
    T: int = 300
    strictness: float = DEFAULT_STRICTNESS
    field_oracle_work: float = 2e9

    def rtol_for(self, category: str) -> float:
        """Norm ``rtol`` used for ``category`` (for ``field``: the default aim of the bounds)."""
        if category == "field":
            return FIELD_RTOL
        return self.rtol_lightly_damped if category == "lightly_damped" else self.rtol


@dataclass(frozen=True)
class CaseSpec:
    """One case: category, index within it and the seed it is generated from."""

    category: str
    index: int
    seed: int


def case_spec(category: str, index: int, seed: int) -> CaseSpec:
    """Spec of case ``index`` of ``category`` in the campaign with base ``seed``."""
    if category not in ALL_CATEGORIES:
        raise InputError(f"unknown category {category!r}; expected one of {ALL_CATEGORIES}")
    cat = _SEED_ORDER.index(category)
    state = np.random.SeedSequence([int(seed), cat, int(index)]).generate_state(1)[0]
    return CaseSpec(category, int(index), int(state))


#: Counters of a :class:`CaseResult` (summed per category by :class:`CampaignReport`).
COUNTERS = (
    "norm_entries",
    "norm_violations",
    "oracle_undecided",
    "method_disagreements",
    "lp_failures",
    "certificate_violations",
    "verify_failures",
    "tampers",
    "tamper_accepted",
    "cl_runs",
    "divergences",
)


@dataclass(frozen=True)
class CaseResult:
    """Outcome of :func:`run_case` for one :class:`CaseSpec`.

    ``outcome`` is ``"checked"``, ``"declined"`` (clean ``HorizonError``/``NumericalError``) or
    ``"error"`` (any other exception: a finding). ``findings`` describes every violation.
    """

    spec: CaseSpec
    outcome: str
    detail: str = ""
    delta: float = math.nan
    beta: float = math.nan
    beta_upper: float = math.nan
    status: str = ""
    norm_entries: int = 0
    norm_violations: int = 0
    oracle_undecided: int = 0
    method_disagreements: int = 0
    lp_failures: int = 0
    certificate_violations: int = 0
    verify_failures: int = 0
    tampers: int = 0
    tamper_accepted: int = 0
    cl_runs: int = 0
    divergences: int = 0
    worst_bound_ratio: float = 0.0
    seconds: float = 0.0
    findings: tuple[str, ...] = ()

    @property
    def violations(self) -> int:
        """Number of soundness violations (the campaign's goal is 0)."""
        return (self.norm_violations + self.certificate_violations + self.verify_failures
                + self.tamper_accepted + self.divergences + (self.outcome == "error"))

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python representation (JSON-ready)."""
        out = dataclasses.asdict(self)
        out["spec"] = dataclasses.asdict(self.spec)
        out["findings"] = list(self.findings)
        for key in ("delta", "beta", "beta_upper", "worst_bound_ratio"):
            v = out[key]
            out[key] = None if math.isnan(v) else ("inf" if math.isinf(v) else v)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CaseResult:
        """Inverse of :meth:`to_dict` (e.g. to re-plot a campaign saved as JSON)."""
        try:
            fields = dict(data)
            fields["spec"] = CaseSpec(**fields["spec"])
            fields["findings"] = tuple(fields.get("findings", ()))
            for key in ("delta", "beta", "beta_upper", "worst_bound_ratio"):
                v = fields.get(key)
                fields[key] = math.nan if v is None else float(v)
            return cls(**fields)
        except (KeyError, TypeError, ValueError) as exc:
            raise CertificateFormatError(f"not a campaign case result: {exc}") from exc


@dataclass(frozen=True, eq=False)
class CampaignReport:
    """All :class:`CaseResult` of a campaign, with per-category totals and a table."""

    results: tuple[CaseResult, ...]
    options: CampaignOptions
    seed: int
    wall_seconds: float
    executor: str = "serial"

    def summary(self) -> dict[str, dict[str, Any]]:
        """Per-category totals (plus ``"total"``): cases, declined, errors and every counter."""
        cats = [c for c in ALL_CATEGORIES if any(r.spec.category == c for r in self.results)]
        out: dict[str, dict[str, Any]] = {}
        for name, rows in [(c, [r for r in self.results if r.spec.category == c]) for c in cats] + [
            ("total", list(self.results))
        ]:
            row: dict[str, Any] = {
                "cases": len(rows),
                "checked": sum(r.outcome == "checked" for r in rows),
                "declined": sum(r.outcome == "declined" for r in rows),
                "errors": sum(r.outcome == "error" for r in rows),
            }
            for key in COUNTERS:
                row[key] = sum(getattr(r, key) for r in rows)
            row["violations"] = sum(r.violations for r in rows)
            row["worst_bound_ratio"] = max((r.worst_bound_ratio for r in rows), default=0.0)
            row["seconds"] = sum(r.seconds for r in rows)
            out[name] = row
        return out

    @property
    def violations(self) -> int:
        """Total number of violations (norm, certificate, verify, tamper, divergence, errors)."""
        return sum(r.violations for r in self.results)

    @property
    def ok(self) -> bool:
        """``True`` when no violation, divergence or unexpected error was found."""
        return self.violations == 0

    @property
    def findings(self) -> list[str]:
        """Every finding, prefixed by the case that produced it (reproducible by its seed)."""
        out: list[str] = []
        for r in self.results:
            tag = f"{r.spec.category}#{r.spec.index} (seed {r.spec.seed})"
            out.extend(f"{tag}: {f}" for f in r.findings)
        return out

    def table(self, *, markdown: bool = False) -> str:
        """Table of the per-category totals: fixed-width text, or Markdown for the docs."""
        cols = [
            ("category", "{}", 16), ("cases", "{}", 6), ("decl", "{}", 5), ("err", "{}", 4),
            ("N entries", "{}", 10), ("N viol", "{}", 7), ("undec", "{}", 6),
            ("disagree", "{}", 9), ("LP fail", "{}", 8), ("cert viol", "{}", 10),
            ("verify fail", "{}", 12), ("tamper ok/n", "{}", 12), ("CL runs", "{}", 8),
            ("diverged", "{}", 9), ("peak/bound", "{:.5f}", 11), ("time s", "{:.1f}", 8),
        ]
        rows = []
        for cat, row in self.summary().items():
            vals = [cat, row["cases"], row["declined"], row["errors"], row["norm_entries"],
                    row["norm_violations"], row["oracle_undecided"], row["method_disagreements"],
                    row["lp_failures"], row["certificate_violations"], row["verify_failures"],
                    f"{row['tamper_accepted']}/{row['tampers']}", row["cl_runs"],
                    row["divergences"], row["worst_bound_ratio"], row["seconds"]]
            rows.append([fmt.format(v) for (_, fmt, _), v in zip(cols, vals, strict=True)])
        footer = (f"seed {self.seed}, executor {self.executor}, wall time "
                  f"{self.wall_seconds:.1f} s; violations: {self.violations}")
        if markdown:
            lines = ["| " + " | ".join(name for name, _, _ in cols) + " |",
                     "|---" + "|--:" * (len(cols) - 1) + "|"]
            for cells in rows:
                if cells[0] == "total":
                    cells = [f"**{c}**" for c in cells]
                lines.append("| " + " | ".join(cells) + " |")
            return "\n".join(lines + ["", footer])
        head = "".join(f"{name:>{w}}" if i else f"{name:<{w}}" for i, (name, _, w) in
                       enumerate(cols))
        lines = [head, "-" * len(head)]
        for cells in rows:
            if cells[0] == "total":
                lines.append("-" * len(head))
            lines.append("".join(f"{t:<{w}}" if i == 0 else f"{t:>{w}}"
                                 for i, ((_, _, w), t) in enumerate(zip(cols, cells, strict=True))))
        lines.append(footer)
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python representation (JSON-ready)."""
        return {
            "seed": self.seed,
            "executor": self.executor,
            "wall_seconds": self.wall_seconds,
            "options": dataclasses.asdict(self.options),
            "summary": self.summary(),
            "violations": self.violations,
            "findings": self.findings,
            "results": [r.to_dict() for r in self.results],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CampaignReport:
        """Inverse of :meth:`to_dict` (the summary is recomputed from the results)."""
        try:
            return cls(tuple(CaseResult.from_dict(r) for r in data["results"]),
                       CampaignOptions(**data["options"]), int(data["seed"]),
                       float(data["wall_seconds"]), str(data["executor"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise CertificateFormatError(f"not a campaign report: {exc}") from exc

    def __repr__(self) -> str:
        return (f"CampaignReport(cases={len(self.results)}, violations={self.violations}, "
                f"declined={sum(r.outcome == 'declined' for r in self.results)}, "
                f"wall={self.wall_seconds:.1f}s)")
