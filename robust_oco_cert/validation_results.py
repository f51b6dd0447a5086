"""Result types of :func:`~robust_oco_cert.validate.validate_certificate`.

:class:`AdversarialRuns` (every run of every family), :class:`Witness` (a diverging gain
sequence), :class:`BoundarySearch` (the smallest diverging β found) and
:class:`CertificateValidation` (all of it for one β). Verdicts (``diverged``, ``passed``) rest
on exact spectral radii of periodic products; growth rates from the simulation are observed
only (:mod:`robust_oco_cert.adversaries`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ._json import json_float
from .norms import NormBound

__all__ = ["AdversarialRuns", "BoundarySearch", "CertificateValidation", "Witness"]



@dataclass(frozen=True, eq=False)
class AdversarialRuns:
    """All adversarial runs at one β (arrays read-only, one entry per run).

    Attributes
    ----------
    beta : float
        Radius of the gain set, ``‖M_t‖_{∞→∞} ≤ β``.
    plant, family, label : tuple of str
        Plant name, family (:data:`FAMILIES`) and a description of each run.
    growth_rate : ndarray
        Observed growth rate of ``‖z_t‖`` in the simulation (natural log per step, slope over
        the second half); a statistic, not a verdict.
    exact_rate : ndarray
        ``log ρ(Π)/p`` of the periodic sequence taken from each run (its last ``period``
        gains, repeated; :mod:`robust_oco_cert.adversaries`).
    period : ndarray of int
        That period ``p``.
    diverged : ndarray of bool
        ``exact_rate > log(1 + WITNESS_MARGIN)``: repeating the period diverges by the
        floating-point spectral radius with the margin
        :data:`robust_oco_cert.matrix_products.WITNESS_MARGIN` (found; the boundary search
        proves the divergence of its witness, :attr:`BoundarySearch.proven`).
    T : int
        Simulated horizon.

    Examples
    --------
    >>> from robust_oco_cert import validate_certificate
    >>> v = validate_certificate((0.9, 0.1), 0.15, beta=0.05, delta=7.33, T=200, search_above=False)
    >>> runs = v.runs
    >>> runs.T, runs.any_diverged, sorted(runs.by_family())   # "vertex" needs nx H > 1
    (200, False, ['bang_bang', 'greedy', 'impulse', 'periodic', 'random'])
    """

    beta: float
    plant: tuple[str, ...]
    family: tuple[str, ...]
    label: tuple[str, ...]
    growth_rate: np.ndarray
    exact_rate: np.ndarray
    period: np.ndarray
    diverged: np.ndarray
    T: int

    @property
    def n_runs(self) -> int:
        """Number of runs."""
        return len(self.family)

    @property
    def any_diverged(self) -> bool:
        """Whether some run diverged."""
        return bool(self.diverged.any())

    @property
    def worst(self) -> int:
        """Index of the run with the largest exact rate."""
        return int(np.argmax(self.exact_rate))

    @property
    def max_exact_rate(self) -> float:
        """Largest exact rate over all runs (``> 0`` iff some run diverged, up to the margin)."""
        return float(self.exact_rate[self.worst])

    @property
    def max_growth_rate(self) -> float:
        """Largest observed growth rate over all runs."""
        return float(np.max(self.growth_rate))

    def by_family(self) -> dict[str, dict[str, Any]]:
        """Per family: runs, divergences, largest exact rate and its run, largest observed rate."""
        out: dict[str, dict[str, Any]] = {}
        fam = np.array(self.family)
        for name in dict.fromkeys(self.family):
            idx = np.flatnonzero(fam == name)
            w = idx[int(np.argmax(self.exact_rate[idx]))]
            out[name] = {
                "runs": int(idx.size), "diverged": int(self.diverged[idx].sum()),
                "max_exact_rate": float(self.exact_rate[w]),
                "max_growth_rate": float(self.growth_rate[idx].max()),
                "worst": f"{self.plant[w]}: {self.label[w]}",
            }
        return out

    @property
    def most_destabilising_family(self) -> str:
        """Family of the worst run."""
        return self.family[self.worst]

    def __repr__(self) -> str:
        w = self.worst
        return (
            f"AdversarialRuns(beta={self.beta:.6g}, runs={self.n_runs}, "
            f"diverged={int(self.diverged.sum())}, max_exact_rate={self.max_exact_rate:.4g} "
            f"({self.family[w]}: {self.label[w]}), observed max_growth_rate="
            f"{self.max_growth_rate:.4g})"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (per-family table and the worst run)."""
        w = self.worst
        return {
            "beta": self.beta, "T": self.T,
            "runs": self.n_runs, "diverged": int(self.diverged.sum()),
            "max_exact_rate": json_float(self.max_exact_rate),
            "max_growth_rate": json_float(self.max_growth_rate),
            "worst": {"plant": self.plant[w], "family": self.family[w], "label": self.label[w],
                      "growth_rate": json_float(float(self.growth_rate[w])),
                      "exact_rate": json_float(float(self.exact_rate[w])),
                      "period": int(self.period[w])},
            "by_family": self.by_family(),
        }


@dataclass(frozen=True, eq=False)
class Witness:
    """A run whose periodic sequence, ``‖M_t‖_{∞→∞} ≤ β``, makes the loop grow exponentially.

    Attributes
    ----------
    beta : float
        Its bound β.
    plant, family, label : str
        Where it was found.
    growth_rate : float
        Observed growth rate of the simulated run (natural log per step).
    period : int
        Period ``p`` of the periodic sequence of the verdict: the last ``p`` gains of the run
        (one period of the pattern of a periodic run, else the second half of the run).
    exact_rate : float
        ``log ρ(Π)/p`` with ``Π`` the product of ``Φ(M_t)`` over that period, in floating
        point: above ``log(1 + WITNESS_MARGIN)`` (:data:`robust_oco_cert.matrix_products.
        WITNESS_MARGIN`) repeating the period is found to diverge, whatever the simulated
        horizon (the proof is :attr:`BoundarySearch.proven`).
    gains : ndarray, shape (T, nu, nx*H)
        The sequence ``M_t`` that was simulated (read-only).
    log_norm : ndarray, shape (T,)
        ``log ‖z_t‖ − log ‖z_0‖`` along the run (homogeneous loop, module docstring).

    Examples
    --------
    >>> from robust_oco_cert import lai_seiler, validate_certificate
    >>> ex = lai_seiler()
    >>> v = validate_certificate(ex.plant, ex.K, beta=5.0, uncertainty=ex.Delta, T=200,
    ...                          families=["bang_bang"], search_above=False)
    >>> w = v.witness   # beta = 5 is far too large: a constant gain diverges
    >>> v.passed, w.label, w.period, w.exact_rate > 0
    (False, 'constant -beta/(nx H)', 1, True)
    """

    beta: float
    plant: str
    family: str
    label: str
    growth_rate: float
    period: int
    exact_rate: float
    gains: np.ndarray
    log_norm: np.ndarray

    @property
    def period_gains(self) -> np.ndarray:
        """The gains of one period, ``gains[-period:]``, shape ``(period, nu, nx*H)``."""
        return self.gains[self.gains.shape[0] - self.period:]

    @property
    def max_gain_norm(self) -> float:
        """``max_t ‖M_t‖_{∞→∞}`` (≤ β up to rounding)."""
        return float(np.abs(self.gains).sum(axis=2).max())

    def __repr__(self) -> str:
        return (
            f"Witness(beta={self.beta:.6g}, {self.plant}: {self.family}: {self.label}, "
            f"period={self.period}, exact_rate={self.exact_rate:.4g}, observed "
            f"growth_rate={self.growth_rate:.4g})"
        )

    def to_dict(self, *, gains: bool = False) -> dict[str, Any]:
        """JSON-ready summary; ``gains=True`` adds the gain sequence."""
        out: dict[str, Any] = {
            "beta": self.beta, "plant": self.plant, "family": self.family, "label": self.label,
            "growth_rate": self.growth_rate, "period": self.period,
            "exact_rate": self.exact_rate, "max_gain_norm": self.max_gain_norm,
            "T": int(self.gains.shape[0]),
        }
        if gains:
            out["gains"] = self.gains.tolist()
        return out


@dataclass(frozen=True, eq=False)
class BoundarySearch:
    """Smallest β found at which an admissible gain sequence diverges.

    Attributes
    ----------
    lower : float
        Largest β tested below ``upper`` at which no run diverged (nothing found there; not a
        proof of stability).
    upper : float or None
        Smallest β found at which an admissible periodic sequence diverges: the witness's
        period rescaled to ``upper`` has ``ρ(Π) > 1`` (``None``: none found up to
        ``beta_max``).
    marginal : float or None
        Lower end of the bisection of ``ρ(Π(β)) = 1`` for that sequence: it is marginal at a
        β in ``[marginal, upper]``.
    witness : Witness or None
        The diverging run the sequence comes from (at ``witness.beta ≥ upper``).
    evaluations : tuple of (float, float, str)
        ``(β, largest exact rate, family: label of the worst run)`` for every β tested.
    beta_max : float
        Largest β the search was allowed to test.
    proven : bool
        Whether the divergence at ``upper`` is proven
        (:func:`robust_oco_cert.matrix_products.proven_rate`); ``False``: found with the
        floating-point rate (a long or ill-conditioned period).

    Examples
    --------
    >>> from robust_oco_cert import lai_seiler, validate_certificate
    >>> ex = lai_seiler()
    >>> v = validate_certificate(ex.plant, ex.K, beta=1.0, uncertainty=ex.Delta, T=200,
    ...                          families=["bang_bang"], search_rtol=0.05)
    >>> s = v.search   # the boundary of the FIR class lies above beta*_known
    >>> s.lower < s.upper <= s.witness.beta, s.upper > v.beta_known[1]
    (True, True)
    >>> s.upper - s.marginal < 1e-12 * s.upper, s.upper_gains.shape[1:]
    (True, (1, 1))
    """

    lower: float
    upper: float | None
    marginal: float | None
    witness: Witness | None
    evaluations: tuple[tuple[float, float, str], ...]
    beta_max: float
    proven: bool = False

    @property
    def upper_gains(self) -> np.ndarray | None:
        """One period of the diverging sequence at ``upper`` (the witness's, rescaled)."""
        if self.witness is None or self.upper is None:
            return None
        return self.witness.period_gains * (self.upper / self.witness.beta)

    def __repr__(self) -> str:
        up = "none found" if self.upper is None else f"{self.upper:.9g}"
        return (
            f"BoundarySearch(lower={self.lower:.6g}, upper={up} "
            f"({'proven' if self.proven else 'found'}), "
            f"evaluations={len(self.evaluations)}, witness={self.witness!r})"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "lower": self.lower, "upper": self.upper, "marginal": self.marginal,
            "beta_max": self.beta_max, "proven": self.proven,
            "witness": None if self.witness is None else self.witness.to_dict(),
            "evaluations": [list(e) for e in self.evaluations],
        }


@dataclass(frozen=True, eq=False)
class CertificateValidation:
    """Result of :func:`validate_certificate`.

    Attributes
    ----------
    beta : float
        The β validated.
    H : int
        FIR length of the gain class.
    plants : tuple of str
        Plants simulated (``"true"`` for a given ``Δ``; ``"+delta"``, ``"-delta"`` for ``δ``;
        ``"nominal"`` without either).
    T_norms : tuple of NormBound or None
        Certified bounds on ``‖T_{ŵ←u^{oco}}‖_{∞→∞}`` per plant; ``None`` where ``T`` vanishes
        (nominal plant with the one-step estimator), i.e. ``β*_known = ∞``.
    known : tuple of (float, float)
        Certified bracket of ``1/‖T‖_{∞→∞}`` per plant.
    runs : AdversarialRuns
        All runs at ``beta``.
    witness : Witness or None
        The worst run at ``beta`` if it diverged (the certificate is then contradicted).
    search : BoundarySearch or None
        The search above ``beta`` (``search_above=True``).
    seed : int
        Integer seed every evaluation was derived from.
    learner_runs : tuple of dict
        One entry per (controller, plant) for the ``controllers`` given: the controller behind
        a safety filter at ``beta`` in the true loop (``controller``, ``plant``, ``diverged``
        and ``exact_rate`` of its gains' second half repeated, ``observed_diverged`` by the
        simulator's threshold, ``peak_state``, ``max_gain_norm``).

    Examples
    --------
    >>> from robust_oco_cert import validate_certificate
    >>> v = validate_certificate((0.9, 0.1), 0.15, beta=0.05, delta=7.33, T=200, search_above=False)
    >>> v.plants, v.passed, round(v.beta_known[0], 6)   # Delta = +-7.33
    (('+delta', '-delta'), True, 0.068895)
    """

    beta: float
    H: int
    plants: tuple[str, ...]
    T_norms: tuple[NormBound | None, ...]
    known: tuple[tuple[float, float], ...]
    runs: AdversarialRuns
    witness: Witness | None
    search: BoundarySearch | None
    seed: int
    learner_runs: tuple[dict[str, Any], ...] = ()

    @property
    def passed(self) -> bool:
        """``True`` if no run's periodic sequence (nor filtered learner's) diverges at ``beta``.

        Found nothing, not proven stable (:func:`robust_oco_cert.stability_boundary` proves).
        """
        return not self.runs.any_diverged and not any(r["diverged"] for r in self.learner_runs)

    @property
    def beta_known(self) -> tuple[float, float]:
        """Certified bracket of ``β*_known = min over plants of 1/‖T‖_{∞→∞}``."""
        return min(k[0] for k in self.known), min(k[1] for k in self.known)

    @property
    def gap_to_beta(self) -> float | None:
        """``search.upper − beta`` (``None`` without a divergence found)."""
        if self.search is None or self.search.upper is None:
            return None
        return self.search.upper - self.beta

    @property
    def ratio_to_known(self) -> tuple[float, float] | None:
        """Bracket of ``search.upper / β*_known`` (``None`` without a divergence found)."""
        if self.search is None or self.search.upper is None:
            return None
        lo, hi = self.beta_known
        return self.search.upper / hi, self.search.upper / lo

    def __repr__(self) -> str:
        lo, hi = self.beta_known
        s = "" if self.search is None else f", search={self.search!r}"
        return (
            f"CertificateValidation(beta={self.beta:.6g}, H={self.H}, plants={self.plants}, "
            f"passed={self.passed}, beta_known in [{lo:.6g}, {hi:.6g}], "
            f"max_exact_rate={self.runs.max_exact_rate:.4g}{s})"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        lo, hi = self.beta_known
        return {
            "beta": self.beta, "H": self.H, "plants": list(self.plants), "seed": self.seed,
            "passed": self.passed,
            "T_norm": [None if n is None else {"lower": n.lower, "upper": n.upper}
                       for n in self.T_norms],
            "beta_known": [json_float(lo), json_float(hi)],
            "runs": self.runs.to_dict(),
            "witness": None if self.witness is None else self.witness.to_dict(),
            "search": None if self.search is None else self.search.to_dict(),
            "gap_to_beta": self.gap_to_beta,
            "ratio_to_known": None if self.ratio_to_known is None else list(self.ratio_to_known),
            "learner_runs": list(self.learner_runs),
        }
