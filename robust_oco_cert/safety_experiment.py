"""The safety-filter experiment: RLS-based AFDR on the paper's plant with model error.

Setting (the plant of Section V, :func:`robust_oco_cert.examples.lai_seiler`, default the
``"scaled"`` realization ``(A, B) = (0.9, 0.25)``; true plant ``G F``, ``Δ = F − 1``): an
:class:`~robust_oco_cert.learners.RLSController` (adaptive FIR of length ``H`` on the estimated
disturbance) runs in the true loop

1. unfiltered, on the perfect and on the imperfect plant;
2. behind a :class:`~robust_oco_cert.safety_filter.SafetyFilter` at a certified ``β``;
3. behind the filter for a sweep of ``β`` (the robustness/performance trade-off).

Certificate. The best certificate for this plant is the known-Δ one: with ``Δ`` absorbed, the
loop from ``u^{oco}`` to ``ŵ`` is ``T`` and every gain sequence with ``‖M_t‖_{∞→∞} ≤ β <
1/‖T‖_{∞→∞}`` keeps the loop stable (:func:`robust_oco_cert.known_delta_beta`; the
norm-bounded Theorem 2 certifies nothing here, since ``δ a_0 ≥ 1``). The filter runs at
``β_f = fraction · β*_known`` (certified lower end).

A-priori bound. The filtered command satisfies ``|u^{oco}_{t,i}| ≤ β_f ‖W_t‖_∞ ≤ β_f
max_{s ≤ t} ‖ŵ_s‖_∞``. With the loop maps ``T_{ŵ←d}``, ``T_{x←d}``, ``T_{x←u}`` of the true
plant and truncated sup norms (causality, zero initial state)::

    ‖ŵ‖ ≤ ‖T_{ŵ←d}‖ ‖d‖ / (1 − β_f ‖T‖),     ‖x‖ ≤ (‖T_{x←d}‖ + ‖T_{x←u}‖ β_f ‖T_{ŵ←d}‖ /
    (1 − β_f ‖T‖)) ‖d‖,

with certified upper bounds of the ℓ∞-induced norms (:func:`robust_oco_cert.norms.
linf_induced_norm`). The filtered run must stay below it, whatever the learner does.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._json import jsonable
from .examples import lai_seiler
from .exceptions import InputError
from .learners import RLSController
from .lft import build_lft, closed_loop_with_delta
from .norms import linf_induced_norm
from .safety_filter import SafetyFilter
from .search import known_delta_beta, max_beta
from .simulate import BetaSweep, Trajectory, beta_sweep, simulate, step_disturbance
from .systems import DiscreteSystem

__all__ = ["SafetyFilterExperiment", "safety_filter_experiment"]


def _sub(S: DiscreteSystem, rows: slice, cols: slice) -> DiscreteSystem:
    return DiscreteSystem(S.A, S.B[:, cols], S.C[rows], S.D[rows, cols])


@dataclass(frozen=True, eq=False)
class SafetyFilterExperiment:
    """Result of :func:`safety_filter_experiment` (module docstring).

    Attributes
    ----------
    realization : str
    H : int
    forgetting : float
    beta_known : tuple of float
        Certified bracket of ``β*_known = 1/‖T‖_{∞→∞}``.
    beta_filter : float
        The certified ``β`` the filter runs at.
    theorem2 : str
        Status and reason of the norm-bounded certificate with ``δ = ‖F − 1‖_{∞→∞}``.
    bound : float
        The a-priori bound on ``‖x‖_∞`` at ``beta_filter`` (module docstring).
    unfiltered, unfiltered_perfect, filtered : Trajectory
        The three runs (imperfect, perfect, imperfect with the filter).
    sweep : BetaSweep
        The filtered learner over ``betas`` on both plants.
    """

    realization: str
    H: int
    forgetting: float
    beta_known: tuple[float, float]
    beta_filter: float
    theorem2: str
    bound: float
    unfiltered: Trajectory
    unfiltered_perfect: Trajectory
    filtered: Trajectory
    sweep: BetaSweep

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the sweep without per-step costs)."""
        return jsonable({
            "realization": self.realization, "H": self.H, "forgetting": self.forgetting,
            "beta_known": list(self.beta_known), "beta_filter": self.beta_filter,
            "theorem2": self.theorem2, "a_priori_bound_x": self.bound,
            "unfiltered_imperfect": self.unfiltered.to_dict(),
            "unfiltered_perfect": self.unfiltered_perfect.to_dict(),
            "filtered_imperfect": self.filtered.to_dict(),
            "filtered_below_bound": bool(self.filtered.peak_state <= self.bound),
            "sweep": self.sweep.to_dict(),
        })

    def plot(self, axes: Any = None) -> Any:
        """Two panels: ``|x_t|`` of the runs with the bound; average cost versus ``β``."""
        import matplotlib.pyplot as plt

        if axes is None:
            _, axes = plt.subplots(1, 2, figsize=(12, 4.5))
        ax, bx = axes
        t = self.unfiltered.time
        for tr, lab, sty in (
            (self.unfiltered, "RLS, imperfect plant (unfiltered)", "C3-"),
            (self.unfiltered_perfect, "RLS, perfect plant (unfiltered)", "C0-"),
            (self.filtered, f"RLS + safety filter, beta = {self.beta_filter:.3g}, imperfect",
             "C2-"),
        ):
            ax.semilogy(t, np.abs(tr.states[:, 0]), sty, lw=1.2, label=lab)
        ax.axhline(self.bound, color="k", ls="--", lw=1,
                   label=f"a-priori bound at beta = {self.beta_filter:.3g}")
        ax.set(xlabel="t", ylabel="|x_t|", title=f"RLS-based AFDR, H = {self.H}, "
               f"'{self.realization}' realization")
        ax.set_ylim(1e-1, 10 * max(self.bound, self.filtered.peak_state))
        ax.legend(fontsize=8, loc="lower right")
        sw = self.sweep
        for i, name in enumerate(sw.plants):
            J = np.where(sw.diverged[i], np.nan, sw.average_cost[i])
            bx.plot(sw.betas, J, "o-", ms=3, label=f"filtered RLS, {name} plant")
            bad = sw.diverged[i]
            if bad.any():
                bx.plot(sw.betas[bad], np.full(bad.sum(), np.nanmax(sw.average_cost[
                    np.isfinite(sw.average_cost)])), "x", color="C3",
                    label=f"diverged ({name})")
        bx.axvline(self.beta_known[0], color="k", ls="--", lw=1,
                   label=f"certified beta*_known = {self.beta_known[0]:.4g}")
        bx.axvline(self.beta_filter, color="C2", ls=":", lw=1.5,
                   label=f"filter beta = {self.beta_filter:.3g}")
        bx.set(xlabel="beta (filter radius)", ylabel="average cost J_T / T",
               title="robustness / performance trade-off", yscale="log")
        bx.legend(fontsize=8, loc="center left")
        return axes

    def write(self, out_dir: str) -> dict[str, str]:
        """Write ``safety_filter.png`` and ``summary.json`` into ``out_dir``; return the paths."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        os.makedirs(out_dir, exist_ok=True)
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
        self.plot(axes)
        fig.tight_layout()
        png = os.path.join(out_dir, "safety_filter.png")
        fig.savefig(png, dpi=120)
        plt.close(fig)
        js = os.path.join(out_dir, "summary.json")
        with open(js, "w", encoding="utf-8") as fh:
            json.dump(self.to_dict(), fh, indent=2)
        return {"figure": png, "summary": js}


def safety_filter_experiment(
    *,
    realization: str = "scaled",
    H: int = 4,
    forgetting: float = 0.99,
    initial_covariance: float = 1e3,
    fraction: float = 0.9,
    betas: Any = None,
    T: int = 1000,
    form: str = "saturation",
) -> SafetyFilterExperiment:
    """Run the safety-filter experiment (module docstring).

    Parameters
    ----------
    realization : str, optional
        Realization of the paper's ``G`` (:data:`robust_oco_cert.examples.REALIZATIONS`).
    H, forgetting, initial_covariance : optional
        The RLS learner (:class:`~robust_oco_cert.learners.RLSController`).
    fraction : float, optional
        ``β_f = fraction · β*_known`` (certified lower end), in ``(0, 1)``.
    betas : array_like, optional
        The sweep; default 20 values in ``[0, 6 β*_known]`` and ``β_f``.
    T : int, optional
        Horizon (the paper's disturbance: ``±100`` switching at ``T/2``).
    form : {"saturation", "explicit"}, optional
        Filter form (same commands).

    Returns
    -------
    SafetyFilterExperiment

    Examples
    --------
    >>> r = safety_filter_experiment(T=200, betas=[0.0, 0.3])
    >>> r.unfiltered.diverged, r.filtered.diverged, r.filtered.peak_state <= r.bound
    (True, False, True)
    """
    ex = lai_seiler(realization)
    lft = build_lft(ex.plant, ex.K)
    known = known_delta_beta(lft, ex.Delta)
    if not 0.0 < fraction < 1.0:
        raise InputError(f"fraction must be in (0, 1); found {fraction!r}")
    b_f = fraction * known.beta
    t2 = max_beta(lft, linf_induced_norm(ex.Delta).upper)
    theorem2 = t2.status + (f": {t2.reason}" if t2.reason else "")
    loop = closed_loop_with_delta(lft, ex.Delta)
    S, i_s, o_s = loop.system, loop.input_slices, loop.output_slices
    n_wd = linf_induced_norm(_sub(S, o_s["w_hat"], i_s["d"])).upper
    n_xd = linf_induced_norm(_sub(S, o_s["x"], i_s["d"])).upper
    n_xu = linf_induced_norm(_sub(S, o_s["x"], i_s["u_oco"])).upper
    gain_T = known.norm_bound.upper
    d = ex.disturbance() if T == ex.T else step_disturbance(T)[:, 0]
    amp = float(np.abs(d).max())
    bound = (n_xd + n_xu * b_f * n_wd / (1.0 - b_f * gain_T)) * amp
    rls = RLSController(ex.plant, ex.K, H=H, forgetting=forgetting,
                        initial_covariance=initial_covariance, Q=ex.Q, R=ex.R)
    safe = SafetyFilter(b_f, H, form=form).wrap(rls)
    if betas is None:
        betas = np.union1d(np.linspace(0.0, 6.0 * known.beta, 20), [b_f])
    return SafetyFilterExperiment(
        realization=realization, H=H, forgetting=forgetting,
        beta_known=(known.beta, known.beta_upper), beta_filter=b_f, theorem2=theorem2,
        bound=bound,
        unfiltered=simulate(rls, uncertainty=ex.Delta, disturbance=d),
        unfiltered_perfect=simulate(rls, disturbance=d),
        filtered=simulate(safe, uncertainty=ex.Delta, disturbance=d),
        sweep=beta_sweep(safe, betas, plants={"perfect": None, "imperfect": ex.Delta},
                         disturbance=d),
    )

