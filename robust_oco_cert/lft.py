"""The LFT ``P`` of the OCO feedback loop (paper Section III-A), built in state space.

The feedback system of Figures 1-2 of Lai & Seiler (plant ``G``, estimator ``E(z)``, baseline
controller, uncertainty ``Delta`` and the time-varying FIR ``M_LTV``) is rearranged into the upper
LFT ``F_U(P, Gamma)`` with ``Gamma = diag(Delta, M_LTV)`` closed around the upper channels of ``P``:

* states ``[x; x^e; x_K]`` (plant, estimator, baseline-controller states),
* inputs ``[q; u_oco; d]`` (sizes ``nu, nu, nu``),
* outputs ``[p; w_hat; x]`` (sizes ``nu, nx, nx``).

Everything here is assembled directly from the state-space data (no transfer-function algebra,
no ``minreal``), so the realization is exactly the one written in the paper, extended by the
states of an LTI baseline ``K(z)`` when one is given.

Sign convention of the baseline. The baseline control is ``u_base = -K x`` for a static gain
(eq. (baseline)). For an LTI baseline ``K(z)`` the *controller's output* is ``y_K = K(z) x`` and
the control is its negative, ``u_base = -y_K``; a static ``K`` is the special case of a
``K(z)`` with no states and feedthrough ``K``. The applied input is ``u = u_base + u_oco``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._validation import read_only
from .exceptions import DimensionError, InputError, UnstableSystemError
from .loop_components import (
    Baseline,
    Estimator,
    as_baseline,
    baseline_loop,
    dominant_eigenvalue,
    format_eigenvalue,
    matrix_dict,
)
from .systems import (
    STABILITY_MARGIN,
    DiscreteSystem,
    as_plant,
    as_system,
)

__all__ = [
    "Estimator",
    "Baseline",
    "as_baseline",
    "Interconnection",
    "build_lft",
    "DeltaLoop",
    "closed_loop_with_delta",
    "INPUT_CHANNELS",
    "OUTPUT_CHANNELS",
    "LOOP_INPUT_CHANNELS",
    "LOOP_OUTPUT_CHANNELS",
    "WELL_POSEDNESS_MAX_COND",
]

#: Input channels of ``P`` in order (paper Section III-A).
INPUT_CHANNELS: tuple[str, ...] = ("q", "u_oco", "d")
#: Output channels of ``P`` in order (paper Section III-A).
OUTPUT_CHANNELS: tuple[str, ...] = ("p", "w_hat", "x")
#: Input channels of the loop with ``Delta`` absorbed (:func:`closed_loop_with_delta`).
LOOP_INPUT_CHANNELS: tuple[str, ...] = ("u_oco", "d")
#: Output channels of the loop with ``Delta`` absorbed (:func:`closed_loop_with_delta`).
LOOP_OUTPUT_CHANNELS: tuple[str, ...] = ("w_hat", "x", "p")

#: The loop ``q = Delta p`` is treated as ill-posed when the condition number of
#: ``I - D_Delta D_pq`` exceeds this value.
WELL_POSEDNESS_MAX_COND = 1e12


def combine_dt(first: float | bool, second: float | bool, what: str) -> float | bool:
    """Return the common sampling time of two systems (``True``: unspecified).

    ``what`` names them in the :class:`InputError` raised when they differ.
    """
    if isinstance(first, bool):
        return second
    if isinstance(second, bool) or first == second:
        return first
    raise InputError(f"{what} have different sampling times (dt={first!r} and dt={second!r})")


def _slices(sizes: tuple[int, ...], names: tuple[str, ...]) -> dict[str, slice]:
    out, start = {}, 0
    for name, size in zip(names, sizes, strict=True):
        out[name] = slice(start, start + size)
        start += size
    return out


def _index(slices: dict[str, slice], name: str, kind: str) -> slice:
    aliases = {"what": "w_hat", "w": "w_hat", "uoco": "u_oco"}
    key = aliases.get(name, name)
    if key not in slices:
        raise InputError(f"unknown {kind} channel {name!r}; expected one of {tuple(slices)}")
    return slices[key]


@dataclass(frozen=True, eq=False)
class Interconnection:
    """The LTI part ``P`` of the OCO loop and its channel partition (paper Section III-A).

    ``P`` has states ``[x; x^e; x_K]``, inputs ``[q; u_oco; d]`` and outputs ``[p; w_hat; x]``
    (paper Section III-A). Build it with :func:`build_lft`.

    Attributes
    ----------
    P : DiscreteSystem
        The full interconnection.
    A, B : ndarray
        Nominal plant matrices.
    estimator : Estimator
        The estimator ``E(z)``.
    baseline : Baseline
        The baseline controller (``u_base = -K(z) x``).

    Examples
    --------
    >>> lft = build_lft((0.9, 0.1), 0.15)
    >>> lft.P11.noutputs, lft.P11.ninputs   # [p; w_hat] <- [q; u_oco]
    (2, 2)
    >>> lft.input_slices["u_oco"], lft.output_slices["w_hat"]
    (slice(1, 2, None), slice(1, 2, None))
    """

    P: DiscreteSystem
    A: np.ndarray
    B: np.ndarray
    estimator: Estimator
    baseline: Baseline
    _in: dict[str, slice] = field(init=False, repr=False)
    _out: dict[str, slice] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        nx, nu = self.B.shape
        object.__setattr__(self, "_in", _slices((nu, nu, nu), INPUT_CHANNELS))
        object.__setattr__(self, "_out", _slices((nu, nx, nx), OUTPUT_CHANNELS))

    # dimensions -----------------------------------------------------------------------------
    @property
    def nx(self) -> int:
        """Plant state dimension."""
        return int(self.B.shape[0])

    @property
    def nu(self) -> int:
        """Plant input dimension."""
        return int(self.B.shape[1])

    @property
    def input_slices(self) -> dict[str, slice]:
        """Column slices of ``P`` for ``q``, ``u_oco``, ``d``."""
        return dict(self._in)

    @property
    def output_slices(self) -> dict[str, slice]:
        """Row slices of ``P`` for ``p``, ``w_hat``, ``x``."""
        return dict(self._out)

    @property
    def state_slices(self) -> dict[str, slice]:
        """Slices of ``P``'s state for the plant ``x``, estimator ``xe`` and controller ``xK``.

        With the one-step estimator the ``xe`` block holds ``zeta = x + x^e`` (see
        :func:`build_lft`).
        """
        return _slices(
            (self.nx, self.estimator.nstates, self.baseline.nstates), ("x", "xe", "xK")
        )

    # index sets of P11 used by the D-scales ------------------------------------------------
    @property
    def R1(self) -> np.ndarray:
        """Rows of ``P11`` belonging to ``p`` (``nu`` rows)."""
        return np.arange(self.nu)

    @property
    def R2(self) -> np.ndarray:
        """Rows of ``P11`` belonging to ``w_hat`` (``nx`` rows)."""
        return np.arange(self.nu, self.nu + self.nx)

    @property
    def C1(self) -> np.ndarray:
        """Columns of ``P11`` belonging to ``q`` (``nu`` columns)."""
        return np.arange(self.nu)

    @property
    def C2(self) -> np.ndarray:
        """Columns of ``P11`` belonging to ``u_oco`` (``nu`` columns)."""
        return np.arange(self.nu, 2 * self.nu)

    # sub-systems ----------------------------------------------------------------------------
    def block(self, output: str, input: str) -> DiscreteSystem:
        """Sub-system of ``P`` from channel ``input`` to channel ``output``.

        Parameters
        ----------
        output : {"p", "w_hat", "x"}
        input : {"q", "u_oco", "d"}

        Examples
        --------
        >>> lft = build_lft((0.9, 0.1), 0.15)
        >>> lft.block("w_hat", "q").noutputs
        1
        """
        r = _index(self._out, output, "output")
        c = _index(self._in, input, "input")
        return self.P[r, c]

    @property
    def P11(self) -> DiscreteSystem:
        """``[q; u_oco] -> [p; w_hat]``: the block closed by ``Gamma = diag(Delta, M_LTV)``."""
        return self.P[: self.nu + self.nx, : 2 * self.nu]

    @property
    def P12(self) -> DiscreteSystem:
        """``d -> [p; w_hat]``."""
        return self.P[: self.nu + self.nx, 2 * self.nu :]

    @property
    def P21(self) -> DiscreteSystem:
        """``[q; u_oco] -> x``."""
        return self.P[self.nu + self.nx :, : 2 * self.nu]

    @property
    def P22(self) -> DiscreteSystem:
        """``d -> x``."""
        return self.P[self.nu + self.nx :, 2 * self.nu :]

    @property
    def spectral_radius(self) -> float:
        """Spectral radius of ``P``'s state matrix (``< 1`` by construction)."""
        return self.P.spectral_radius

    def __repr__(self) -> str:
        nk = self.baseline.nstates
        kind = "static K" if self.baseline.is_static else f"K(z) with {nk} states"
        return (
            f"Interconnection(nx={self.nx}, nu={self.nu}, ne={self.estimator.nstates}, {kind}, "
            f"P: {self.P.nstates} states, inputs [q;u_oco;d] = {[self.nu] * 3}, "
            f"outputs [p;w_hat;x] = {[self.nu, self.nx, self.nx]}, rho={self.spectral_radius:.6g})"
        )

    def to_dict(self) -> dict[str, Any]:
        """Return plant, estimator, baseline and ``P`` as JSON-ready data."""
        P = self.P
        return {
            "plant": matrix_dict(A=self.A, B=self.B),
            "estimator": self.estimator.to_dict(),
            "baseline": self.baseline.to_dict(),
            "P": matrix_dict(A=P.A, B=P.B, C=P.C, D=P.D),
            "inputs": {k: [s.start, s.stop] for k, s in self._in.items()},
            "outputs": {k: [s.start, s.stop] for k, s in self._out.items()},
            "spectral_radius": self.spectral_radius,
        }


def build_lft(plant: Any, K: Any, *, estimator: Estimator | None = None) -> Interconnection:
    """Build the interconnection ``P`` of paper Section III-A in state space.

    With the baseline ``K(z) = (AK, BK, CK, DK)`` (a static gain is ``DK = K`` with no states)
    and ``u = -(CK x_K + DK x) + u_oco``, ``p = u + d``, ``v = p + q``:

    .. code-block:: text

        x+   = (A - B DK) x              - B CK x_K   + B q + B u_oco + B d
        x^e+ = (Be1 - Be2 DK) x + Ae x^e - Be2 CK x_K       + Be2 u_oco
        x_K+ = BK x                      + AK x_K
        p    = -DK x                     - CK x_K           + u_oco + d
        w    = (De1 - De2 DK) x + Ce x^e - De2 CK x_K       + De2 u_oco
        x    = x

    which for a static ``K`` is exactly the matrix of Section III-A. With the one-step estimator
    (the default, or any :class:`Estimator` equal to :meth:`Estimator.one_step` of the plant) ``P``
    is realised in the equivalent coordinates ``[x; zeta; x_K]``, ``zeta = x + x^e``
    (the integer transform ``[[I, 0], [I, I]]``, the same system in exact arithmetic):

    .. code-block:: text

        x+    = (A - B DK) x - B CK x_K + B q + B u_oco + B d
        zeta+ =                           B q           + B d
        p     = -DK x      - CK x_K           + u_oco + d
        w     = zeta

    Every entry is then an exact copy of a plant block, and the structural facts
    ``w_hat <- u_oco = 0`` and ``w_hat <- q = B z^-1`` hold entry by entry, so a norm computation
    sees them exactly.

    Parameters
    ----------
    plant : tuple (A, B), DiscreteSystem, python-control StateSpace or scipy dlti
        Nominal plant ``x+ = A x + B v`` of eq. (nominal-plant), whose output is its state
        (:func:`~robust_oco_cert.systems.as_plant`).
    K : array_like or system
        Baseline controller, see :func:`as_baseline`: a static gain (``u_base = -K x``) or an
        LTI ``K(z)`` acting on ``x`` (``u_base = -K(z) x``; its states join ``P``).
    estimator : Estimator, optional
        ``E(z)`` of eq. (estimator); default :meth:`Estimator.one_step` of the plant, eq. (what).

    Returns
    -------
    Interconnection

    Raises
    ------
    DimensionError
        On inconsistent shapes.
    NotStabilizingError
        If ``K`` does not stabilise the nominal plant (``A - BK``, or for ``K(z)`` the closed
        loop of plant and controller); the message names the offending eigenvalue.
    UnstableSystemError
        If the estimator is unstable (raised when the :class:`Estimator` is constructed).

    Examples
    --------
    >>> lft = build_lft((0.9, 0.1), 0.15)
    >>> lft.P.nstates, lft.P.ninputs, lft.P.noutputs
    (2, 3, 3)
    >>> float(lft.P.A[0, 0])  # A - B K
    0.885
    """
    G = as_plant(plant)
    A_, B_ = G.A, G.B
    nx, nu = B_.shape
    E = Estimator.one_step(G) if estimator is None else estimator
    if not isinstance(E, Estimator):
        raise InputError(f"estimator must be an Estimator; found {type(E).__name__}")
    E.check_dimensions(nx, nu)
    base = as_baseline(K, nx=nx, nu=nu)
    S = base.system
    dt = combine_dt(G.dt, S.dt, "the plant and K")
    AK, BK, CK, DK = S.A, S.B, S.C, S.D
    ne, nk = E.nstates, S.nstates

    # Plant + baseline loop first: its eigenvalues are those of P apart from eig(Ae).
    baseline_loop(A_, B_, base)

    Z = np.zeros
    if _is_one_step(E, A_, B_):
        # the same system in the coordinates [x; zeta = x + x^e; x_K] (an integer transform):
        # zeta+ = B (q + d) and w_hat = zeta, so every entry is an exact copy of a plant block
        Ap = np.block([
            [A_ - B_ @ DK, Z((nx, nx)), -B_ @ CK],
            [Z((nx, nx + nx + nk))],
            [BK, Z((nk, nx)), AK],
        ])
        Bp = np.block([[B_, B_, B_], [B_, Z((nx, nu)), B_], [Z((nk, 3 * nu))]])
        Cp = np.block([
            [-DK, Z((nu, nx)), -CK],
            [Z((nx, nx)), np.eye(nx), Z((nx, nk))],
            [np.eye(nx), Z((nx, nx + nk))],
        ])
        Dp = np.block([[Z((nu, nu)), np.eye(nu), np.eye(nu)], [Z((2 * nx, 3 * nu))]])
        P = DiscreteSystem(Ap, Bp, Cp, Dp, dt)
        return Interconnection(P=P, A=read_only(A_), B=read_only(B_), estimator=E, baseline=base)
    Ap = np.block([
        [A_ - B_ @ DK, Z((nx, ne)), -B_ @ CK],
        [E.Be1 - E.Be2 @ DK, E.Ae, -E.Be2 @ CK],
        [BK, Z((nk, ne)), AK],
    ])
    Bp = np.block([
        [B_, B_, B_],
        [Z((ne, nu)), E.Be2, Z((ne, nu))],
        [Z((nk, nu)), Z((nk, nu)), Z((nk, nu))],
    ])
    Cp = np.block([
        [-DK, Z((nu, ne)), -CK],
        [E.De1 - E.De2 @ DK, E.Ce, -E.De2 @ CK],
        [np.eye(nx), Z((nx, ne)), Z((nx, nk))],
    ])
    Dp = np.block([
        [Z((nu, nu)), np.eye(nu), np.eye(nu)],
        [Z((nx, nu)), E.De2, Z((nx, nu))],
        [Z((nx, nu)), Z((nx, nu)), Z((nx, nu))],
    ])
    P = DiscreteSystem(Ap, Bp, Cp, Dp, dt)
    return Interconnection(P=P, A=read_only(A_), B=read_only(B_), estimator=E, baseline=base)


def _is_one_step(E: Estimator, A: np.ndarray, B: np.ndarray) -> bool:
    """Whether ``E`` is exactly :meth:`Estimator.one_step` ``(A, B)`` (entry by entry)."""
    nx = A.shape[0]
    return (
        E.nstates == nx
        and not np.any(E.Ae)
        and np.array_equal(E.Be1, -A)
        and np.array_equal(E.Be2, -B)
        and np.array_equal(E.Ce, np.eye(nx))
        and np.array_equal(E.De1, np.eye(nx))
        and not np.any(E.De2)
    )


# --------------------------------------------------------------------------------------------
# Absorbing a known Delta: the loop with the true plant G (I + Delta)
# --------------------------------------------------------------------------------------------


def _close_upper(
    P: DiscreteSystem, Delta: DiscreteSystem, nz: int, nw: int
) -> DiscreteSystem:
    """Upper LFT ``F_U(P, Delta)`` in state space: close ``q = Delta p`` around P's first channels.

    ``P`` maps ``[q; w]`` (first ``nw`` inputs are ``q``) to ``[p; y]`` (first ``nz`` outputs are
    ``p``). Returns the map ``w -> [y; p]`` with states ``[x_P; x_Delta]``. Raises
    :class:`InputError` if ``I - D_Delta D_pq`` is singular (the loop is ill-posed).
    """
    Bq, Bw = P.B[:, :nw], P.B[:, nw:]
    Cpp, Cy = P.C[:nz], P.C[nz:]
    Dpq, Dpw = P.D[:nz, :nw], P.D[:nz, nw:]
    Dyq, Dyw = P.D[nz:, :nw], P.D[nz:, nw:]
    Ad, Bd, Cd, Dd = Delta.A, Delta.B, Delta.C, Delta.D
    M = np.eye(nw) - Dd @ Dpq
    cond = float(np.linalg.cond(M))
    if not cond <= WELL_POSEDNESS_MAX_COND:
        raise InputError(
            "the loop q = Delta p is ill-posed: I - D_Delta D_pq is singular or nearly so "
            f"(condition number {cond:.3g} > {WELL_POSEDNESS_MAX_COND:g})"
        )
    Minv = np.linalg.inv(M)
    # q = Minv (Cd xd + Dd Cpp xP + Dd Dpw w)
    Qx, Qd, Qw = Minv @ Dd @ Cpp, Minv @ Cd, Minv @ Dd @ Dpw
    # p = Cpp xP + Dpq q + Dpw w
    Px, Pd, Pw = Cpp + Dpq @ Qx, Dpq @ Qd, Dpw + Dpq @ Qw
    A_cl = np.block([[P.A + Bq @ Qx, Bq @ Qd], [Bd @ Px, Ad + Bd @ Pd]])
    B_cl = np.vstack([Bw + Bq @ Qw, Bd @ Pw])
    C_cl = np.vstack([np.hstack([Cy + Dyq @ Qx, Dyq @ Qd]), np.hstack([Px, Pd])])
    D_cl = np.vstack([Dyw + Dyq @ Qw, Pw])
    dt = combine_dt(P.dt, Delta.dt, "the plant and the uncertainty")
    return DiscreteSystem(A_cl, B_cl, C_cl, D_cl, dt)


@dataclass(frozen=True, eq=False)
class DeltaLoop:
    """The OCO loop with the true plant ``G (I + Delta)`` under the baseline, ``M_LTV`` open.

    Attributes
    ----------
    system : DiscreteSystem
        The map ``[u_oco; d] -> [w_hat; x; p]`` with states ``[x; x^e; x_K; x_Delta]``.
    lft : Interconnection
        The interconnection the loop was built from.
    Delta : DiscreteSystem
        The uncertainty that was absorbed (``q = Delta p``).

    Examples
    --------
    >>> from robust_oco_cert import lai_seiler
    >>> ex = lai_seiler()
    >>> loop = closed_loop_with_delta(ex.lft(), ex.Delta)   # states [x; x^e; x_Delta]
    >>> loop.system.nstates, round(loop.spectral_radius, 6), loop.T.noutputs
    (4, 0.958656, 1)
    """

    system: DiscreteSystem
    lft: Interconnection
    Delta: DiscreteSystem

    @property
    def input_slices(self) -> dict[str, slice]:
        """Column slices of :attr:`system` for ``u_oco``, ``d``."""
        nu = self.lft.nu
        return _slices((nu, nu), LOOP_INPUT_CHANNELS)

    @property
    def output_slices(self) -> dict[str, slice]:
        """Row slices of :attr:`system` for ``w_hat``, ``x``, ``p``."""
        nx, nu = self.lft.nx, self.lft.nu
        return _slices((nx, nx, nu), LOOP_OUTPUT_CHANNELS)

    def block(self, output: str, input: str) -> DiscreteSystem:
        """Sub-system from ``input`` in (u_oco, d) to ``output`` in (w_hat, x, p)."""
        r = _index(self.output_slices, output, "output")
        c = _index(self.input_slices, input, "input")
        return self.system[r, c]

    @property
    def T(self) -> DiscreteSystem:
        """``T_{w_hat <- u_oco}``: what ``M_LTV`` sees; ``beta*_known = 1/||T||_{inf->inf}``."""
        return self.block("w_hat", "u_oco")

    @property
    def spectral_radius(self) -> float:
        """Spectral radius of the loop's state matrix (``< 1`` unless built unchecked)."""
        return self.system.spectral_radius

    def __repr__(self) -> str:
        return (
            f"DeltaLoop(states={self.system.nstates}, inputs [u_oco;d], outputs [w_hat;x;p], "
            f"Delta: {self.Delta.nstates} states, rho={self.spectral_radius:.6g})"
        )

    def to_dict(self) -> dict[str, Any]:
        """Return the loop and ``Delta`` matrices as JSON-ready data."""
        S, D = self.system, self.Delta
        return {
            "system": matrix_dict(A=S.A, B=S.B, C=S.C, D=S.D),
            "Delta": matrix_dict(A=D.A, B=D.B, C=D.C, D=D.D),
            "spectral_radius": self.spectral_radius,
        }


def closed_loop_with_delta(
    lft: Interconnection, uncertainty: Any, *, require_stable: bool = True
) -> DeltaLoop:
    """Absorb the true uncertainty ``Delta(z)`` into ``P`` by closing ``q = Delta p``.

    The result is the loop of the true plant ``G (I + Delta)``, the estimator and the baseline,
    with the OCO channel open: ``[u_oco; d] -> [w_hat; x; p]``. It feeds the known-Delta
    certificate ``beta*_known = 1 / ||T_{w_hat <- u_oco}||_{inf->inf}``
    (:func:`~robust_oco_cert.known_delta_beta`).
    Built in state space (states ``[x; x^e; x_K; x_Delta]``); a feedthrough ``D_Delta`` is handled
    exactly, after checking that ``I - D_Delta D_{p<-q}`` is invertible (for ``P`` of
    :func:`build_lft` ``D_{p<-q} = 0``, so every proper ``Delta`` gives a well-posed loop).

    Parameters
    ----------
    lft : Interconnection
        From :func:`build_lft`.
    uncertainty : system
        The uncertainty ``Delta(z)``: discrete LTI ``nu x nu``, any form :func:`as_system`
        accepts.
    require_stable : bool, optional
        If ``True`` (default) an unstable loop raises; ``False`` returns it anyway (for
        inspecting its eigenvalues; no induced norm exists then).

    Returns
    -------
    DeltaLoop

    Raises
    ------
    DimensionError
        If ``Delta`` is not ``nu x nu``.
    UnstableSystemError
        If ``require_stable`` and the baseline does not stabilise the true plant (the message
        names the eigenvalue).

    Examples
    --------
    >>> lft = build_lft((0.9, 0.1), 0.15)
    >>> loop = closed_loop_with_delta(lft, 0.0)   # Delta = 0: the nominal loop
    >>> loop.T.D.tolist()
    [[0.0]]
    """
    if not isinstance(lft, Interconnection):
        raise InputError(
            f"lft must be an Interconnection from build_lft; found {type(lft).__name__}"
        )
    if not isinstance(require_stable, bool):
        raise InputError(f"require_stable must be True or False; found {require_stable!r}")
    D = as_system(uncertainty, "uncertainty")
    nu = lft.nu
    if D.ninputs != nu or D.noutputs != nu:
        raise DimensionError(
            f"uncertainty must be nu x nu = {nu} x {nu} (it maps p to q); "
            f"found {D.noutputs} outputs and {D.ninputs} inputs"
        )
    full = _close_upper(lft.P, D, nz=nu, nw=nu)  # [u_oco; d] -> [w_hat; x; p]
    lam = dominant_eigenvalue(full.A)
    if require_stable and lam is not None:
        raise UnstableSystemError(
            "the baseline does not stabilise the true plant G (I + Delta): eigenvalue "
            f"{format_eigenvalue(lam)} of the closed loop has modulus {abs(lam):.12g} >= "
            f"1 - {STABILITY_MARGIN:g}"
        )
    return DeltaLoop(system=full, lft=lft, Delta=D)
