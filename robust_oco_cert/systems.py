"""Discrete-time LTI systems: one frozen container and one conversion point.

Every public function of the toolkit that takes a system calls :func:`as_system`, so the accepted
forms (matrices, tuples, python-control and scipy objects) and their checks live here only.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._validation import (
    as_finite_array,
    as_matrix,
    check_count,
    check_nonnegative,
    check_positive,
    read_only,
)
from .exceptions import ContinuousTimeError, DimensionError, InputError, UnstableSystemError

__all__ = [
    "DiscreteSystem",
    "as_system",
    "as_plant",
    "markov",
    "continuous_time_hint",
    "spectral_radius",
    "series",
    "STABILITY_MARGIN",
]

#: Largest number of floats :func:`markov` allocates (2 GiB of float64).
MAX_RESPONSE_ELEMENTS = 2**28

#: ``rho(A) >= 1 - STABILITY_MARGIN`` is treated as unstable or marginally stable.
STABILITY_MARGIN = 1e-12

_CT_HINT = (
    "robust_oco_cert works in discrete time only; discretise first, e.g. with "
    "control.sample_system(sys, Ts) or scipy.signal.cont2discrete((A, B, C, D), Ts)"
)


def continuous_time_hint(A: Any, name: str = "A") -> str:
    """Hint for a matrix that fails the discrete-time stability test but looks continuous-time.

    Parameters
    ----------
    A : array_like
        Square state matrix that was found not Schur stable.
    name : str, optional
        How the message calls ``A``.

    Returns
    -------
    str
        ``""`` unless every eigenvalue of ``A`` has negative real part (``A`` is Hurwitz, the
        stability of a continuous-time model) while some has modulus ``>= 1``; then a clause,
        starting with ``"; "``, that suggests discretising a continuous-time model.

    Examples
    --------
    >>> continuous_time_hint([[-2.0]]).split(":")[0]
    '; A is Hurwitz (every eigenvalue has negative real part) but not Schur stable'
    >>> continuous_time_hint([[0.5]])
    ''
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    if A.size == 0:
        return ""
    eig = eigenvalues(A)
    if not (np.all(eig.real < 0.0) and np.max(np.abs(eig)) >= 1.0 - STABILITY_MARGIN):
        return ""
    return (f"; {name} is Hurwitz (every eigenvalue has negative real part) but not Schur "
            f"stable: if it comes from a continuous-time model, {_CT_HINT}")


@dataclass(frozen=True, eq=False)
class DiscreteSystem:
    """Discrete-time LTI system ``x+ = A x + B u``, ``y = C x + D u`` (arrays are read-only).

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices of shapes ``(n, n)``, ``(n, m)``, ``(p, n)``, ``(p, m)``.
        ``n = 0`` (a static gain) is allowed.
    dt : float or True, optional
        Sampling time; ``True`` means discrete time with unspecified period (python-control's
        convention).

    Examples
    --------
    >>> G = DiscreteSystem([[0.9]], [[0.1]], [[1.0]], [[0.0]])
    >>> G.nstates, G.ninputs, G.noutputs
    (1, 1, 1)
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float | bool = True
    _checked: bool = field(default=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        D = as_matrix(self.D, "D")
        p, m = D.shape
        A = as_finite_array(self.A, "A")
        n = 0 if A.size == 0 else (1 if A.ndim == 0 else A.shape[0])
        A = A.reshape(n, n) if A.ndim < 2 and A.size == n * n else A
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise DimensionError(f"A must be square; found shape {A.shape}")
        B = _reshape_block(self.B, "B", n, m)
        C = _reshape_block(self.C, "C", p, n)
        dt = self.dt
        if dt is None or dt is False or (
            not isinstance(dt, bool) and check_nonnegative(dt, "dt") == 0.0
        ):
            raise ContinuousTimeError(
                _dt_message("DiscreteSystem", dt) if dt is None
                else f"dt={dt!r} denotes a continuous-time system; {_CT_HINT}"
            )
        if not isinstance(dt, bool):
            dt = check_positive(dt, "dt")
        for name, value in (("A", A), ("B", B), ("C", C), ("D", D)):
            object.__setattr__(self, name, read_only(value))
        object.__setattr__(self, "dt", dt)
        object.__setattr__(self, "_checked", True)

    @property
    def nstates(self) -> int:
        """Number of states ``n``."""
        return int(self.A.shape[0])

    @property
    def ninputs(self) -> int:
        """Number of inputs ``m``."""
        return int(self.B.shape[1])

    @property
    def noutputs(self) -> int:
        """Number of outputs ``p``."""
        return int(self.C.shape[0])

    @property
    def spectral_radius(self) -> float:
        """Spectral radius of ``A`` (0 for a static gain)."""
        return spectral_radius(self.A)

    def check_stable(self, name: str = "system") -> None:
        """Raise :class:`UnstableSystemError` unless ``rho(A) < 1 - STABILITY_MARGIN``."""
        if self.nstates == 0:
            return
        eig = eigenvalues(self.A)
        k = int(np.argmax(np.abs(eig)))
        if abs(eig[k]) >= 1.0 - STABILITY_MARGIN:
            raise UnstableSystemError(
                f"{name} is not stable: eigenvalue {eig[k]:.6g} of its state matrix A has "
                f"modulus {abs(eig[k]):.12g} >= 1 - {STABILITY_MARGIN:g}; an induced norm exists "
                "only for Schur-stable systems" + continuous_time_hint(self.A, f"{name}'s A")
            )

    def __getitem__(self, key: tuple[Any, Any]) -> DiscreteSystem:
        """Sub-system ``sys[rows, cols]`` (outputs, inputs), like python-control."""
        rows, cols = key
        r = np.arange(self.noutputs)[rows]
        c = np.arange(self.ninputs)[cols]
        r, c = np.atleast_1d(r), np.atleast_1d(c)
        return DiscreteSystem(self.A, self.B[:, c], self.C[r, :], self.D[np.ix_(r, c)], self.dt)

    def __repr__(self) -> str:
        return (
            f"DiscreteSystem(nstates={self.nstates}, ninputs={self.ninputs}, "
            f"noutputs={self.noutputs}, dt={self.dt!r}, rho={self.spectral_radius:.6g})"
        )

    def to_control(self) -> Any:
        """Return the equivalent python-control ``StateSpace``."""
        import control

        return control.ss(self.A, self.B, self.C, self.D, self.dt)


def _dt_message(name: str, dt: Any) -> str:
    """Why a sampling time ``dt`` is refused (python-control's timebase conventions)."""
    if dt is None:
        return (
            f"{name} has dt=None, which python-control reads as an unspecified timebase (neither "
            "continuous nor discrete); robust_oco_cert needs a discrete-time system: give its "
            "sampling time, or dt=True for discrete time with an unspecified period. If it is "
            "a continuous-time model, discretise it first, e.g. with control.sample_system(sys, "
            "Ts) or scipy.signal.cont2discrete((A, B, C, D), Ts)"
        )
    return f"{name} is continuous-time (dt={dt!r}); {_CT_HINT}"


def _reshape_block(value: Any, name: str, rows: int, cols: int) -> np.ndarray:
    arr = as_finite_array(value, name)
    if arr.size == 0 and rows * cols == 0:
        return np.zeros((rows, cols))
    if arr.ndim < 2 and arr.size == rows * cols:
        arr = arr.reshape(rows, cols)
    if arr.shape != (rows, cols):
        raise DimensionError(
            f"{name} has the wrong shape; expected {(rows, cols)} instead of {arr.shape}"
        )
    return arr


#: Matrices with at least this many rows have their eigenvalues cached by content.
EIG_CACHE_MIN = 64

_EIG_CACHE: dict[tuple[tuple[int, ...], bytes], np.ndarray] = {}


def eigenvalues(A: np.ndarray) -> np.ndarray:
    """Eigenvalues of the square float matrix ``A`` (read-only array).

    A triangular ``A`` gives its diagonal exactly. Otherwise ``A`` is balanced first (a
    similarity by powers of two, exact: entries scaled like ``1e-300`` and ``1e300`` otherwise
    hide an eigenvalue of modulus 1.1 as 0.5). A large ``A`` is looked up by content first,
    since building a loop, checking its stability and bounding its norm meet the same
    ``A - B K`` several times (the last few matrices are kept).
    """
    if not np.any(np.tril(A, -1)) or not np.any(np.triu(A, 1)):
        out = np.diag(A).copy()
    elif A.shape[0] < EIG_CACHE_MIN:
        out = _balanced_eigvals(A)
    else:
        key = (A.shape, hashlib.blake2b(np.ascontiguousarray(A).tobytes(), digest_size=16)
               .digest())
        out = _EIG_CACHE.get(key)
        if out is None:
            out = _balanced_eigvals(A)
            if len(_EIG_CACHE) >= 4:
                _EIG_CACHE.pop(next(iter(_EIG_CACHE)))
            _EIG_CACHE[key] = out
    out.setflags(write=False)
    return out


def _balanced_eigvals(A: np.ndarray) -> np.ndarray:
    from scipy.linalg import matrix_balance  # lazy: keeps the package import light

    with np.errstate(invalid="ignore"):  # scipy casts its unused permutation output
        Ab = matrix_balance(A, permute=False)[0]
    return np.linalg.eigvals(Ab if np.isfinite(Ab).all() else A)


def spectral_radius(A: np.ndarray) -> float:
    """Spectral radius ``max |eig(A)|`` (0 for an empty matrix).

    Returns
    -------
    float
        Largest modulus of the eigenvalues of the square matrix ``A`` (a scalar is a 1 x 1
        matrix).

    Examples
    --------
    >>> spectral_radius([[0.5, 1.0], [0.0, -0.8]])
    0.8
    """
    A = as_finite_array(A, "A")
    if A.size == 0:
        return 0.0
    A = A.reshape(1, 1) if A.ndim == 0 else A
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise DimensionError(f"A must be a square matrix; found shape {A.shape}")
    return float(np.max(np.abs(eigenvalues(A))))


def as_system(obj: Any, name: str = "system", *, dt: float | bool | None = None) -> DiscreteSystem:
    """Convert ``obj`` to a :class:`DiscreteSystem`.

    Accepted forms: a :class:`DiscreteSystem`; a scalar, list or array (a static gain ``D``); a
    *tuple* ``(A, B, C, D)`` (discrete time); a *tuple* ``(num, den)`` of a discrete SISO transfer
    function (descending powers of ``z``);
    python-control ``StateSpace`` / ``TransferFunction`` with a discrete time base; scipy
    ``dlti`` (``StateSpace`` / ``TransferFunction`` / ``ZerosPolesGain`` with ``dt``).
    Continuous-time objects raise :class:`ContinuousTimeError`.

    Returns
    -------
    DiscreteSystem
        ``obj`` itself if it is one already, else a new read-only system. Matrices and tuples
        get the sampling time ``dt`` (default ``True``, unspecified); python-control and scipy
        systems keep their own.

    Examples
    --------
    >>> as_system(([[0.9]], [[0.1]], [[1.0]], [[0.0]])).nstates
    1
    >>> as_system(2.0).D
    array([[2.]])
    """
    if isinstance(obj, DiscreteSystem):
        return obj
    tdt: float | bool = True if dt is None else dt
    mod = type(obj).__module__
    if mod.startswith("control"):
        return _from_control(obj, name)
    if mod.startswith("scipy.signal"):
        return _from_scipy(obj, name)
    if isinstance(obj, tuple) and len(obj) == 4:
        A, B, C, D = obj
        return DiscreteSystem(A, B, C, D, tdt)
    if isinstance(obj, tuple) and len(obj) == 2:
        from scipy.signal import tf2ss

        num, den = (as_finite_array(v, f"{name} transfer-function coefficients") for v in obj)
        if np.ndim(num) > 1:
            raise DimensionError(f"{name}: (num, den) must describe a SISO transfer function")
        # leading zeros are dropped here: scipy warns (BadCoefficients) on a padded numerator
        num, den = (np.trim_zeros(np.atleast_1d(v), "f") for v in (num, den))
        if den.size == 0:
            raise InputError(f"{name}: the denominator of (num, den) is identically zero")
        if num.size > den.size:
            raise InputError(f"{name}: transfer function is improper (deg num > deg den)")
        if num.size == 0:  # the zero transfer function: all Markov parameters vanish
            return as_system(0.0, name, dt=tdt)
        A, B, C, D = tf2ss(num, den)
        return DiscreteSystem(A, B, C, D, tdt)
    if isinstance(obj, int | float | list | np.ndarray | np.number) and not isinstance(obj, bool):
        D = as_matrix(obj, name)
        return DiscreteSystem(np.zeros((0, 0)), np.zeros((0, D.shape[1])),
                              np.zeros((D.shape[0], 0)), D, tdt)
    raise InputError(
        f"{name}: cannot interpret an object of type {type(obj).__name__} as a discrete-time "
        "system; pass (A, B, C, D), a python-control or scipy.signal system, or a DiscreteSystem"
    )


def as_plant(plant: Any, name: str = "plant") -> DiscreteSystem:
    """Convert a nominal plant ``x+ = A x + B v`` whose output is its state.

    The OCO controller, the baseline and the estimator all act on the plant *state* ``x``
    (paper eq. (nominal-plant)), so the plant's output must be its state: ``C = I``, ``D = 0``.

    Parameters
    ----------
    plant : tuple (A, B), DiscreteSystem, python-control StateSpace or scipy dlti
        The nominal plant ``G``. A ``(A, B)`` tuple is a discrete-time plant with an
        unspecified sampling time; system objects keep their own (continuous time is refused).
    name : str, optional
        Argument name used in error messages.

    Returns
    -------
    DiscreteSystem
        ``(A, B, I, 0)`` with at least one state and one input.

    Raises
    ------
    DimensionError
        If ``A`` is not square, ``B`` has the wrong number of rows, or the plant has no state
        or no input.
    InputError
        If the plant's output is not its state (``C != I`` or ``D != 0``): say which state
        realization is meant, e.g. ``(sys.A, sys.B)``.
    ContinuousTimeError
        For a continuous-time system object.

    Examples
    --------
    >>> G = as_plant(([[0.9]], [[0.1]]))
    >>> G.nstates, G.ninputs, G.C.tolist()
    (1, 1, [[1.0]])
    """
    if isinstance(plant, tuple) and len(plant) == 2:
        A = as_matrix(plant[0], f"{name} matrix A")
        nx = A.shape[0]
        if A.shape != (nx, nx):
            raise DimensionError(
                f"{name} matrix A must be square (nx x nx); found shape {A.shape}"
            )
        if nx == 0:
            raise DimensionError(f"{name} must have at least one state; found A of shape (0, 0)")
        Bm = as_matrix(plant[1], f"{name} matrix B")  # scalars are 1 x 1, vectors columns
        if Bm.shape[0] != nx:
            raise DimensionError(
                f"{name} matrix B has the wrong number of rows; expected {nx} (the states of A), "
                f"found shape {np.shape(plant[1])}"
            )
        sys = DiscreteSystem(A, Bm, np.eye(nx), np.zeros((nx, Bm.shape[1])))
    elif isinstance(plant, tuple):
        raise InputError(
            f"{name} must be a tuple (A, B), a DiscreteSystem, a python-control StateSpace or a "
            f"scipy dlti; found a tuple of length {len(plant)}"
        )
    else:
        sys = as_system(plant, name)
        n = sys.nstates
        if n == 0:
            raise DimensionError(f"{name} must have at least one state; found a static gain")
        if sys.C.shape != (n, n) or not np.array_equal(sys.C, np.eye(n)) or np.any(sys.D):
            raise InputError(
                f"{name}: the OCO controller and the baseline feed back the plant state, so the "
                f"plant's output must be its state (C = I, D = 0); found C of shape "
                f"{sys.C.shape}{'' if sys.C.shape != (n, n) else ' that is not the identity'}"
                f"{' and D != 0' if np.any(sys.D) else ''}. Pass (A, B) of the state "
                "realization you mean, e.g. (sys.A, sys.B)"
            )
    if sys.ninputs == 0:
        raise DimensionError(f"{name} matrix B must have at least one column (input)")
    return sys


def _from_control(obj: Any, name: str) -> DiscreteSystem:
    import control

    if not isinstance(obj, control.LTI):
        raise InputError(f"{name}: unsupported python-control object {type(obj).__name__}")
    dt = obj.dt
    if dt is None or (not isinstance(dt, bool) and dt == 0) or dt is False:
        raise ContinuousTimeError(_dt_message(name, dt))
    try:
        ss = obj if isinstance(obj, control.StateSpace) else control.ss(obj)
    except control.ControlMIMONotImplemented as exc:
        raise InputError(
            f"{name}: python-control cannot convert this MIMO transfer function to state space "
            "without slycot; pass a StateSpace or (A, B, C, D) instead"
        ) from exc
    return DiscreteSystem(ss.A, ss.B, ss.C, ss.D, dt)


def _from_scipy(obj: Any, name: str) -> DiscreteSystem:
    from scipy import signal

    if not isinstance(obj, signal.lti | signal.dlti):
        raise InputError(f"{name}: unsupported scipy.signal object {type(obj).__name__}")
    if isinstance(obj, signal.lti) or getattr(obj, "dt", None) is None:
        raise ContinuousTimeError(f"{name} is a continuous-time scipy system; {_CT_HINT}")
    ss = obj.to_ss()
    return DiscreteSystem(ss.A, ss.B, ss.C, ss.D, float(obj.dt))


def markov(sys: Any, n: int) -> np.ndarray:
    """Markov parameters ``h[0] = D``, ``h[k] = C A^(k-1) B`` for ``k < n``.

    Cost: one ``n x n`` by ``n x m`` product per sample, then one batched product with ``C``.

    Returns
    -------
    ndarray, shape (n, noutputs, ninputs)
        ``h[k]`` for ``k = 0, ..., n - 1``.

    Examples
    --------
    >>> markov(([[0.5]], [[1.0]], [[2.0]], [[0.0]]), 4)[:, 0, 0].tolist()
    [0.0, 2.0, 1.0, 0.5]
    """
    G = as_system(sys, "sys")
    n = check_count(n, "n (number of samples)", minimum=None)
    if n < 1:
        raise InputError(f"n must be a positive number of samples; found {n}")
    nx, nu, ny = G.nstates, G.ninputs, G.noutputs
    if n * (nx + ny) * nu > MAX_RESPONSE_ELEMENTS:
        raise InputError(
            f"markov: n = {n} samples of a {ny} x {nu} system with {nx} states need "
            f"about {(8 * n * (nx + ny) * nu) >> 30} GiB; ask for fewer samples (the "
            "certified norm, linf_induced_norm, stores no response)"
        )
    h = np.empty((n, ny, nu))
    h[0] = G.D
    if n == 1:
        return h
    X = np.empty((n - 1, nx, nu))
    if nx:
        X[0] = G.B
        for k in range(1, n - 1):
            np.matmul(G.A, X[k - 1], out=X[k])
    else:
        X[:] = 0.0
    h[1:] = np.matmul(G.C, X)
    return h


def series(first: Any, second: Any) -> DiscreteSystem:
    """Series connection ``second @ first`` (``first`` acts on the input, in state space).

    Returns
    -------
    DiscreteSystem
        ``second(z) first(z)`` with states ``[x_first; x_second]``; the sampling time is that of
        ``first`` unless it is unspecified (``True``), then that of ``second``.

    Examples
    --------
    >>> S = series(([[0.5]], [[1.0]], [[1.0]], [[0.0]]), 2.0)   # 2 / (z - 0.5)
    >>> markov(S, 3)[:, 0, 0].tolist()
    [0.0, 2.0, 1.0]
    """
    G1, G2 = as_system(first, "first"), as_system(second, "second")
    if G2.ninputs != G1.noutputs:
        raise DimensionError(
            f"series: second system has {G2.ninputs} inputs but first has {G1.noutputs} outputs"
        )
    if not isinstance(G1.dt, bool) and not isinstance(G2.dt, bool) and G1.dt != G2.dt:
        raise InputError(f"series: sampling times differ (first dt={G1.dt}, second dt={G2.dt})")
    n1, n2 = G1.nstates, G2.nstates
    A = np.block([[G1.A, np.zeros((n1, n2))], [G2.B @ G1.C, G2.A]])
    B = np.vstack([G1.B, G2.B @ G1.D])
    C = np.hstack([G2.D @ G1.C, G2.C])
    D = G2.D @ G1.D
    return DiscreteSystem(A, B, C, D, G1.dt if not isinstance(G1.dt, bool) else G2.dt)
