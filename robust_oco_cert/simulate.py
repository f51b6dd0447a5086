"""Closed-loop simulation of the OCO controller with the true plant ``G (I + Δ)`` (Section V).

Loop (Figures 1-2 of the paper), for ``t = 0, 1, …, T`` from ``x_0 = 0``:

1. measure ``x_t``; the estimator forms ``ŵ_t`` (eq. estimator; by default eq. what, which uses
   the input ``u_{t−1}`` actually applied at the previous step);
2. apply ``u_t = −K x_t + Σ_i M_t^[i] ŵ_{t−i}`` (eq. oco-control; with an LTI baseline ``K(z)``
   the term ``−K x_t`` is ``−y_K,t = −(C_K x_K,t + D_K x_t)``, and ``x_K,t+1 = A_K x_K,t +
   B_K x_t`` from ``x_K,0 = 0``) and record the per-step cost ``c_t = x_tᵀ Q x_t + u_tᵀ R u_t``
   (eq. per-step);
3. learn: ``M_{t+1} = Π_𝓜(M_t − η ∇g(M_t))`` (eq. projection);
4. the true plant receives ``p_t = u_t + d_t``; the uncertainty adds ``q = Δ p`` and the nominal
   plant is driven by ``v_t = p_t + q_t``: ``x_{t+1} = A x_t + B v_t``.

``J_T = Σ_{t=0}^{T} c_t`` (eq. total-cost) and the reported average is ``J_T / T`` as in the paper.

Divergence criterion. A run is declared diverged at the first ``t`` at which ``x_t`` or ``u_t``
has a non-finite entry or ``max(‖x_t‖_∞, ‖u_t‖_∞) > divergence_threshold · max(1, ‖d‖_∞)``
(default factor :data:`DIVERGENCE_THRESHOLD` ``= 1e6``). The run stops there: every signal from
index ``diverged_at`` on is NaN and ``average_cost`` is ``inf``. A loop that is unstable but grows
slowly may stay below the threshold up to ``T``; ``peak_state`` exposes the growth.

Engines. Implementations of the same loop, tested against each other:

``"scalar"``
    Plain Python floats for the paper's setting (``nx = nu = 1``, ``H = 1``, one-step estimator,
    ``projection`` ``"exact"``, ``"radial"`` or ``"spectral"`` (one and the same clip for a
    ``1 × 1`` gain), a static gain ``K``, any ``Δ``): no numpy call in
    the time loop. It refuses an LTI ``K(z)`` (:class:`InputError`; use ``"batch"``).
``"batch"``
    numpy, vectorised over a batch of runs (one Python loop over time); the general engine
    (MIMO, any ``H``, any estimator and projection, static ``K`` or LTI ``K(z)``, whose states
    join the plant and estimator states). :func:`beta_sweep` runs all its β values and plants as
    one batch.

``"protocol"``
    Any controller of the controller protocol (:mod:`robust_oco_cert.learners`: ``propose``
    and ``adapt`` once per step, e.g. an RLS learner behind a safety filter), in a plain numpy
    loop.
``"reference"``
    The straightforward per-step loop: :meth:`OCOController.step` on a fresh copy of the
    controller and the plant in numpy, one call per step. It is the slow anchor that the tests
    and ``benchmarks/bench_simulate.py`` compare the two fast engines against.

``engine="auto"`` picks ``"scalar"`` where it applies, else ``"batch"`` (so always ``"batch"``
for a ``K(z)``). The gradient is the
closed form of :mod:`robust_oco_cert.oco` in every engine.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._json import jsonable
from ._validation import check_options, check_positive, read_only
from .disturbances import (
    DISTURBANCES,
    random_disturbance,
    resolve_disturbance,
    sinusoid_disturbance,
    step_disturbance,
)
from .engines import (
    finish_run,
    run_batch,
    run_protocol_sweep,
    run_reference,
    run_scalar,
    scalar_applies,
)
from .exceptions import DimensionError, InputError
from .learners import DisturbanceController, run_closed_loop
from .lft import combine_dt
from .oco import OCOController
from .systems import DiscreteSystem, as_system

__all__ = [
    "DIVERGENCE_THRESHOLD",
    "ENGINES",
    "DISTURBANCES",
    "Trajectory",
    "BetaSweep",
    "simulate",
    "beta_sweep",
    "step_disturbance",
    "sinusoid_disturbance",
    "random_disturbance",
]

#: Default divergence factor: diverged once ``max(‖x_t‖∞, ‖u_t‖∞) > 1e6 · max(1, ‖d‖∞)``.
DIVERGENCE_THRESHOLD = 1e6
#: Accepted values of ``engine``.
ENGINES: tuple[str, ...] = ("auto", "scalar", "batch", "reference", "protocol")


def _resolve_controller(controller: Any) -> OCOController | DisturbanceController:
    if isinstance(controller, OCOController | DisturbanceController):
        return controller
    if isinstance(controller, Mapping):
        kw = dict(controller)
        try:
            plant, K = kw.pop("plant"), kw.pop("K")
        except KeyError as exc:
            raise InputError(
                f"controller parameters must include plant and K; missing {exc.args[0]!r}"
            ) from exc
        return OCOController(plant, K, **kw)
    raise InputError(
        "controller must be an OCOController, a mapping of its parameters (plant, K, H, eta, "
        "Q, R, ...) or follow the controller protocol (robust_oco_cert.learners: propose, "
        f"adapt, reset); found {type(controller).__name__}"
    )


def _resolve_delta(Delta: Any, nu: int, name: str, dt: float | bool) -> DiscreteSystem | None:
    """``Delta`` as a system acting on the plant input, sampled as the plant (``dt``)."""
    if Delta is None:
        return None
    D = as_system(Delta, name)
    combine_dt(dt, D.dt, f"the controller's plant and {name}")
    if D.ninputs != nu or D.noutputs != nu:
        raise DimensionError(
            f"{name} must be an nu x nu = {nu} x {nu} system (it acts on the plant input); "
            f"found {D.noutputs} outputs and {D.ninputs} inputs"
        )
    return D


def _plant_dt(controller: Any) -> float | bool:
    """Return the sampling time of a controller's plant (``True``, unspecified, if none)."""
    return getattr(controller, "dt", True)


def _check_threshold(value: Any) -> float:
    return check_positive(value, "divergence_threshold")


# --------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Trajectory:
    """One closed-loop run (arrays are read-only; rows are ``t = 0..T``).

    Attributes
    ----------
    states : ndarray, shape (T + 1, nx)
        ``x_t``.
    inputs : ndarray, shape (T + 1, nu)
        ``u_t`` (controller output; the plant receives ``u_t + d_t``).
    w_hat : ndarray, shape (T + 1, nx)
        Disturbance estimates ``ŵ_t``.
    gains : ndarray, shape (T + 1, nu, nx*H)
        ``M_t``, the stacked gains used at time ``t``.
    disturbance : ndarray, shape (T + 1, nu)
        ``d_t``.
    cost : ndarray, shape (T + 1,)
        Per-step cost ``c_t = x_tᵀ Q x_t + u_tᵀ R u_t`` (eq. per-step).
    average_cost : float
        ``J_T / T`` (eq. total-cost divided by ``T``); ``inf`` if the run diverged.
    diverged : bool
        Whether the divergence criterion (module docstring) fired.
    diverged_at : int or None
        First index at which it fired; signals are NaN from there on.
    divergence_threshold : float
        The absolute threshold that was applied to ``max(‖x_t‖∞, ‖u_t‖∞)``.
    projection_steps : int
        Number of steps at which the projection changed the gradient step (constraint active).
    beta : float
        Radius of 𝓜 used.
    engine : str
        ``"scalar"``, ``"batch"`` or ``"reference"``.

    Examples
    --------
    >>> c = OCOController((0.9, 0.1), 0.15, H=1, eta=5e-4, Q=1.0, R=0.1, beta=1.5)
    >>> tr = simulate(c, T=20)
    >>> tr.states.shape, tr.gains.shape, tr.diverged, tr.engine
    ((21, 1), (21, 1, 1), False, 'scalar')
    >>> round(tr.average_cost, 1)   # J_T / T
    1450.9
    """

    states: np.ndarray
    inputs: np.ndarray
    w_hat: np.ndarray
    gains: np.ndarray
    disturbance: np.ndarray
    cost: np.ndarray
    average_cost: float
    diverged: bool
    diverged_at: int | None
    divergence_threshold: float
    projection_steps: int
    beta: float
    engine: str

    @property
    def T(self) -> int:
        """Horizon ``T`` (the run has ``T + 1`` samples)."""
        return int(self.cost.shape[0] - 1)

    @property
    def time(self) -> np.ndarray:
        """Time indices ``0..T``."""
        return np.arange(self.T + 1)

    @property
    def total_cost(self) -> float:
        """``J_T = Σ_{t=0}^{T} c_t`` (``inf`` if diverged)."""
        return math.inf if self.diverged else float(np.sum(self.cost))

    @property
    def peak_state(self) -> float:
        """``max_t ‖x_t‖_∞`` over the samples before divergence."""
        return float(np.nanmax(np.abs(self.states))) if np.any(np.isfinite(self.states)) else 0.0

    @property
    def peak_input(self) -> float:
        """``max_t ‖u_t‖_∞`` over the samples before divergence."""
        return float(np.nanmax(np.abs(self.inputs))) if np.any(np.isfinite(self.inputs)) else 0.0

    def __repr__(self) -> str:
        status = f"diverged at t={self.diverged_at}" if self.diverged else "bounded"
        return (
            f"Trajectory(T={self.T}, beta={self.beta:g}, average_cost={self.average_cost:.6g}, "
            f"{status}, peak_state={self.peak_state:.4g}, projection_steps="
            f"{self.projection_steps}, engine={self.engine!r})"
        )

    def to_dict(self, *, signals: bool = False) -> dict[str, Any]:
        """Summary as JSON-ready values; ``signals=True`` adds the time series.

        Non-finite numbers follow the toolkit's JSON convention: ``inf`` as the string ``"inf"``
        (the average cost of a diverged run), ``NaN`` as ``null`` (the steps after divergence).
        """
        out: dict[str, Any] = {
            "T": self.T,
            "beta": self.beta,
            "average_cost": self.average_cost,
            "diverged": self.diverged,
            "diverged_at": self.diverged_at,
            "divergence_threshold": self.divergence_threshold,
            "projection_steps": self.projection_steps,
            "peak_state": self.peak_state,
            "peak_input": self.peak_input,
            "engine": self.engine,
        }
        if signals:
            for name in ("states", "inputs", "w_hat", "gains", "disturbance", "cost"):
                out[name] = getattr(self, name)
        return jsonable(out)


@dataclass(frozen=True, eq=False)
class BetaSweep:
    """Result of :func:`beta_sweep`: one run per (plant, β); arrays indexed ``[plant, beta]``.

    Attributes
    ----------
    betas : ndarray, shape (n_beta,)
        The β values.
    plants : tuple of str
        Plant names, in the order of the first axis.
    average_cost : ndarray, shape (n_plants, n_beta)
        ``J_T / T`` per run; ``inf`` where the run diverged.
    diverged : ndarray of bool, shape (n_plants, n_beta)
        Divergence flags (criterion in the module docstring).
    diverged_at : ndarray of int, shape (n_plants, n_beta)
        First diverged index, ``-1`` where the run stayed bounded.
    peak_state : ndarray, shape (n_plants, n_beta)
        ``max_t ‖x_t‖_∞`` before divergence.
    peak_input : ndarray, shape (n_plants, n_beta)
        ``max_t ‖u_t‖_∞`` before divergence.
    max_gain_norm : ndarray, shape (n_plants, n_beta)
        ``max_t ‖M_t‖_{∞→∞}`` before divergence.
    projection_steps : ndarray of int, shape (n_plants, n_beta)
        Steps at which the constraint was active.
    cost : ndarray, shape (n_plants, n_beta, T + 1)
        Per-step costs (NaN after divergence).
    divergence_threshold : ndarray, shape (n_plants, n_beta)
        Absolute thresholds applied.

    Examples
    --------
    >>> from robust_oco_cert import lai_seiler
    >>> ex = lai_seiler()
    >>> c = OCOController(ex.plant, ex.K, H=1, eta=ex.eta, Q=ex.Q, R=ex.R)
    >>> sw = beta_sweep(c, [0.0, 0.5], plants={"perfect": None, "imperfect": ex.Delta}, T=20)
    >>> sw.plants, sw.average_cost.shape, sw.stable_betas("imperfect").tolist()
    (('perfect', 'imperfect'), (2, 2), [0.0, 0.5])
    """

    betas: np.ndarray
    plants: tuple[str, ...]
    average_cost: np.ndarray
    diverged: np.ndarray
    diverged_at: np.ndarray
    peak_state: np.ndarray
    peak_input: np.ndarray
    max_gain_norm: np.ndarray
    projection_steps: np.ndarray
    cost: np.ndarray
    divergence_threshold: np.ndarray

    @property
    def T(self) -> int:
        """Horizon ``T``."""
        return int(self.cost.shape[-1] - 1)

    def index(self, plant: str) -> int:
        """Row of ``plant`` in the result arrays."""
        if plant not in self.plants:
            raise InputError(f"unknown plant {plant!r}; expected one of {self.plants}")
        return self.plants.index(plant)

    def stable_betas(self, plant: str) -> np.ndarray:
        """Return the β values at which ``plant`` stayed bounded."""
        return self.betas[~self.diverged[self.index(plant)]]

    def __repr__(self) -> str:
        parts = []
        for i, name in enumerate(self.plants):
            nd = int(self.diverged[i].sum())
            parts.append(f"{name}: {nd}/{self.betas.size} diverged")
        return (
            f"BetaSweep(n_beta={self.betas.size}, beta=[{self.betas.min():g}, "
            f"{self.betas.max():g}], T={self.T}, " + "; ".join(parts) + ")"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary, per-step costs omitted (``inf`` as ``"inf"``, ``NaN`` as null)."""
        return jsonable({
            "betas": self.betas,
            "plants": list(self.plants),
            "T": self.T,
            "average_cost": self.average_cost,
            "diverged": self.diverged,
            "diverged_at": self.diverged_at,
            "peak_state": self.peak_state,
            "peak_input": self.peak_input,
            "max_gain_norm": self.max_gain_norm,
            "projection_steps": self.projection_steps,
            "divergence_threshold": self.divergence_threshold,
        })


# --------------------------------------------------------------------------------------------
# public entry points
# --------------------------------------------------------------------------------------------
def simulate(
    controller: OCOController | Mapping[str, Any],
    *,
    uncertainty: Any = None,
    disturbance: Any = "step",
    T: int | None = None,
    seed: int | np.random.Generator | None = None,
    divergence_threshold: float = DIVERGENCE_THRESHOLD,
    engine: str = "auto",
) -> Trajectory:
    """Simulate the OCO controller on the true plant ``G (I + Δ)`` (module docstring).

    Parameters
    ----------
    controller : OCOController, mapping or protocol controller
        The controller, or its constructor arguments (``plant, K, H, eta, Q, R``, …; ``K`` a
        static gain or an LTI ``K(z)``), or any object of the controller protocol
        (:class:`~robust_oco_cert.learners.DisturbanceController`: an RLS/LMS learner, your
        own, or one wrapped by a :class:`~robust_oco_cert.safety_filter.SafetyFilter`), which
        runs with ``engine="protocol"``. Its running state is not used or changed.
    uncertainty : system, optional
        Uncertainty ``Δ`` (``nu × nu`` discrete LTI system in any form
        :func:`robust_oco_cert.systems.as_system` accepts; a static gain too). ``None``: the
        perfect model ``Δ = 0``.
    disturbance : {"step", "sinusoid", "random"} or array_like, optional
        ``"step"`` (default): the paper's ±100 step (:func:`step_disturbance`); ``"sinusoid"``:
        :func:`sinusoid_disturbance` with its defaults; ``"random"``: :func:`random_disturbance`
        with ``seed``; or an array of shape ``(T + 1,)`` (``nu = 1``) or ``(T + 1, nu)``.
    T : int, optional
        Horizon; default the disturbance array's length minus one, or 1000 for a named one.
    seed : int or numpy.random.Generator, optional
        Required for ``disturbance="random"``.
    divergence_threshold : float, optional
        Factor of the divergence criterion (module docstring); default 1e6.
    engine : {"auto", "scalar", "batch", "reference", "protocol"}, optional
        Implementation (module docstring). ``"scalar"`` raises :class:`InputError` where it does
        not apply (MIMO, ``H > 1``, a general estimator, ``"cvxpy"`` projection, or an LTI
        baseline ``K(z)``); ``"auto"`` then picks ``"batch"``. Protocol controllers run with
        ``"protocol"`` (:func:`robust_oco_cert.learners.run_closed_loop`).

    Returns
    -------
    Trajectory

    Examples
    --------
    >>> c = OCOController((0.9, 0.1), 0.15, H=1, eta=5e-4, Q=1.0, R=0.1, beta=0.0)
    >>> traj = simulate(c, T=1000)
    >>> traj.diverged, round(traj.average_cost, 1)
    (False, 7365.4)

    The same plant with the LTI baseline ``K(z) = 0.075 / (z − 0.5)`` (the ``"batch"`` engine):

    >>> from robust_oco_cert import DiscreteSystem
    >>> Kz = DiscreteSystem([[0.5]], [[0.5]], [[0.15]], [[0.0]])
    >>> tz = simulate(c.replace(K=Kz), T=1000)
    >>> tz.engine, tz.diverged, round(tz.average_cost, 1)
    ('batch', False, 7373.4)
    """
    ctrl = _resolve_controller(controller)
    check_options(engine, "engine", ENGINES)
    d = resolve_disturbance(disturbance, T, ctrl.nu, seed)
    delta = _resolve_delta(uncertainty, ctrl.nu, "uncertainty", _plant_dt(ctrl))
    thr = _check_threshold(divergence_threshold) * max(1.0, float(np.max(np.abs(d))))
    if not isinstance(ctrl, OCOController):
        if engine not in ("auto", "protocol"):
            raise InputError(
                f"engine={engine!r} runs an OCOController only; a {type(ctrl).__name__} runs "
                "with engine='protocol' (or 'auto')"
            )
        return _trajectory(run_closed_loop(ctrl, delta, d, thr), d, thr,
                           float(getattr(ctrl, "beta", math.inf)), "protocol")
    if engine == "protocol":
        raise InputError("engine='protocol' runs controller-protocol objects; an "
                         "OCOController runs with 'scalar', 'batch' or 'reference'")
    scalar = scalar_applies(ctrl)
    if engine == "scalar" and not ctrl.is_static:
        raise InputError(
            f"engine='scalar' supports only a static baseline gain K; this controller's baseline "
            f"is an LTI K(z) with {ctrl.nk} state(s); use engine='batch' (or 'reference')"
        )
    if engine == "scalar" and not scalar:
        raise InputError(
            "engine='scalar' needs nx = nu = H = 1, the one-step estimator and projection "
            f"'exact', 'radial' or 'spectral'; found nx={ctrl.nx}, nu={ctrl.nu}, H={ctrl.H}, "
            f"projection={ctrl.projection!r}; use engine='batch'"
        )
    used = engine if engine != "auto" else ("scalar" if scalar else "batch")
    if used == "scalar":
        raw = run_scalar(ctrl, delta, d, thr)
    elif used == "reference":
        raw = run_reference(ctrl, delta, d, thr)
    else:
        raw = run_batch(ctrl, np.array([ctrl.beta]), [delta], d[None], np.array([thr]))
    return _trajectory(raw, d, thr, ctrl.beta, used)


def _trajectory(raw: dict[str, Any], d: np.ndarray, thr: float, beta: float,
                engine: str) -> Trajectory:
    r = finish_run(raw, 0)
    div = r["diverged_at"] is not None
    avg = math.inf if div else float(np.sum(r["cost"]) / (d.shape[0] - 1))
    frozen = {key: read_only(r[key], copy=False) for key in ("x", "u", "w", "M", "cost")}
    return Trajectory(
        states=frozen["x"], inputs=frozen["u"], w_hat=frozen["w"], gains=frozen["M"],
        disturbance=read_only(d, copy=False), cost=frozen["cost"], average_cost=avg,
        diverged=div, diverged_at=r["diverged_at"], divergence_threshold=thr,
        projection_steps=r["active"],
        beta=beta, engine=engine,
    )


def beta_sweep(
    controller: OCOController | Mapping[str, Any],
    betas: Any,
    *,
    plants: Mapping[str, Any] | None = None,
    disturbance: Any = "step",
    T: int | None = None,
    seed: int | np.random.Generator | None = None,
    divergence_threshold: float = DIVERGENCE_THRESHOLD,
    progress: bool = False,
) -> BetaSweep:
    """Simulate every (plant, β) pair as one vectorised batch (one Python loop over time).

    Parameters
    ----------
    controller : OCOController, mapping or filtered protocol controller
        Controller; its ``beta`` is replaced by each value of ``betas`` (its ``M0`` is projected
        onto each ball). A protocol controller needs a ``beta`` and ``replace(beta=...)``, as a
        :class:`~robust_oco_cert.safety_filter.FilteredController` has; its runs are simulated
        one after the other.
    betas : array_like of float
        β values (``≥ 0``, ``inf`` allowed).
    plants : mapping of str to system or None, optional
        Named uncertainties ``Δ`` (``None`` = perfect model); default ``{"perfect": None}``.
        For the paper: ``{"perfect": None, "imperfect": example.Delta}``.
    disturbance, T, seed, divergence_threshold
        As in :func:`simulate`; the same disturbance drives every run.
    progress : bool, optional
        Print a progress bar on stderr.

    Returns
    -------
    BetaSweep

    Examples
    --------
    >>> c = OCOController((0.9, 0.1), 0.15, H=1, eta=5e-4, Q=1.0, R=0.1)
    >>> sw = beta_sweep(c, [0.0, 1.0], T=200)
    >>> sw.average_cost.shape, bool(sw.diverged.any())
    ((1, 2), False)
    """
    ctrl = _resolve_controller(controller)
    try:
        if np.iscomplexobj(betas):
            raise TypeError("complex")
        b = np.array(betas, dtype=float).ravel()
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(f"betas must be an array of numbers (real); found {betas!r}") from exc
    if b.size == 0:
        raise InputError("betas must contain at least one value")
    if np.any(np.isnan(b)) or np.any(b < 0):
        raise InputError(f"betas must be >= 0 (inf allowed) and not NaN; found {b.tolist()}")
    if plants is not None and not isinstance(plants, Mapping):
        raise InputError(
            f"plants must be a mapping name -> Delta (or None); found {type(plants).__name__}"
        )
    if not isinstance(progress, bool):
        raise InputError(f"progress must be True or False; found {progress!r}")
    plants = {"perfect": None} if plants is None else dict(plants)
    if not plants:
        raise InputError("plants must name at least one plant")
    names = tuple(str(k) for k in plants)
    deltas = [_resolve_delta(v, ctrl.nu, f"plants[{k!r}]", _plant_dt(ctrl))
              for k, v in plants.items()]
    d = resolve_disturbance(disturbance, T, ctrl.nu, seed)
    thr = _check_threshold(divergence_threshold) * max(1.0, float(np.max(np.abs(d))))
    nP, nB = len(names), b.size
    run_beta = np.tile(b, nP)
    run_delta = [deltas[i] for i in range(nP) for _ in range(nB)]
    nb = nP * nB
    if isinstance(ctrl, OCOController):
        raw = run_batch(
            ctrl, run_beta, run_delta, np.broadcast_to(d, (nb,) + d.shape), np.full(nb, thr),
            progress=progress,
        )
    else:
        raw = run_protocol_sweep(ctrl, run_beta, run_delta, d, thr)
    N = raw["N"]
    k = raw["diverged_at"]
    cost = raw["cost"].copy()
    X, U, Ms = raw["x"], raw["u"], raw["M"]
    peak, peak_u = np.empty(nb), np.empty(nb)
    gmax = np.empty(nb)
    for i in range(nb):
        stop = N if k[i] < 0 else k[i]
        cost[i, stop:] = np.nan
        peak[i] = float(np.abs(X[i, :stop]).max()) if stop else 0.0
        peak_u[i] = float(np.abs(U[i, :stop]).max()) if stop else 0.0
        gmax[i] = float(np.abs(Ms[i, :stop]).sum(axis=2).max()) if stop else 0.0
    avg = np.where(k < 0, np.nansum(cost, axis=1) / (N - 1), np.inf)
    shape = (nP, nB)
    fields = {
        "average_cost": avg, "diverged": k >= 0, "diverged_at": k.copy(), "peak_state": peak,
        "peak_input": peak_u, "max_gain_norm": gmax, "projection_steps": raw["active"].copy(),
        "divergence_threshold": np.full(nB * nP, thr),
    }
    return BetaSweep(
        betas=read_only(b, dtype=None), plants=names,
        cost=read_only(cost.reshape(shape + (N,)), copy=False),
        **{key: read_only(value.reshape(shape), copy=False) for key, value in fields.items()},
    )
