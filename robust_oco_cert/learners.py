"""The controller protocol, and adaptive FIR learners that follow it (RLS, normalised LMS).

Every disturbance-action controller of the toolkit applies, on top of the baseline,

    u_t = −K x_t + M_t W_t,   W_t = [ŵ_t; ŵ_{t−1}; …; ŵ_{t−H+1}] ∈ R^{nx·H}   (eq. oco-control)

with ``ŵ`` the output of the estimator ``E(z)`` and ``M_t ∈ R^{nu × nx·H}`` FIR coefficients
chosen online. What differs between controllers is only how ``M_t`` is chosen, and that is the
protocol :class:`DisturbanceController`:

``propose(history) -> M_t``
    the coefficients for the step whose newest estimate is ``history[-1] = ŵ_t``; ``history``
    holds the last ``2H + 1`` estimates, oldest first (zeros before the start);
``adapt(history, applied)``
    learn from the step just finished: called at the start of step ``t ≥ 1``, before
    ``propose``, with the coefficients ``applied`` at ``t − 1`` (after any safety filter) and the
    same ``history``, so ``history[:-1]`` is the window of step ``t − 1`` and ``history[-1]``
    its outcome;
``reset()``
    forget everything learned.

The simulator (:func:`robust_oco_cert.simulate.simulate`, :func:`~robust_oco_cert.simulate.
beta_sweep`) owns the true plant ``G (I + Δ)``, the estimator and the baseline, and calls these
three methods; a controller never sees the plant. :class:`~robust_oco_cert.oco.OCOController`
follows the protocol, and so does a :class:`~robust_oco_cert.safety_filter.SafetyFilter` wrapped
around any of them.

Learners. Both fit the FIR predictor of the estimated input disturbance ``d̂_{t−1} = B⁺ ŵ_t``
(with the one-step estimator and an exact model ``ŵ_t = B d_{t−1}``, so ``d̂ = d``) from the
window ``W_{t−1}``, and apply its negative to cancel the next disturbance
(adaptive FIR disturbance rejection, AFDR)::

    d̂_{t−1} ≈ Θ W_{t−1}     ⇒     M_t = −Θ_t,  u^{oco}_t = −Θ_t W_t ≈ −d_t.

:class:`RLSController`, exponentially weighted recursive least squares with forgetting factor
``λ`` and initial covariance ``P_0 = p_0 I``: with ``φ = W_{t−1}``, ``y = d̂_{t−1}``::

    k = P φ / (λ + φᵀ P φ),   Θ ← Θ + (y − Θ φ) kᵀ,   P ← (P − k φᵀ P) / λ,

which minimises ``Σ_s λ^{t−s} ‖y_s − Θ φ_s‖² + λ^t ‖Θ‖_F² / p_0`` exactly at every step.
:class:`LMSController`, normalised LMS with step ``μ`` and regulariser ``ε``:
``Θ ← Θ + μ (y − Θ φ) φᵀ / (ε + φᵀ φ)``.

Unlike the OCO controller, neither has a constraint: with model error their gains can leave
every certified set and the loop can diverge. :class:`~robust_oco_cert.safety_filter.SafetyFilter`
is the remedy.

References
----------
.. [1] S. Haykin, *Adaptive Filter Theory*, 5th ed., Pearson, 2014 (RLS ch. 10, NLMS ch. 7).
.. [2] J. Lai, P. Seiler, "Safety Filter for Robust Disturbance Rejection via Online
   Optimization", arXiv:2411.09582.
"""

from __future__ import annotations

import math
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ._validation import as_matrix, check_positive
from .exceptions import DimensionError, InputError
from .loop_components import Baseline, Estimator, as_baseline, baseline_loop
from .systems import as_plant

__all__ = [
    "DisturbanceController",
    "FIRController",
    "LMSController",
    "RLSController",
]

#: Largest FIR length accepted by the learners (the RLS covariance is (nx H)^2).
MAX_H = 4096


@runtime_checkable
class DisturbanceController(Protocol):
    """What the simulator needs from a disturbance-action controller (module docstring).

    Attributes ``A``, ``B`` (nominal plant), ``baseline``, ``estimator``, ``H``, ``nx``, ``nu``,
    ``Q``, ``R`` (the weights of the reported per-step cost) and the three methods.
    """

    A: np.ndarray
    B: np.ndarray
    H: int
    nx: int
    nu: int
    Q: np.ndarray
    R: np.ndarray

    @property
    def baseline(self) -> Baseline: ...  # noqa: D102

    @property
    def estimator(self) -> Estimator: ...  # noqa: D102

    def reset(self) -> None: ...  # noqa: D102

    def propose(self, history: np.ndarray) -> np.ndarray: ...  # noqa: D102

    def adapt(self, history: np.ndarray, applied: np.ndarray) -> None: ...  # noqa: D102


def check_step(history: Any, applied: Any, nx: int, nu: int, H: int
               ) -> tuple[np.ndarray, np.ndarray]:
    """Return ``history`` and ``applied`` of :meth:`DisturbanceController.adapt` as checked arrays.

    ``history`` must be finite with shape ``(L, nx)``, ``L ≥ 2H + 1``, and ``applied`` finite
    with shape ``(nu, nx H)``.

    Raises
    ------
    DimensionError
        On a wrong shape.
    InputError
        On a NaN or infinite entry.
    """
    h, a = np.asarray(history, dtype=float), np.asarray(applied, dtype=float)
    if h.ndim != 2 or h.shape[1] != nx or h.shape[0] < 2 * H + 1:
        raise DimensionError(f"history must have shape (L, {nx}) with L >= 2 H + 1 = {2 * H + 1} "
                             f"(the last estimates, oldest first); found {h.shape}")
    if a.shape != (nu, nx * H):
        raise DimensionError(f"applied must have shape ({nu}, {nx * H}); found {a.shape}")
    for name, v in (("history", h), ("applied", a)):
        if not np.isfinite(v).all():
            raise InputError(f"{name} must be finite; found NaN or inf")
    return h, a


def window(history: np.ndarray, H: int, lag: int = 0) -> np.ndarray:
    """Stacked window ``W_{t−lag} = [ŵ_{t−lag}; …; ŵ_{t−lag−H+1}]`` from a history (oldest first).

    Examples
    --------
    >>> window(np.arange(5.0)[:, None], 2), window(np.arange(5.0)[:, None], 2, lag=1)
    (array([4., 3.]), array([3., 2.]))
    """
    stop = history.shape[0] - lag
    return history[stop - H:stop][::-1].reshape(-1)


class FIRController:
    """Base class for a disturbance-action controller: plant, baseline, estimator and ``H``.

    Subclass it and override :meth:`propose` (and :meth:`adapt`, :meth:`reset`) to run your own
    learner through the simulator; the base proposes ``M_t = 0`` (pure baseline).

    Parameters
    ----------
    plant : tuple (A, B), DiscreteSystem, StateSpace or dlti
        Nominal plant ``x+ = A x + B v`` (:func:`robust_oco_cert.systems.as_plant`).
    K : array_like or system
        Baseline: a static gain or an LTI ``K(z)``
        (:func:`robust_oco_cert.loop_components.as_baseline`); the loop of plant and baseline
        must be stable.
    H : int
        FIR length ``H ≥ 1``.
    estimator : Estimator, optional
        ``E(z)``; default the one-step reconstruction (eq. what). It must not feed ``u_t``
        through (``De2 = 0``), so that ``ŵ_t`` is known before ``M_t`` is chosen.
    Q, R : array_like, optional
        Weights of the per-step cost the simulator reports; default identities.

    Raises
    ------
    InputError
        For ``H < 1``, an estimator with ``De2 ≠ 0``, or bad weights.
    NotStabilizingError
        If the baseline does not stabilise the plant.

    Examples
    --------
    >>> c = FIRController((0.9, 0.25), 0.15, H=3)
    >>> c.propose(np.zeros((7, 1)))
    array([[0., 0., 0.]])
    """

    def __init__(
        self, plant: Any, K: Any, *, H: int, estimator: Estimator | None = None,
        Q: Any = None, R: Any = None,
    ) -> None:
        P = as_plant(plant)
        self.A, self.B, self.dt = P.A, P.B, P.dt
        self.nx, self.nu = P.A.shape[0], P.B.shape[1]
        if isinstance(H, bool) or not isinstance(H, int | np.integer) or not 1 <= H <= MAX_H:
            raise InputError(f"H must be an integer in [1, {MAX_H}]; found {H!r}")
        self.H = int(H)
        self._baseline = as_baseline(K, nx=self.nx, nu=self.nu)
        baseline_loop(self.A, self.B, self._baseline)
        est = Estimator.one_step(P) if estimator is None else estimator
        if not isinstance(est, Estimator):
            raise InputError(f"estimator must be an Estimator or None; found {type(est).__name__}")
        est.check_dimensions(self.nx, self.nu)
        if np.any(est.De2):
            raise InputError(
                "the estimator feeds u_t through (De2 != 0), so w_hat_t is not known before the "
                "gains are chosen; use an estimator with De2 = 0 (OCOController solves this case)"
            )
        self._estimator = est
        self.Q = np.eye(self.nx) if Q is None else as_matrix(Q, "Q", shape=(self.nx, self.nx))
        self.R = np.eye(self.nu) if R is None else as_matrix(R, "R", shape=(self.nu, self.nu))

    @property
    def baseline(self) -> Baseline:
        """The baseline controller (``u = −y_K``)."""
        return self._baseline

    @property
    def estimator(self) -> Estimator:
        """The estimator ``E(z)``."""
        return self._estimator

    @property
    def shape(self) -> tuple[int, int]:
        """Shape ``(nu, nx·H)`` of the coefficients ``M_t``."""
        return self.nu, self.nx * self.H

    @property
    def beta(self) -> float:
        """Bound on ``‖M_t‖``: 0 for the base (``M_t = 0``), ``inf`` once overridden.

        A subclass that overrides :meth:`propose` (the learners) has no bound.
        """
        return 0.0 if type(self).propose is FIRController.propose else math.inf

    def reset(self) -> None:
        """Forget everything learned (the base has nothing to forget)."""

    def propose(self, history: np.ndarray) -> np.ndarray:
        """Coefficients ``M_t`` for the step with newest estimate ``history[-1]`` (zeros here)."""
        return np.zeros(self.shape)

    def adapt(self, history: np.ndarray, applied: np.ndarray) -> None:
        """Learn from the step that applied ``applied`` (nothing here)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(nx={self.nx}, nu={self.nu}, H={self.H})"


class _FIRPredictor(FIRController):
    """Shared part of the AFDR learners: regressor, target and ``M_t = −Θ_t``."""

    def __init__(self, plant: Any, K: Any, *, H: int, **options: Any) -> None:
        super().__init__(plant, K, H=H, **options)
        self._Bpinv = np.linalg.pinv(self.B)  # d̂ = B⁺ ŵ
        self.reset()

    def reset(self) -> None:
        """Zero coefficients."""
        self._theta = np.zeros(self.shape)

    @property
    def theta(self) -> np.ndarray:
        """The predictor ``Θ_t`` (a copy); the proposed gains are ``−Θ_t``."""
        return self._theta.copy()

    def propose(self, history: np.ndarray) -> np.ndarray:
        """``M_t = −Θ_t`` (module docstring)."""
        return -self._theta

    def adapt(self, history: np.ndarray, applied: np.ndarray) -> None:
        """One update of ``Θ`` with ``φ = W_{t−1}``, ``y = B⁺ ŵ_t`` (module docstring)."""
        history, _ = check_step(history, applied, self.nx, self.nu, self.H)
        self._update(window(history, self.H, lag=1), self._Bpinv @ history[-1])

    def _update(self, phi: np.ndarray, y: np.ndarray) -> None:
        raise NotImplementedError


class RLSController(_FIRPredictor):
    """Adaptive FIR disturbance rejection by recursive least squares (module docstring).

    Parameters
    ----------
    plant, K, H, estimator, Q, R
        As in :class:`FIRController`.
    forgetting : float, optional
        Forgetting factor ``λ ∈ (0, 1]`` (default 1: no forgetting).
    initial_covariance : float, optional
        ``p_0 > 0`` in ``P_0 = p_0 I`` (default 1e3): the regularisation ``‖Θ‖_F² / p_0``.

    Examples
    --------
    On a constant disturbance ``d = 2`` (``ŵ = 0.25 · 2``) RLS learns ``Θ = 1/B = 4`` at once:

    >>> c = RLSController((0.9, 0.25), 0.15, H=1, initial_covariance=1e6)
    >>> c.adapt(np.array([[0.5], [0.5], [0.5]]), np.zeros((1, 1)))
    >>> round(float(c.theta[0, 0]), 4)
    4.0
    """

    def __init__(
        self, plant: Any, K: Any, *, H: int, forgetting: float = 1.0,
        initial_covariance: float = 1e3, **options: Any,
    ) -> None:
        lam = check_positive(forgetting, "forgetting")
        if lam > 1.0:
            raise InputError(f"forgetting must be in (0, 1]; found {lam!r}")
        self.forgetting = lam
        self.initial_covariance = check_positive(initial_covariance, "initial_covariance")
        super().__init__(plant, K, H=H, **options)

    def reset(self) -> None:
        """Zero coefficients and ``P = p_0 I``."""
        super().reset()
        self._P = self.initial_covariance * np.eye(self.nx * self.H)

    @property
    def covariance(self) -> np.ndarray:
        """The RLS matrix ``P_t`` (a copy)."""
        return self._P.copy()

    def _update(self, phi: np.ndarray, y: np.ndarray) -> None:
        Pphi = self._P @ phi
        k = Pphi / (self.forgetting + phi @ Pphi)
        self._theta += np.outer(y - self._theta @ phi, k)
        self._P = (self._P - np.outer(k, Pphi)) / self.forgetting

    def __repr__(self) -> str:
        return (f"RLSController(nx={self.nx}, nu={self.nu}, H={self.H}, forgetting="
                f"{self.forgetting:g}, initial_covariance={self.initial_covariance:g})")


class LMSController(_FIRPredictor):
    """Adaptive FIR disturbance rejection by normalised LMS (module docstring).

    Parameters
    ----------
    plant, K, H, estimator, Q, R
        As in :class:`FIRController`.
    step : float, optional
        ``μ ∈ (0, 2)`` (default 0.5); NLMS is mean-square stable for ``0 < μ < 2``.
    eps : float, optional
        Regulariser ``ε > 0`` of the normalisation (default 1e-9).

    Examples
    --------
    >>> c = LMSController((0.9, 0.25), 0.15, H=1, step=1.0, eps=1e-12)
    >>> c.adapt(np.array([[0.5], [0.5], [0.5]]), np.zeros((1, 1)))
    >>> round(float(c.theta[0, 0]), 6)   # mu = 1 fits the last sample exactly
    4.0
    """

    def __init__(
        self, plant: Any, K: Any, *, H: int, step: float = 0.5, eps: float = 1e-9,
        **options: Any,
    ) -> None:
        mu = check_positive(step, "step")
        if mu >= 2.0:
            raise InputError(f"step must be in (0, 2) for normalised LMS; found {mu!r}")
        self.step, self.eps = mu, check_positive(eps, "eps")
        super().__init__(plant, K, H=H, **options)

    def _update(self, phi: np.ndarray, y: np.ndarray) -> None:
        e = y - self._theta @ phi
        self._theta += np.outer(e, (self.step / (self.eps + phi @ phi)) * phi)

    def __repr__(self) -> str:
        return (f"LMSController(nx={self.nx}, nu={self.nu}, H={self.H}, step={self.step:g}, "
                f"eps={self.eps:g})")


def run_closed_loop(
    controller: DisturbanceController, delta: Any, d: np.ndarray, threshold: float
) -> dict[str, Any]:
    """Run a protocol controller in the true loop ``G (I + Δ)`` (the simulator's protocol engine).

    The loop of :mod:`robust_oco_cert.simulate` step by step: measure ``x_t``, form ``ŵ_t``,
    ``adapt`` (from ``t = 1``), ``propose``, apply ``u_t = −y_K,t + M_t W_t``, advance estimator,
    baseline, uncertainty and plant. Runs on a deep copy of ``controller`` after ``reset()``, so
    the caller's object is not changed. ``delta`` is a ``DiscreteSystem`` or ``None``; ``d`` has
    shape ``(N, nu)``. Returns the engines' raw record (one run), stopped at the first step with
    a non-finite or too large ``x_t`` or ``u_t``.
    """
    import copy

    c = copy.deepcopy(controller)
    c.reset()
    A, B, E, S = c.A, c.B, c.estimator, c.baseline.system
    N, nu = d.shape
    nx, H = c.nx, c.H
    shape = (nu, nx * H)
    X, U, Wh = np.full((N, nx), np.nan), np.full((N, nu), np.nan), np.full((N, nx), np.nan)
    Ms, C = np.full((N,) + shape, np.nan), np.full(N, np.nan)
    x, xe, xk = np.zeros(nx), np.zeros(E.nstates), np.zeros(S.nstates)
    xd = np.zeros(0 if delta is None else delta.nstates)
    hist = np.zeros((2 * H + 1, nx))
    applied: np.ndarray | None = None
    diverged_at = -1
    with np.errstate(over="ignore", invalid="ignore"):
        for t in range(N):
            w = E.Ce @ xe + E.De1 @ x
            if not np.isfinite(w).all():  # the loop overflowed: adapt would get no estimate
                diverged_at = t
                break
            hist = np.concatenate((hist[1:], w[None]))
            if applied is not None:
                c.adapt(hist, applied)
            M = np.array(c.propose(hist), dtype=float)
            if M.shape != shape:
                raise InputError(f"propose() must return coefficients of shape {shape}; "
                                 f"found {M.shape}")
            u = M @ window(hist, H) - (S.C @ xk + S.D @ x)
            if not (np.all(np.isfinite(u)) and max(np.abs(x).max(), np.abs(u).max())
                    <= threshold):
                diverged_at = t
                break
            X[t], U[t], Wh[t], Ms[t] = x, u, w, M
            C[t] = x @ c.Q @ x + u @ c.R @ u
            applied = M
            xe = E.Ae @ xe + E.Be1 @ x + E.Be2 @ u
            xk = S.A @ xk + S.B @ x
            p = u + d[t]
            q = np.zeros(nu)
            if delta is not None:
                q = delta.C @ xd + delta.D @ p
                xd = delta.A @ xd + delta.B @ p
            x = A @ x + B @ (p + q)
    return {
        "x": X[None], "u": U[None], "w": Wh[None], "M": Ms[None], "cost": C[None],
        "diverged_at": np.array([diverged_at]),
        "active": np.array([int(getattr(c, "active_steps", 0))]), "N": N,
    }
