"""The OCO (disturbance-action) controller with OPGD on the ideal cost (paper Sections II-C, IV).

The controller of eq. (oco-control) applies

    u_t = -K x_t + Σ_{i=0}^{H-1} M_t^[i] ŵ_{t-i},        M_t = [M_t^[0] … M_t^[H-1]] ∈ R^{nu × nx·H}

or, with an LTI baseline ``K(z) = (A_K, B_K, C_K, D_K)`` acting on ``x`` (the
paper notes its results extend to it), ``u_t = −y_K,t + Σ_i M_t^[i] ŵ_{t−i}`` with
``x_K,t+1 = A_K x_K,t + B_K x_t``, ``y_K,t = C_K x_K,t + D_K x_t``, ``x_K,0 = 0``. A static gain
is the case without controller states (``D_K = K``) and runs exactly the static-gain code.

where ``ŵ`` is the output of the estimator ``E(z)`` of eq. (estimator) — by default the one-step
reconstruction ``ŵ_t = x_t − A x_{t−1} − B u_{t−1}`` of eq. (what), with ``u_{t−1}`` the input
*actually applied* at the previous step. After applying ``u_t`` the gains take one
projected gradient step on the ideal cost ``g`` (eq. projection)::

    M_{t+1} = Π_𝓜(M_t − η ∇g(M_t)),      𝓜 = {M : ‖M‖_{∞→∞} ≤ β}   (eq. constraint-set)

The ideal cost ``g``, its two index conventions (``ideal_index``) and its exact gradient are
documented, and implemented, in :mod:`robust_oco_cert.opgd`; ``Φ`` there is the loop that
:func:`~robust_oco_cert.lft.build_lft` checks for stability, and the same check (and
:class:`NotStabilizingError`) is used here.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._json import json_float
from ._validation import (
    as_matrix,
    check_count,
    check_nonnegative,
    check_options,
    check_positive,
    read_only,
)
from .exceptions import DimensionError, InputError, NumericalError
from .learners import check_step
from .loop_components import Baseline, Estimator, as_baseline, baseline_loop
from .opgd import (
    closed_loop_matrices,
    gradient_map,
    ideal_gradient,
    ideal_rollout,
    oco_update,
)
from .projections import (
    PROJECTIONS,
    check_licence,
    constraint_from_certificate,
    gain_norm,
    project,
    projection_for,
)
from .systems import DiscreteSystem, as_plant

__all__ = ["IDEAL_INDICES", "OCOController", "oco_update"]

#: Accepted values of ``ideal_index`` (see the module docstring).
IDEAL_INDICES: tuple[str, ...] = ("consistent", "paper")

#: Largest learning horizon accepted (the gradient costs O(H^2) per step).
MAX_H = 100_000

#: Relative tolerance of the symmetry and semidefiniteness checks on ``Q`` and ``R``.
_SYM_RTOL = 1e-10


def _check_weight(value: Any, name: str, n: int, *, definite: bool) -> np.ndarray:
    W = as_matrix(value, name, shape=(n, n))
    scale = max(1.0, float(np.max(np.abs(W))))
    if not np.allclose(W, W.T, rtol=0.0, atol=_SYM_RTOL * scale):
        raise InputError(f"{name} must be symmetric; found {W.tolist()}")
    W = 0.5 * (W + W.T)
    lam = float(np.min(np.linalg.eigvalsh(W)))
    if definite and not lam > 0.0:
        raise InputError(f"{name} must be positive definite; its smallest eigenvalue is {lam:.6g}")
    if not definite and lam < -_SYM_RTOL * scale:
        raise InputError(
            f"{name} must be positive semidefinite; its smallest eigenvalue is {lam:.6g}"
        )
    return W


def _is_system(K: Any) -> bool:
    mod = type(K).__module__
    return isinstance(K, Baseline | DiscreteSystem) or mod.startswith(("control", "scipy.signal"))


def _resolve_baseline(K: Any, nx: int, nu: int) -> tuple[np.ndarray | None, Baseline | None]:
    """Return ``(K, None)`` for a static gain, ``(None, baseline)`` for an LTI ``K(z)``.

    Matrices, lists and scalars are static gains (read exactly as before ``K(z)`` was
    supported). A :class:`Baseline`, a system, or a tuple ``(A, B, C, D)`` / ``(num, den)`` is
    read by :func:`~robust_oco_cert.loop_components.as_baseline`; a tuple that already has the shape
    ``(nu, nx)`` of a gain matrix stays a gain. A system without states is a static gain: its
    feedthrough is used, so the controller is the same object as for the matrix.
    """
    if not _is_system(K):
        if not (isinstance(K, tuple) and len(K) in (2, 4)):
            return as_matrix(K, "K", shape=(nu, nx)), None
        try:
            return as_matrix(K, "K", shape=(nu, nx)), None
        except (InputError, DimensionError):
            pass
    base = as_baseline(K, nx=nx, nu=nu)
    if base.is_static:
        return np.array(base.system.D, dtype=float, copy=True), None
    return None, base


class OCOController:
    """Disturbance-action OCO controller, eq. (oco-control), learning by OPGD on the ideal cost.

    The object holds the (read-only) parameters and, for online use, a running state advanced by
    :meth:`step`. :func:`robust_oco_cert.simulate.simulate` uses only the parameters and never
    touches the running state.

    Parameters
    ----------
    plant : tuple (A, B), DiscreteSystem, python-control StateSpace or scipy dlti
        Nominal plant ``x_{t+1} = A x_t + B v_t`` (eq. nominal-plant) whose output is its state
        (:func:`~robust_oco_cert.systems.as_plant`); in a tuple, scalars are accepted for
        ``nx = nu = 1``.
    K : array_like or system
        Baseline controller. A static gain, ``u_base = -K x`` (eq. baseline), shape
        ``(nu, nx)`` (``A − BK`` must be Schur stable); or an LTI ``K(z)`` acting on ``x`` in any
        form :func:`~robust_oco_cert.loop_components.as_baseline` accepts (a
        :class:`~robust_oco_cert.systems.DiscreteSystem`, a
        :class:`~robust_oco_cert.loop_components.Baseline`, a tuple ``(A_K, B_K, C_K, D_K)``, a
        python-control or scipy discrete system), giving ``u_base = −y_K = −(C_K x_K + D_K x)``;
        the closed loop of plant and ``K(z)`` must be Schur stable. Matrices, lists and scalars
        are always gains; a tuple with the shape ``(nu, nx)`` of a gain is a gain; a system
        without states is its feedthrough gain.
    H : int
        Learning horizon (FIR length), ``H ≥ 1``.
    eta : float
        Learning rate ``η > 0`` (eq. projection).
    Q, R : array_like
        Cost weights of eq. (per-step): ``Q = Qᵀ ⪰ 0`` (``nx × nx``), ``R = Rᵀ ≻ 0`` (``nu × nu``).
    beta : float, optional
        Radius of 𝓜 (eq. constraint-set), ``β ≥ 0``; ``inf`` (default) is U-OCO, ``0`` freezes
        the gains at zero (pure state feedback).
    projection : {"exact", "cvxpy", "radial", "spectral"}, optional
        How ``Π_𝓜`` is computed (:data:`robust_oco_cert.projections.PROJECTIONS`): onto the
        ball ``‖M‖_{∞→∞} ≤ β`` the Frobenius-nearest point (default), the same by Clarabel, or
        the paper's radial rescaling (eq. projection-explicit); ``"spectral"`` onto the
        spectral-norm ball ``‖M‖_2 ≤ β`` (the per-step bound of an ℓ2 certificate, see
        :meth:`from_certificate`).
    estimator : Estimator, optional
        General estimator ``E(z)`` of eq. (estimator); default the one-step reconstruction
        ``Estimator.one_step(plant)`` (eq. what). A 6-tuple ``(Ae, Be1, Be2, Ce, De1, De2)`` is
        also accepted. With ``De2 ≠ 0`` the control law is implicit in ``u_t`` and is solved
        exactly each step (``(I − M^[0] De2) u_t = …``).
    ideal_index : {"consistent", "paper"}, optional
        Disturbance term in the ideal state recursion: ``ŵ_τ`` (default) or ``ŵ_{τ−1}`` as
        printed in eq. (xideal). See the module docstring for the exact difference.
    M0 : array_like, optional
        Initial gains ``M_0``, shape ``(nu, nx·H)``; default zeros. Projected onto 𝓜 once.
    learn : bool, optional
        ``False`` freezes the gains at ``Π_𝓜(M0)`` (an LTI controller; used to test the simulator
        against the closed-loop impulse response).

    Raises
    ------
    InputError
        For ``H < 1`` or non-integer, ``eta ≤ 0``, ``beta < 0`` or NaN, ``Q`` not symmetric PSD,
        ``R`` not symmetric PD, unknown ``projection``/``ideal_index``, non-finite entries.
    DimensionError
        For inconsistent shapes (the message names the argument, expected and found shape).
    NotStabilizingError
        If ``A − BK`` (for ``K(z)``: the closed loop ``Φ`` of plant and controller, module
        docstring) has an eigenvalue of modulus ``≥ 1 − 1e-12`` (named in the message).
    UnstableSystemError
        If the estimator's ``Ae`` is not Schur stable.

    Examples
    --------
    >>> c = OCOController((0.9, 0.1), 0.15, H=1, eta=5e-4, Q=1.0, R=0.1, beta=1.5)
    >>> c.H, c.beta, c.projection
    (1, 1.5, 'exact')

    With ``M = 0`` and ``ŵ_{t−1} = ŵ_t = 1``: ``x̃_t = 1``, ``ũ_t = −0.15``, and
    ``∇g = 2 (R ũ_t ŵ_t + B (Q x̃_t − K R ũ_t) ŵ_{t−1}) = 2 (−0.015 + 0.1 · 1.00225)``:

    >>> round(float(c.ideal_gradient([[0.0]], [[1.0], [1.0]])[0, 0]), 10)
    0.17045

    An LTI baseline ``K(z) = 0.075 / (z − 0.5)`` (DC gain 0.15) as a state-space system; with
    ``H = 1`` and ``x̃_K = 0`` at ``t − 1`` the controller state is still zero at ``t``, so here
    ``ũ_t = −D_K x̃_t = 0``:

    >>> from robust_oco_cert import DiscreteSystem
    >>> cz = OCOController((0.9, 0.1), DiscreteSystem([[0.5]], [[0.5]], [[0.15]], [[0.0]]),
    ...                    H=1, eta=5e-4, Q=1.0, R=0.1)
    >>> cz.is_static, cz.nk
    (False, 1)
    >>> round(float(cz.ideal_gradient([[0.0]], [[1.0], [1.0]])[0, 0]), 10)   # 2 (0 + 0.1 * 1)
    0.2
    """

    def __init__(
        self,
        plant: Any,
        K: Any,
        *,
        H: int,
        eta: float,
        Q: Any,
        R: Any,
        beta: float = math.inf,
        projection: str = "exact",
        estimator: Estimator | tuple[Any, ...] | None = None,
        ideal_index: str = "consistent",
        M0: Any = None,
        learn: bool = True,
    ) -> None:
        G = as_plant(plant)
        A_, B_ = np.array(G.A), np.array(G.B)
        nx, nu = B_.shape
        K_, base = _resolve_baseline(K, nx, nu)
        self._H = check_count(H, "H", minimum=1, maximum=MAX_H)
        self._eta = check_positive(eta, "eta")
        self._Q = _check_weight(Q, "Q", nx, definite=False)
        self._R = _check_weight(R, "R", nu, definite=True)
        self._beta = check_nonnegative(beta, "beta", allow_inf=True)
        self._projection = check_options(projection, "projection", tuple(PROJECTIONS))
        self._ideal_index = check_options(ideal_index, "ideal_index", IDEAL_INDICES)
        if not isinstance(learn, bool):
            raise InputError(f"learn must be True or False; found {learn!r}")
        self._learn = learn
        if estimator is None:
            est = Estimator.one_step(G)
        elif isinstance(estimator, Estimator):
            est = estimator
        elif isinstance(estimator, tuple) and len(estimator) == 6:
            est = Estimator(*estimator)
        else:
            raise InputError(
                "estimator must be an Estimator, a 6-tuple (Ae, Be1, Be2, Ce, De1, De2) or None; "
                f"found {type(estimator).__name__}"
            )
        est.check_dimensions(nx, nu)
        self._estimator = est
        # the loop build_lft checks: A - B K, or [[A - B DK, -B CK], [BK, AK]] for K(z)
        Acl = baseline_loop(A_, B_, as_baseline(K_, nx=nx, nu=nu) if base is None else base)
        for arr in (A_, B_) if K_ is None else (A_, B_, K_):
            arr.setflags(write=False)
        self._A, self._B, self._K = A_, B_, K_
        self._base = base
        self._nx, self._nu = nx, nu
        self._dt = G.dt
        self._nk = 0 if base is None else base.nstates
        self._G, self._Apow, self._Gu, self._Fu = closed_loop_matrices(
            A_, B_, K_, None if base is None else base.system, Acl, self._H)
        self._Kz = None if base is None else tuple(
            read_only(m) for m in (base.system.A, base.system.B, base.system.C, base.system.D))
        for arr in (self._Q, self._R, self._Apow, self._G):
            arr.setflags(write=False)
        self._Gmap = gradient_map(self._G, self._Apow, self.baseline_gain_matrices,
                                  self.baseline_disturbance_matrices, self._Q, self._R)
        self._Gmap.setflags(write=False)
        shape = (nu, nx * self._H)
        if M0 is None:
            M0_ = np.zeros(shape)
        else:
            M0_ = as_matrix(M0, "M0", shape=shape)
        self._M0 = self.project(M0_)
        self._M0.setflags(write=False)
        M0_.setflags(write=False)
        self._kwargs: dict[str, Any] = {
            "plant": (A_, B_), "K": K_ if base is None else base, "H": self._H,
            "eta": self._eta, "Q": self._Q, "R": self._R, "beta": self._beta,
            "projection": self._projection,
            "estimator": est, "ideal_index": self._ideal_index, "M0": M0_,
            "learn": self._learn,
        }
        self.reset()

    # ---------------------------------------------------------------------------------------
    # parameters
    # ---------------------------------------------------------------------------------------
    @property
    def A(self) -> np.ndarray:
        """Nominal state matrix ``A`` (read-only)."""
        return self._A

    @property
    def B(self) -> np.ndarray:
        """Nominal input matrix ``B`` (read-only)."""
        return self._B

    @property
    def K(self) -> np.ndarray:
        """Static baseline gain ``K`` (read-only).

        Raises :class:`InputError` when the baseline is an LTI ``K(z)`` (see :attr:`baseline`).
        """
        if self._K is None:
            raise InputError(
                "the baseline is an LTI K(z) with "
                f"{self._nk} state(s), not a static gain; use OCOController.baseline"
            )
        return self._K

    @property
    def baseline(self) -> Baseline:
        """The baseline controller (``u = −y_K``).

        A :class:`~robust_oco_cert.loop_components.Baseline`; for a static gain, a system
        without states and feedthrough ``K``.
        """
        if self._base is None:
            n = self._nx
            return Baseline(DiscreteSystem(np.zeros((0, 0)), np.zeros((0, n)),
                                           np.zeros((self._nu, 0)), self._K))
        return self._base

    @property
    def is_static(self) -> bool:
        """Whether the baseline is a static gain (no controller states)."""
        return self._base is None

    @property
    def nk(self) -> int:
        """Number of baseline-controller states (0 for a static gain)."""
        return self._nk

    @property
    def Q(self) -> np.ndarray:
        """State weight ``Q`` (read-only)."""
        return self._Q

    @property
    def R(self) -> np.ndarray:
        """Input weight ``R`` (read-only)."""
        return self._R

    @property
    def H(self) -> int:
        """Learning horizon ``H``."""
        return self._H

    @property
    def eta(self) -> float:
        """Learning rate ``η``."""
        return self._eta

    @property
    def beta(self) -> float:
        """Radius ``β`` of the constraint set 𝓜."""
        return self._beta

    @property
    def projection(self) -> str:
        """Projection method (``"exact"``, ``"cvxpy"`` or ``"radial"``)."""
        return self._projection

    @property
    def ideal_index(self) -> str:
        """Ideal-rollout index convention (``"consistent"`` or ``"paper"``)."""
        return self._ideal_index

    @property
    def estimator(self) -> Estimator:
        """The estimator ``E(z)``."""
        return self._estimator

    @property
    def M0(self) -> np.ndarray:
        """Initial gains ``M_0`` (already projected onto 𝓜; read-only)."""
        return self._M0

    @property
    def M0_given(self) -> np.ndarray:
        """Initial gains as passed to the constructor, before projection (read-only)."""
        return self._kwargs["M0"]

    @property
    def learn(self) -> bool:
        """Whether the gains are updated (``False``: frozen at :attr:`M0`)."""
        return self._learn

    @property
    def nx(self) -> int:
        """Number of plant states."""
        return self._nx

    @property
    def dt(self) -> float | bool:
        """Sampling time of the plant (``True``: unspecified)."""
        return self._dt

    @property
    def nu(self) -> int:
        """Number of plant inputs."""
        return self._nu

    @property
    def gain_matrices(self) -> np.ndarray:
        """``G_j = (A − BK)^{j−1} B`` for ``j = 1..H``, shape ``(H, nx, nu)`` (read-only).

        For an LTI ``K(z)``: ``G_j = [I 0] Φ^{j−1} [B; 0]`` (module docstring).
        """
        return self._G

    @property
    def closed_loop_powers(self) -> np.ndarray:
        """``(A − BK)^{j−1}`` for ``j = 1..H``, shape ``(H, nx, nx)`` (read-only).

        For an LTI ``K(z)``: the plant-state block ``F_j = [I 0] Φ^{j−1} [I; 0]``.
        """
        return self._Apow

    @property
    def baseline_gain_matrices(self) -> np.ndarray:
        """``Gu_j = C_y Φ^{j−1} [B; 0]``, shape ``(H, nu, nu)`` (read-only; module docstring).

        ``K G_j`` for a static gain.
        """
        if self._Gu is None:
            return read_only(self._K @ self._G)
        return self._Gu

    @property
    def baseline_disturbance_matrices(self) -> np.ndarray:
        """``Fu_j = C_y Φ^{j−1} [I; 0]``, shape ``(H, nu, nx)`` (read-only; module docstring).

        ``K (A − BK)^{j−1}`` for a static gain.
        """
        if self._Fu is None:
            return read_only(self._K @ self._Apow)
        return self._Fu

    @property
    def uses_one_step_estimator(self) -> bool:
        """Whether the estimator is exactly the one-step reconstruction of eq. (what)."""
        E, ref = self._estimator, Estimator.one_step((self._A, self._B))
        return all(
            np.array_equal(getattr(E, k), getattr(ref, k))
            for k in ("Ae", "Be1", "Be2", "Ce", "De1", "De2")
        )

    def replace(self, **changes: Any) -> OCOController:
        """Return a new controller with some parameters changed (e.g. ``beta=1.5``)."""
        unknown = set(changes) - set(self._kwargs)
        if unknown:
            raise InputError(
                f"unknown OCOController parameter(s) {sorted(unknown)}; expected a subset of "
                f"{sorted(self._kwargs)}"
            )
        kwargs = {**self._kwargs, **changes}
        return OCOController(kwargs.pop("plant"), kwargs.pop("K"), **kwargs)

    def to_dict(self) -> dict[str, Any]:
        """Return the parameters as JSON-ready values (``beta = inf`` as the string ``"inf"``)."""
        return {
            "A": self._A.tolist(), "B": self._B.tolist(),
            "K": self._K.tolist() if self._base is None else self._base.to_dict(),
            "H": self._H, "eta": self._eta, "Q": self._Q.tolist(), "R": self._R.tolist(),
            "beta": json_float(self._beta),
            "projection": self._projection, "ideal_index": self._ideal_index,
            "estimator": self._estimator.to_dict(), "M0": self._M0.tolist(),
            "learn": self._learn,
        }

    def __repr__(self) -> str:
        return (
            f"OCOController(nx={self._nx}, nu={self._nu}, H={self._H}, eta={self._eta:g}, "
            f"beta={self._beta:g}, projection={self._projection!r}, "
            f"ideal_index={self._ideal_index!r})"
        )

    # ---------------------------------------------------------------------------------------
    # ideal cost and its gradient
    # ---------------------------------------------------------------------------------------
    def _window(self, w_hat: Any) -> np.ndarray:
        w = as_matrix(w_hat, "w_hat", shape=(2 * self._H, self._nx))
        return w

    def _gain(self, M: Any) -> np.ndarray:
        return as_matrix(M, "M", shape=(self._nu, self._nx * self._H))

    def ideal_rollout(self, M: Any, w_hat: Any) -> tuple[np.ndarray, np.ndarray]:
        """Ideal states and inputs by the literal recursion of eqs. (ideal-ic), (xideal), (uideal).

        Parameters
        ----------
        M : array_like, shape (nu, nx*H)
            Static stacked gain ``[M^[0] … M^[H-1]]``.
        w_hat : array_like, shape (2*H, nx)
            The last ``2H`` estimates, oldest first: ``w_hat[k] = ŵ_{t−2H+1+k}``, so
            ``w_hat[-1] = ŵ_t``. Use zeros for times before the start.

        Returns
        -------
        x_ideal : ndarray, shape (H + 1, nx)
            ``x̃_τ`` for ``τ = t−H, …, t`` (the first row is the zero initial state).
        u_ideal : ndarray, shape (H + 1, nu)
            ``ũ_τ`` for the same ``τ``.
        """
        return ideal_rollout(self._A, self._B, self._K if self._Kz is None else self._Kz,
                             self._gain(M), self._window(w_hat), self._ideal_index)

    def ideal_cost(self, M: Any, w_hat: Any) -> float:
        """Ideal cost ``g(M) = x̃_tᵀ Q x̃_t + ũ_tᵀ R ũ_t`` (Section IV-B), by the literal rollout.

        See :meth:`ideal_rollout` for the arguments.
        """
        x, u = self.ideal_rollout(M, w_hat)
        return float(x[-1] @ self._Q @ x[-1] + u[-1] @ self._R @ u[-1])

    def ideal_gradient(self, M: Any, w_hat: Any) -> np.ndarray:
        """Exact gradient ``∇g(M)``, shape ``(nu, nx*H)``, by the closed form of the module doc.

        ``∇g(M) = 2 [R ũ_t W_tᵀ + Σ_j G_jᵀ (Q x̃_t − Kᵀ R ũ_t) W_{t−j}ᵀ]``; arguments as in
        :meth:`ideal_rollout`.
        """
        return self._gradient(self._gain(M), self._window(w_hat))

    @property
    def gradient_map(self) -> np.ndarray:
        """The linear map from ``[vec(M W_{t−j}), e]`` to the gradient coefficients (read-only).

        Shape ``(nu (H + 1) + nx H, nu (H + 1))``; see the module docstring for ``∇g``.
        """
        return self._Gmap

    def _gradient(self, M: np.ndarray, w: np.ndarray) -> np.ndarray:
        return ideal_gradient(self._Gmap, M, w, self._ideal_index == "consistent")

    def project(self, V: Any) -> np.ndarray:
        """``Π_𝓜(V)`` with this controller's ``β`` and projection method (eq. constraint-set)."""
        return project(self._gain(V), self._beta, method=self._projection)

    def update(self, M: Any, w_hat: Any) -> np.ndarray:
        """One OPGD step ``Π_𝓜(M − η ∇g(M))`` (eq. projection); arguments as in `ideal_rollout`."""
        M_ = self._gain(M)
        return oco_update(M_, self._gradient(M_, self._window(w_hat)), eta=self._eta,
                          beta=self._beta, projection=self._projection)[0]

    # ---------------------------------------------------------------------------------------
    # online use
    # ---------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Reset the running state: ``t = 0``, gains ``M0``, zero estimator/controller states."""
        self._t = 0
        self._M = self._M0.copy()
        self._xe = np.zeros(self._estimator.nstates)
        self._xk = np.zeros(self._nk)
        self._w = np.zeros((2 * self._H, self._nx))

    @property
    def t(self) -> int:
        """Number of :meth:`step` calls since the last :meth:`reset`."""
        return self._t

    @property
    def gains(self) -> np.ndarray:
        """The gains ``M_t`` that the next :meth:`step` will use (a copy)."""
        return self._M.copy()

    @property
    def w_hat(self) -> np.ndarray:
        """The last ``2H`` estimates, oldest first (a copy; see :meth:`ideal_rollout`)."""
        return self._w.copy()

    def step(self, x: Any) -> np.ndarray:
        """Measure ``x_t``, return the input ``u_t`` of eq. (oco-control), then learn.

        In order: form ``ŵ_t`` with the estimator (whose state holds ``x_{t−1}`` and the applied
        ``u_{t−1}``), apply ``u_t = −K x_t + Σ_i M_t^[i] ŵ_{t−i}`` (for ``K(z)``: ``−y_K,t``
        instead of ``−K x_t``), advance the estimator with ``(x_t, u_t)`` and ``K(z)`` with
        ``x_t``, and (if ``learn``) set ``M_{t+1} = Π_𝓜(M_t − η ∇g(M_t))``.

        Parameters
        ----------
        x : array_like, shape (nx,)
            Measured state ``x_t``.

        Returns
        -------
        ndarray, shape (nu,)
            The input ``u_t``.
        """
        x_ = as_matrix(x, "x", shape=(self._nx, 1))[:, 0]
        E = self._estimator
        c = E.Ce @ self._xe + E.De1 @ x_
        w = np.vstack([self._w[1:], np.zeros((1, self._nx))])
        rest = self._M @ w[::-1][:self._H].reshape(-1)  # M_t W_t with ŵ_t = 0 for now
        M0 = self._M[:, :self._nx]
        if self._Kz is None:
            rhs = -self._K @ x_ + rest + M0 @ c
        else:
            AK, BK, CK, DK = self._Kz
            rhs = -(CK @ self._xk + DK @ x_) + rest + M0 @ c
        if np.any(E.De2):
            try:
                u = np.linalg.solve(np.eye(self._nu) - M0 @ E.De2, rhs)
            except np.linalg.LinAlgError as exc:
                raise NumericalError(
                    "the control law is ill-posed: I - M^[0] De2 is singular at t = "
                    f"{self._t}"
                ) from exc
        else:
            u = rhs
        w[-1] = c + E.De2 @ u
        self._w = w
        self._xe = E.Ae @ self._xe + E.Be1 @ x_ + E.Be2 @ u
        if self._Kz is not None:
            self._xk = AK @ self._xk + BK @ x_
        if self._learn:
            self._M = oco_update(self._M, self._gradient(self._M, w), eta=self._eta,
                                 beta=self._beta, projection=self._projection)[0]
        self._t += 1
        return u

    @property
    def gain_norm(self) -> float:
        """Norm of the current gains in the norm of the projection's ball.

        ``‖M_t‖_{∞→∞}`` (largest absolute row sum), or ``‖M_t‖_2`` for ``"spectral"``.
        """
        return float(gain_norm(self._M[None], PROJECTIONS[self._projection])[0])

    # ---------------------------------------------------------------------------------------
    # the controller protocol (robust_oco_cert.learners.DisturbanceController)
    # ---------------------------------------------------------------------------------------
    def propose(self, history: np.ndarray) -> np.ndarray:
        """Gains ``M_t`` for the step whose newest estimate is ``history[-1] = ŵ_t``.

        ``history`` holds the last ``2H + 1`` estimates, oldest first. The OCO gains depend on
        the past only (they were set by :meth:`adapt`), so ``history`` is not used.
        """
        return self._M

    def adapt(self, history: np.ndarray, applied: np.ndarray) -> None:
        """OPGD step after the step that applied ``applied``: ``M ← Π_𝓜(M_a − η ∇g(M_a))``.

        ``history[:-1]`` (the ``2H`` estimates up to ``ŵ_{t−1}``) is the window of that step;
        the gradient is taken at the gains actually applied (which a safety filter may have
        changed). Does nothing when ``learn=False``.
        """
        history, applied = check_step(history, applied, self._nx, self._nu, self._H)
        if self._learn:
            self._M = oco_update(applied, self._gradient(applied, history[:-1]), eta=self._eta,
                                 beta=self._beta, projection=self._projection)[0]

    @classmethod
    def from_certificate(
        cls,
        cert: Any,
        plant: Any,
        K: Any,
        *,
        eta: float,
        Q: Any,
        R: Any,
        H: int | None = None,
        projection: str | None = None,
        weight: Any = None,
        **options: Any,
    ) -> OCOController:
        """Build a controller whose gains stay in the set a certificate licenses.

        Reads ``β``, the norm and (for ℓ2) ``H`` from the certificate with
        :func:`robust_oco_cert.projections.constraint_from_certificate`: an ℓ∞ certificate
        gives ``‖M_t‖_{∞→∞} ≤ β`` (projection ``"exact"`` unless ``projection`` names another
        ℓ∞ one); an ℓ2 certificate gives ``‖M_t‖_2 ≤ β / sqrt(H)`` (projection
        ``"spectral"``) with the controller's ``H``.

        Parameters
        ----------
        cert : certificate
            A certified result (``certify``, ``max_beta`` or ``known_delta_beta``, either norm).
        plant : tuple (A, B), DiscreteSystem, StateSpace or dlti
            Nominal plant (:func:`robust_oco_cert.systems.as_plant`).
        K : array_like or system
            Baseline, as in the constructor.
        eta, Q, R
            As in the constructor.
        H : int, optional
            FIR length; required for an ℓ∞ certificate, optional (must match) for ℓ2.
        projection : str, optional
            A projection of the certificate's norm (:data:`~robust_oco_cert.projections.
            PROJECTIONS`); default ``"exact"`` (ℓ∞) or ``"spectral"`` (ℓ2).
        weight : system or UncertaintyWeight, optional
            ``W_Delta`` of a weighted certificate (required for one).
        **options
            Other constructor arguments (``estimator``, ``ideal_index``, ``M0``, ``learn``).

        Raises
        ------
        InputError
            If the certificate is not certified, ``H`` is missing or disagrees, the
            projection's norm is not the certificate's, or the certificate does not hold for
            this plant, baseline and estimator
            (:func:`~robust_oco_cert.projections.check_licence`).

        Examples
        --------
        >>> from robust_oco_cert import build_lft, certify
        >>> cert = certify(build_lft((0.9, 0.1), 0.15), delta=7.33, beta=0.05)
        >>> c = OCOController.from_certificate(cert, (0.9, 0.1), 0.15, H=1, eta=5e-4,
        ...                                    Q=1.0, R=0.1)
        >>> c.beta, c.projection
        (0.05, 'exact')
        """
        beta, norm, H_ = constraint_from_certificate(cert, H=H)
        if H_ is None:
            raise InputError("H is required with an l-inf certificate (it holds for any H)")
        method = projection_for(norm, projection)
        out = cls(plant, K, H=H_, eta=eta, Q=Q, R=R, beta=beta, projection=method, **options)
        from .lft import build_lft  # lazy: lft is built on this module's neighbours

        check_licence(cert, build_lft((out.A, out.B), out.baseline, estimator=out.estimator),
                      H=H_, weight=weight)
        return out
