"""The loop's components around the plant: the estimator ``E(z)`` and the baseline ``K(z)``.

Both are given by the user (or defaulted: the one-step estimator of the paper, a static gain
``K``), checked once here, and assembled into ``P`` by :mod:`~robust_oco_cert.lft`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validation import as_finite_array, as_matrix, read_only
from .exceptions import DimensionError, InputError, NotStabilizingError, UnstableSystemError
from .systems import (
    STABILITY_MARGIN,
    DiscreteSystem,
    as_plant,
    as_system,
    continuous_time_hint,
    eigenvalues,
)

__all__ = ["Estimator", "Baseline", "as_baseline", "baseline_loop", "dominant_eigenvalue",
           "format_eigenvalue", "matrix_dict"]


def dominant_eigenvalue(A: np.ndarray) -> complex | None:
    """Return the eigenvalue of largest modulus if it is ``>= 1 - STABILITY_MARGIN``, else None."""
    if A.size == 0:
        return None
    eig = eigenvalues(A)
    k = int(np.argmax(np.abs(eig)))
    return complex(eig[k]) if abs(eig[k]) >= 1.0 - STABILITY_MARGIN else None


def format_eigenvalue(lam: complex) -> str:
    """Write an eigenvalue for a message (real if its imaginary part is negligible)."""
    if abs(lam.imag) <= 1e-14 * max(1.0, abs(lam)):
        return f"{lam.real:.6g}"
    return f"{lam.real:.6g}{lam.imag:+.6g}j"


def matrix_dict(**mats: np.ndarray) -> dict[str, Any]:
    """Return the matrices as nested lists (JSON-ready)."""
    return {k: np.asarray(v).tolist() for k, v in mats.items()}


# --------------------------------------------------------------------------------------------
# Estimator E(z), eq. (estimator)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Estimator:
    """LTI disturbance estimator ``E(z)`` of eq. (estimator).

    ``x^e_{t+1} = Ae x^e_t + Be1 x_t + Be2 u_t``,  ``w_hat_t = Ce x^e_t + De1 x_t + De2 u_t``,
    where ``u_t`` is the input applied to the plant at time ``t`` (baseline plus OCO term).

    Parameters
    ----------
    Ae, Be1, Be2, Ce, De1, De2 : array_like
        Shapes ``(ne, ne)``, ``(ne, nx)``, ``(ne, nu)``, ``(nx, ne)``, ``(nx, nx)``, ``(nx, nu)``.
        ``ne = 0`` (a static estimator) is allowed. ``Ae`` must be Schur stable.

    Raises
    ------
    DimensionError
        If the shapes are inconsistent.
    UnstableSystemError
        If ``Ae`` has an eigenvalue of modulus ``>= 1 - STABILITY_MARGIN`` (named in the message).

    Examples
    --------
    >>> E = Estimator.one_step(([[0.9]], [[0.1]]))
    >>> E
    Estimator(ne=1, nx=1, nu=1, rho(Ae)=0)
    >>> E.Be1, E.Be2
    (array([[-0.9]]), array([[-0.1]]))
    """

    Ae: np.ndarray
    Be1: np.ndarray
    Be2: np.ndarray
    Ce: np.ndarray
    De1: np.ndarray
    De2: np.ndarray

    def __post_init__(self) -> None:
        De1 = as_matrix(self.De1, "De1")
        nx = De1.shape[0]
        if De1.shape != (nx, nx):
            raise DimensionError(f"De1 must be square (nx x nx); found shape {De1.shape}")
        De2 = as_matrix(self.De2, "De2", shape=(nx, None))
        nu = De2.shape[1]
        Ae = _as_block(self.Ae, "Ae", None, None)
        ne = Ae.shape[0]
        if Ae.shape != (ne, ne):
            raise DimensionError(f"Ae must be square; found shape {Ae.shape}")
        Be1 = _as_block(self.Be1, "Be1", ne, nx)
        Be2 = _as_block(self.Be2, "Be2", ne, nu)
        Ce = _as_block(self.Ce, "Ce", nx, ne)
        lam = dominant_eigenvalue(Ae)
        if lam is not None:
            raise UnstableSystemError(
                "estimator matrix Ae is not Schur stable: eigenvalue "
                f"{format_eigenvalue(lam)} has modulus "
                f"{abs(lam):.12g} >= 1 - {STABILITY_MARGIN:g}"
            )
        for name, value in (
            ("Ae", Ae), ("Be1", Be1), ("Be2", Be2), ("Ce", Ce), ("De1", De1), ("De2", De2)
        ):
            object.__setattr__(self, name, read_only(value))

    @classmethod
    def one_step(cls, plant: Any) -> Estimator:
        """Return the paper's one-step reconstruction, eq. (what).

        ``w_hat_t = x_t - A x_{t-1} - B u_{t-1}``, where ``u_{t-1}`` is the input actually applied
        at the previous step, realised as ``Ae = 0``, ``Be1 = -A``, ``Be2 = -B``, ``Ce = I``,
        ``De1 = I``, ``De2 = 0`` (estimator state ``x^e_t = -A x_{t-1} - B u_{t-1}``). With
        ``Delta = 0`` it reconstructs ``w_hat_t = B d_{t-1}`` exactly.

        Parameters
        ----------
        plant : tuple (A, B), DiscreteSystem, python-control StateSpace or scipy dlti
            Nominal plant ``x+ = A x + B v`` whose output is its state
            (:func:`~robust_oco_cert.systems.as_plant`).
        """
        G = as_plant(plant)
        A_, B_ = G.A, G.B
        nx, nu = B_.shape
        return cls(
            Ae=np.zeros((nx, nx)), Be1=-A_, Be2=-B_,
            Ce=np.eye(nx), De1=np.eye(nx), De2=np.zeros((nx, nu)),
        )

    @property
    def nstates(self) -> int:
        """Number of estimator states ``ne``."""
        return int(self.Ae.shape[0])

    @property
    def nx(self) -> int:
        """Plant state dimension the estimator is built for (``w_hat`` has ``nx`` entries)."""
        return int(self.De1.shape[0])

    @property
    def nu(self) -> int:
        """Plant input dimension the estimator is built for."""
        return int(self.De2.shape[1])

    def check_dimensions(self, nx: int, nu: int) -> None:
        """Raise :class:`DimensionError` unless the estimator fits a plant with ``(nx, nu)``."""
        if self.nx != nx:
            raise DimensionError(
                f"estimator has the wrong state dimension; expected nx = {nx} (rows of De1) "
                f"instead of {self.nx}"
            )
        if self.nu != nu:
            raise DimensionError(
                f"estimator has the wrong input dimension; expected nu = {nu} (columns of De2) "
                f"instead of {self.nu}"
            )

    def as_system(self) -> DiscreteSystem:
        """``E(z)`` as a system from ``[x; u]`` to ``w_hat``."""
        return DiscreteSystem(
            self.Ae, np.hstack([self.Be1, self.Be2]), self.Ce, np.hstack([self.De1, self.De2])
        )

    def __repr__(self) -> str:
        rho = float(np.max(np.abs(eigenvalues(self.Ae)))) if self.nstates else 0.0
        return (
            f"Estimator(ne={self.nstates}, nx={self.nx}, nu={self.nu}, rho(Ae)={rho:.6g})"
        )

    def to_dict(self) -> dict[str, Any]:
        """Return the matrices as nested lists (JSON-ready)."""
        return matrix_dict(
            Ae=self.Ae, Be1=self.Be1, Be2=self.Be2, Ce=self.Ce, De1=self.De1, De2=self.De2
        )


def _as_block(value: Any, name: str, rows: int | None, cols: int | None) -> np.ndarray:
    """Like :func:`as_matrix` but keeps empty blocks of the expected shape."""
    arr = as_finite_array(value, name)
    if arr.size == 0:
        shape = arr.shape if arr.ndim == 2 else (0, 0)
        r = shape[0] if rows is None else rows
        c = shape[1] if cols is None else cols
        if r * c != 0:
            raise DimensionError(f"{name} is empty; expected shape {(r, c)}")
        return np.zeros((r, c))
    return as_matrix(value, name, shape=(rows, cols))


# --------------------------------------------------------------------------------------------
# Baseline controller, eq. (baseline)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Baseline:
    """Baseline controller ``u_base = -K(z) x`` (eq. (baseline), extended to LTI ``K(z)``).

    Parameters
    ----------
    system : DiscreteSystem
        The controller ``K(z)`` with ``nx`` inputs (the measured state ``x``) and ``nu`` outputs
        ``y_K = K(z) x``. The control is the *negative* of its output, ``u_base = -y_K``, so a
        static gain ``K`` (no states, feedthrough ``K``) gives ``u_base = -K x`` as in the paper.

    Examples
    --------
    >>> as_baseline(0.15, nx=1, nu=1)
    Baseline(static, nx=1, nu=1, K=[[0.15]])
    """

    system: DiscreteSystem

    @property
    def is_static(self) -> bool:
        """``True`` when ``K`` has no states (a static gain)."""
        return self.system.nstates == 0

    @property
    def nstates(self) -> int:
        """Number of controller states ``nK``."""
        return self.system.nstates

    @property
    def gain(self) -> np.ndarray:
        """The static gain ``K`` (``nu x nx``); for ``K(z)`` its DC gain ``K(1)``."""
        S = self.system
        if self.is_static:
            return S.D
        try:
            return S.D + S.C @ np.linalg.solve(np.eye(S.nstates) - S.A, S.B)
        except np.linalg.LinAlgError as exc:
            raise InputError("K(z) has a pole at z = 1; its DC gain is infinite") from exc

    def __repr__(self) -> str:
        S = self.system
        if self.is_static:
            return f"Baseline(static, nx={S.ninputs}, nu={S.noutputs}, K={S.D.tolist()})"
        return f"Baseline(K(z), nstates={S.nstates}, nx={S.ninputs}, nu={S.noutputs})"

    def to_dict(self) -> dict[str, Any]:
        """Return the controller matrices as nested lists (JSON-ready)."""
        S = self.system
        return {"static": self.is_static, **matrix_dict(A=S.A, B=S.B, C=S.C, D=S.D)}


def _one_d_gain(K: Any, nx: int, nu: int) -> Any:
    """Read a 1-D static ``K`` as the row of a one-input or the column of a one-state plant."""
    if not isinstance(K, (list, np.ndarray)):
        return K
    try:
        k = np.asarray(K)
    except ValueError:  # a ragged list: as_system names it
        return K
    if k.ndim != 1:
        return K
    if nu == 1 and k.size == nx:
        return k.reshape(1, nx)
    if nx == 1 and k.size == nu:
        return k.reshape(nu, 1)
    raise DimensionError(
        f"K is 1-D with {k.size} entries; give the {nu} x {nx} gain (nu x nx) as a 2-D array "
        "(a 1-D K is read as the row of a one-input plant or the column of a one-state plant)"
    )


def as_baseline(K: Any, *, nx: int, nu: int) -> Baseline:
    """Interpret ``K`` as the baseline controller of a plant with ``nx`` states and ``nu`` inputs.

    Parameters
    ----------
    K : Baseline, array_like or system
        A static gain (``nu x nx`` matrix; a scalar when ``nx = nu = 1``; a 1-D array is the
        row of a one-input plant or the column of a one-state plant) giving
        ``u_base = -K x``, or a discrete LTI controller ``K(z)`` in any form :func:`as_system`
        accepts (``DiscreteSystem``, tuple ``(A, B, C, D)``, python-control or scipy discrete
        system), with ``nx`` inputs and ``nu`` outputs, giving ``u_base = -K(z) x``.
    nx, nu : int
        Plant dimensions.

    Returns
    -------
    Baseline
        ``K`` itself if it is a :class:`Baseline`, else a new one around ``as_system(K)`` (a
        static gain becomes a system with no states and feedthrough ``K``).

    Raises
    ------
    DimensionError
        If ``K`` does not map ``nx`` states to ``nu`` inputs.

    Examples
    --------
    >>> Kz = as_baseline(([[0.5]], [[1.0]], [[1.0]], [[0.0]]), nx=1, nu=1)   # K(z) = 1/(z - 0.5)
    >>> Kz.is_static, Kz.gain   # DC gain K(1) = 2
    (False, array([[2.]]))
    """
    if isinstance(K, Baseline):
        S = K.system
    else:
        S = as_system(_one_d_gain(K, nx, nu), "K")
    if S.ninputs != nx or S.noutputs != nu:
        raise DimensionError(
            f"K must map the nx = {nx} plant states to nu = {nu} inputs (shape {(nu, nx)}); "
            f"found {S.noutputs} outputs and {S.ninputs} inputs (nx is the size of A, nu the "
            f"number of columns of B, which has shape {(nx, nu)}: if K is right, B has the "
            "wrong shape)"
        )
    return K if isinstance(K, Baseline) else Baseline(S)


def _looks_discrete(A: np.ndarray) -> bool:
    """Schur-stable ``A`` with every eigenvalue in the right half-plane: a sampled plant."""
    if A.size == 0:
        return False
    eig = np.linalg.eigvals(A)
    return bool(np.all(eig.real > 0.0) and np.max(np.abs(eig)) < 1.0)


def baseline_loop(A: np.ndarray, B: np.ndarray, base: Baseline) -> np.ndarray:
    """State matrix of the plant ``(A, B)`` in closed loop with the baseline, checked Schur.

    With ``K(z) = (AK, BK, CK, DK)`` and ``u = -(CK x_K + DK x)``, the loop on ``[x; x_K]`` is
    ``[[A - B DK, -B CK], [BK, AK]]`` (``A - B K`` for a static gain). Used by
    :func:`build_lft` and by :class:`~robust_oco_cert.oco.OCOController`.

    Raises
    ------
    NotStabilizingError
        If the loop has an eigenvalue of modulus ``>= 1 - STABILITY_MARGIN`` (named in the
        message).
    """
    S = base.system
    A_loop = np.block([[A - B @ S.D, -B @ S.C], [S.B, S.A]])
    lam = dominant_eigenvalue(A_loop)
    if lam is not None:
        what = "A - B K" if base.is_static else "the closed loop of the plant (A, B) and K(z)"
        raise NotStabilizingError(
            "K does not stabilise the nominal plant: eigenvalue "
            f"{format_eigenvalue(lam)} of {what} has "
            f"modulus {abs(lam):.12g} >= 1 - {STABILITY_MARGIN:g}"
            + ("" if _looks_discrete(A) else
               continuous_time_hint(A_loop, what) or continuous_time_hint(A, "A"))
        )
    return A_loop


# --------------------------------------------------------------------------------------------
# The interconnection P
# --------------------------------------------------------------------------------------------
