r"""Certified H-infinity norms (induced l2 gains) of stable discrete LTI systems.

For a Schur-stable system ``G(z) = C (zI - A)^{-1} B + D`` the induced ``l2 -> l2`` norm is the
H-infinity norm ``||G||_inf = max_{w in [0, pi]} sigma_max(G(e^{jw}))``. :func:`hinf_norm`
returns a bracket ``lower <= ||G||_inf <= upper`` (a :class:`HinfBound`), never a bare float.

What is certified
-----------------
``upper`` is certified for the system defined by the given floating-point matrices. It comes
with a matrix ``X = X'`` for which the bounded-real (KYP) inequality ``L(X, gamma) < 0``,
``X > 0`` is *verified* in floating point, with a bound on every rounding error, by
:func:`~robust_oco_cert.bounded_real.kyp_lmi_check` (the inequality, the check and where the
candidates ``X`` come from are described in :mod:`robust_oco_cert.bounded_real`). Only the
verification counts, so neither Riccati nor solver error can break the certificate. The bracket
is widened (the gap doubled) until a certificate verifies. By default the tightest verified
bracket is returned; if an explicit ``rtol`` needs more,
:class:`~robust_oco_cert.exceptions.NumericalError` says which ``rtol`` works.

``lower`` is the largest ``sigma_max(G(e^{jw}))`` over the frequencies that were evaluated (a
grid refined around the poles, then the two-step Bruinsma-Steinbuch iteration on the
symplectic pencil, then a local Brent search), reduced by a first-order rounding-error estimate
``8 (n + m + p) u kappa`` (``kappa`` the computed condition number of ``e^{jw} I - A``). It is a
lower bound up to that estimate (not an interval-arithmetic enclosure); every certificate of
this package uses only ``upper``.

References
----------
.. [1] N. A. Bruinsma, M. Steinbuch, "A fast algorithm to compute the H-infinity norm of a
   transfer function matrix", Systems & Control Letters 14(4), 1990.
   doi:10.1016/0167-6911(90)90049-Z
.. [2] S. Boyd, L. El Ghaoui, E. Feron, V. Balakrishnan, *Linear Matrix Inequalities in System
   and Control Theory*, SIAM, 1994 (bounded-real lemma). doi:10.1137/1.9781611970777
.. [3] N. J. Higham, *Accuracy and Stability of Numerical Algorithms*, 2nd ed., SIAM, 2002.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validation import check_positive, read_only
from .bounded_real import KYPCheck, kyp_lmi_check, riccati_candidates, sdp_candidate
from .exceptions import InputError, NumericalError
from .rounding import UNIT_ROUNDOFF, directed
from .systems import DiscreteSystem, as_system

__all__ = [
    "HinfBound",
    "KYPCheck",
    "hinf_norm",
    "kyp_lmi_check",
    "frequency_response_sigma",
    "unimodular_frequencies",
    "control_hinf_norm",
]

#: Number of points of the uniform part of the initial frequency grid on ``[0, pi]``.
_GRID_POINTS = 512
#: Eigenvalues of the symplectic pencil with ``| |z| - 1 | <`` this are taken as unimodular.
_UNIMODULAR_TOL = 1e-6
#: Relative step of the Bruinsma-Steinbuch iteration (``gamma = (1 + 2 tol) * lower``).
_BS_TOL = 1e-12
#: Gap aimed at by :func:`hinf_norm` when no ``rtol`` is given.
DEFAULT_RTOL = 1e-9
#: Largest number of doublings of the gap of the bounded-real certificate.
_MAX_CERT_ATTEMPTS = 48
#: Number of (smallest) gaps at which the SDP candidate is tried when Riccati's does not verify.
_SDP_ATTEMPTS = 3
#: Most states for which the SDP candidate is tried: its cvxpy problem takes about 6 s and
#: 0.4 GB at 48 states, 200 s and 3.4 GB at 100 (2-core machine).
SDP_MAX_STATES = 48


@dataclass(frozen=True, eq=False)
class HinfBound:
    """Certified bracket of the H-infinity norm of a stable discrete LTI system.

    Attributes
    ----------
    lower, upper : float
        ``lower <= ||G||_inf <= upper``; ``upper`` is certified (module docstring), ``lower`` is
        an evaluated ``sigma_max`` reduced by a rounding-error estimate.
    peak_frequency : float
        Frequency ``w`` in ``[0, pi]`` (rad/sample) at which ``lower`` was attained.
    method : str
        How the bounds were obtained.
    system : DiscreteSystem
        The system the bounds are for.
    certificate : ndarray, shape (n, n)
        The matrix ``X`` of the verified bounded-real inequality at ``gamma = upper``
        (empty for a static gain, whose norm is ``sigma_max(D)``).
    check : KYPCheck or None
        The verification of ``X`` (``None`` for a static gain).
    rtol : float or None
        Requested relative gap (``upper - lower <= rtol * upper`` holds), or ``None`` when the
        tightest certifiable bracket was asked for (see :attr:`achieved_rtol`).
    evaluations : int
        Number of frequency-response evaluations.

    Examples
    --------
    >>> hb = hinf_norm(([[-0.5]], [[1.0]], [[1.0]], [[0.0]]))   # 1/(z + 0.5): peak 2 at w = pi
    >>> round(hb.upper, 5), round(hb.peak_frequency, 6), hb.verify()
    (2.0, 3.141593, True)
    """

    lower: float
    upper: float
    peak_frequency: float
    method: str
    system: DiscreteSystem
    certificate: np.ndarray
    check: KYPCheck | None
    rtol: float | None
    evaluations: int

    @property
    def gap(self) -> float:
        """Width ``upper - lower`` of the bracket."""
        return self.upper - self.lower

    @property
    def achieved_rtol(self) -> float:
        """Relative gap ``(upper - lower) / upper`` of the bracket (0 for a zero system)."""
        return self.gap / self.upper if self.upper > 0 else 0.0

    def verify(self) -> bool:
        """Recompute the bounded-real check of :attr:`certificate` at ``upper`` (no solver).

        For a static gain the bound is re-derived from the singular values of ``D``.
        """
        G = self.system
        if G.nstates == 0 or self.check is None:
            s = float(np.linalg.norm(G.D, 2)) if G.D.size else 0.0
            return s * (1.0 + _static_rel_err(G)) <= self.upper
        g2 = _gamma_squared_below(self.upper)
        chk = kyp_lmi_check(
            G.A, G.B, G.C, G.D, self.certificate, np.eye(G.noutputs), g2 * np.eye(G.ninputs)
        )
        return chk.certified

    def __repr__(self) -> str:
        return (
            f"HinfBound(lower={directed(self.lower, 10, up=False)}, "
            f"upper={directed(self.upper, 10, up=True)}, "
            f"peak_frequency={self.peak_frequency:.6g}, gap={self.gap:.3g})"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the certificate matrix as nested lists)."""
        return {
            "lower": self.lower, "upper": self.upper, "peak_frequency": self.peak_frequency,
            "method": self.method, "rtol": self.rtol, "achieved_rtol": self.achieved_rtol,
            "evaluations": self.evaluations,
            "certificate": self.certificate.tolist(),
            "check": None if self.check is None else self.check.to_dict(),
        }


def _static_rel_err(G: DiscreteSystem) -> float:
    return 10.0 * (G.noutputs + G.ninputs + 1) * UNIT_ROUNDOFF


def _gamma_squared_below(upper: float) -> float:
    """Return ``fl(upper^2)`` rounded down by two ulps, so that ``sqrt(g2) <= upper``.

    Hence ``||G|| < sqrt(g2)`` implies ``||G|| < upper``.
    """
    g2 = upper * upper
    return float(np.nextafter(np.nextafter(g2, 0.0), 0.0))


def frequency_response_sigma(sys: Any, omegas: Any) -> np.ndarray:
    """Largest singular value of ``G(e^{jw})`` at each frequency ``w`` (rad/sample).

    Parameters
    ----------
    sys : system-like
        Anything :func:`~robust_oco_cert.systems.as_system` accepts.
    omegas : array_like
        Frequencies in rad/sample.

    Returns
    -------
    ndarray
        ``sigma_max(G(e^{jw}))`` for each ``w`` (``inf`` where ``e^{jw}`` is a pole).

    Examples
    --------
    >>> float(frequency_response_sigma(([[0.5]], [[1.0]], [[1.0]], [[0.0]]), [0.0])[0])
    2.0
    """
    G = as_system(sys, "sys")
    w = np.atleast_1d(np.asarray(omegas, dtype=float))
    return _sigma(G, w)


#: Complex entries of ``e^{jw} I - A`` formed at once (the frequencies are taken in chunks).
_SIGMA_CHUNK_ENTRIES = 2**22


def _sigma(G: DiscreteSystem, w: np.ndarray) -> np.ndarray:
    """``sigma_max(G(e^{jw}))`` for each ``w`` (``inf`` at a pole), in chunks of frequencies."""
    n = G.nstates
    if n == 0:
        s0 = float(np.linalg.norm(G.D, 2)) if G.D.size else 0.0
        return np.full(w.shape, s0)
    step = max(1, _SIGMA_CHUNK_ENTRIES // (n * n))
    if w.size > step:
        return np.concatenate([_sigma(G, w[i : i + step]) for i in range(0, w.size, step)])
    z = np.exp(1j * w)
    Mz = z[:, None, None] * np.eye(n)[None] - G.A[None]
    with np.errstate(all="ignore"):
        try:
            Xz = np.linalg.solve(Mz, np.broadcast_to(G.B.astype(complex), (w.size, n, G.ninputs)))
        except np.linalg.LinAlgError:  # a pole on the grid: evaluate one by one
            if w.size == 1:
                return np.full(1, np.inf)
            return np.concatenate([_sigma(G, w[i : i + 1]) for i in range(w.size)])
        Hz = G.C[None] @ Xz + G.D[None]
        s = np.linalg.svd(Hz, compute_uv=False)[:, 0]
    return np.where(np.isfinite(s), s, np.inf)


def _kappa(G: DiscreteSystem, w: float) -> float:
    """Return the computed condition number ``kappa(e^{jw} I - A)`` (``inf`` if singular)."""
    with np.errstate(all="ignore"):
        k = float(np.linalg.cond(np.exp(1j * w) * np.eye(G.nstates) - G.A))
    return k if math.isfinite(k) else math.inf


def _initial_grid(G: DiscreteSystem) -> np.ndarray:
    """Uniform grid, a logarithmic grid near ``w = 0`` and points around every pole angle."""
    w = [np.linspace(0.0, np.pi, _GRID_POINTS), np.geomspace(1e-6, 1e-1, 60)]
    if G.nstates:
        lam = np.linalg.eigvals(G.A)
        theta = np.abs(np.angle(lam))
        damp = np.maximum(1.0 - np.abs(lam), 1e-8)
        offs = np.array([-3.0, -1.0, -0.3, 0.0, 0.3, 1.0, 3.0])
        w.append((theta[:, None] + damp[:, None] * offs[None]).ravel())
    out = np.concatenate(w)
    return np.unique(np.clip(out, 0.0, np.pi))


def _symplectic_pencil(G: DiscreteSystem, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """Deflated ``2n x 2n`` symplectic pencil ``(H, J)`` of ``gamma^2 I - G~ G``.

    As in scipy's ``solve_discrete_are``: ``gamma`` is a singular value of ``G(e^{jw})`` iff
    ``e^{jw}`` is one of its generalized eigenvalues (for ``A`` without eigenvalues on the unit
    circle).
    """
    A, B, C, D = G.A, G.B, G.C, G.D
    n, m = B.shape
    Q, S, R = C.T @ C, C.T @ D, D.T @ D - gamma**2 * np.eye(m)
    H = np.zeros((2 * n + m, 2 * n + m))
    H[:n, :n], H[:n, 2 * n:] = A, B
    H[n:2 * n, :n], H[n:2 * n, n:2 * n], H[n:2 * n, 2 * n:] = -Q, np.eye(n), -S
    H[2 * n:, :n], H[2 * n:, 2 * n:] = S.T, R
    J = np.zeros_like(H)
    J[:n, :n], J[n:2 * n, n:2 * n], J[2 * n:, n:2 * n] = np.eye(n), A.T, -B.T
    q, _ = np.linalg.qr(H[:, -m:], mode="complete")
    return q[:, m:].T @ H[:, : 2 * n], q[:, m:].T @ J[:, : 2 * n]


def unimodular_frequencies(sys: Any, gamma: float) -> np.ndarray:
    """Frequencies ``w`` in ``[0, pi]`` at which ``gamma`` is a singular value of ``G(e^{jw})``.

    Computed from the unimodular generalized eigenvalues of the deflated symplectic pencil
    (tolerance ``| |z| - 1 | < 1e-6``). This is the classical (uncertified) bisection test:
    no such frequency means ``gamma`` is above the H-infinity norm, but it is numerically fragile
    near the norm; :func:`hinf_norm` only uses it to locate peaks.

    Examples
    --------
    >>> w = unimodular_frequencies(([[0.5]], [[1.0]], [[1.0]], [[0.0]]), 1.0)
    >>> bool(abs(w[0] - np.arccos(0.25)) < 1e-9)   # |e^{jw} - 0.5| = 1 <=> cos w = 1/4
    True
    """
    G = as_system(sys, "sys")
    check_positive(gamma, "gamma")
    if G.nstates == 0:
        return np.zeros(0)
    import scipy.linalg as sla  # lazy, as in kyp_lmi_check

    H, J = _symplectic_pencil(G, float(gamma))
    with np.errstate(all="ignore"):
        z = sla.eigvals(H, J)
    z = z[np.isfinite(z)]
    z = z[np.abs(np.abs(z) - 1.0) < _UNIMODULAR_TOL]
    return np.unique(np.abs(np.angle(z)))


class _Peak:
    """Running maximum of ``sigma_max(G(e^{jw}))`` over the evaluated frequencies."""

    def __init__(self, G: DiscreteSystem) -> None:
        self.G, self.best, self.w, self.kappa, self.count = G, -1.0, 0.0, 1.0, 0

    def eval(self, w: np.ndarray) -> np.ndarray:
        w = np.atleast_1d(w)
        s = _sigma(self.G, w)
        self.count += s.size
        finite = np.isfinite(s)
        if np.any(finite):
            i = int(np.argmax(np.where(finite, s, -1.0)))
            if s[i] > self.best:  # the condition number is needed at the best point only
                self.best, self.w = float(s[i]), float(w[i])
                self.kappa = _kappa(self.G, self.w) if self.G.nstates else 1.0
        return s

    def lower(self) -> float:
        G = self.G
        rel = 8.0 * (G.nstates + G.ninputs + G.noutputs) * UNIT_ROUNDOFF * self.kappa
        return max(self.best * (1.0 - rel), 0.0)


def _search_peak(G: DiscreteSystem) -> _Peak:
    pk = _Peak(G)
    pk.eval(_initial_grid(G))
    for _ in range(30):  # Bruinsma-Steinbuch two-step iteration
        gam = pk.best * (1.0 + 2.0 * _BS_TOL)
        if gam <= 0.0:
            break
        ws = unimodular_frequencies(G, gam)
        if ws.size == 0:
            break
        cand = np.concatenate([ws, 0.5 * (ws[:-1] + ws[1:])]) if ws.size > 1 else ws
        before = pk.best
        pk.eval(cand)
        if pk.best <= before * (1.0 + _BS_TOL):
            break
    # local refinement around the best point
    h = np.pi / _GRID_POINTS
    lo, hi = max(pk.w - h, 0.0), min(pk.w + h, np.pi)
    if hi > lo:
        from scipy.optimize import minimize_scalar  # lazy: scipy.optimize costs ~0.3 s

        minimize_scalar(
            lambda x: -float(pk.eval(np.array([x]))[0]), bounds=(lo, hi), method="bounded",
            options={"xatol": 1e-12},
        )
    return pk


def hinf_norm(sys: Any, *, rtol: float | None = None) -> HinfBound:
    """Certified bracket of the H-infinity norm (induced l2 gain) of a stable discrete system.

    Parameters
    ----------
    sys : system-like
        Anything :func:`~robust_oco_cert.systems.as_system` accepts; must be Schur stable.
    rtol : float or None, optional
        Required relative gap ``upper - lower <= rtol * upper``. ``None`` (default): the
        tightest bracket that can be certified, aiming at :data:`DEFAULT_RTOL`; the gap reached
        is :attr:`HinfBound.achieved_rtol`.

    Returns
    -------
    HinfBound
        ``lower`` from evaluated frequencies, ``upper`` from a verified bounded-real inequality
        (module docstring says exactly what is certified).

    Raises
    ------
    UnstableSystemError
        If ``rho(A) >= 1 - 1e-12``: the H-infinity norm is not the induced l2 gain (infinite).
    NumericalError
        If an explicit ``rtol`` cannot be met (the message names the gap that can be
        certified), or if no bounded-real certificate verifies at all (with any ``rtol``).

    Notes
    -----
    The candidate gaps are ``2^k g0`` with ``g0 = max(0.2 rtol, 64 u) * lower``. The Riccati
    candidate is tried from ``k = 0`` upwards until one verifies; when that is not at ``k = 0``,
    the SDP candidate is tried at the first three gaps (at most three SDP solves) and the
    smallest verified gap is returned.

    Examples
    --------
    >>> hb = hinf_norm(([[0.9]], [[0.1]], [[1.0]], [[0.0]]))   # 0.1/(z - 0.9): peak 1 at w = 0
    >>> hb.lower <= 1.0 <= hb.upper and hb.achieved_rtol <= 1e-9
    True

    A repeated pole (a Jordan block) is certified as tightly:

    >>> a = 0.978515625   # G = 10 / (z - a)^2, peak 10 / (1 - a)^2 at w = 0
    >>> hb = hinf_norm(([[a, 1.0], [0.0, a]], [[0.0], [10.0]], [[1.0, 0.0]], [[0.0]]))
    >>> hb.lower <= 10 / (1 - a) ** 2 <= hb.upper and hb.achieved_rtol <= 1e-9
    True
    """
    G = as_system(sys, "sys")
    target = DEFAULT_RTOL if rtol is None else check_positive(rtol, "rtol")
    if target >= 1:
        raise InputError(f"rtol must be in (0, 1); found {rtol!r}")
    if G.nstates == 0 or not np.any(G.B) or not np.any(G.C):
        return _static_bound(G, rtol)
    G.check_stable()
    pk = _search_peak(G)
    lb = pk.lower()
    # size of the state response, for the perturbation eps of the Riccati equation
    Gx = DiscreteSystem(G.A, G.B, np.eye(G.nstates), np.zeros((G.nstates, G.ninputs)))
    hx = max(float(np.max(_sigma(Gx, _initial_grid(G)))), 1e-300)
    scale = max(lb, float(np.linalg.norm(G.D, 2)), np.finfo(float).tiny)
    gap0 = max(0.2 * target, 64.0 * UNIT_ROUNDOFF) * scale

    def attempt(k: int, how: str) -> tuple[float, np.ndarray, KYPCheck] | None:
        gap = gap0 * 2.0**k
        gamma, gamma_p = lb + gap, lb + 0.5 * gap
        cands: Iterable[np.ndarray]
        if how == "Riccati":
            cands = riccati_candidates(G, gamma_p, (gamma_p**2 - lb**2) / (4.0 * hx**2))
        else:
            X = sdp_candidate(G, gamma)
            cands = [] if X is None else [X]
        g2 = _gamma_squared_below(gamma)
        for X in cands:
            chk = kyp_lmi_check(G.A, G.B, G.C, G.D, X, np.eye(G.noutputs),
                                g2 * np.eye(G.ninputs))
            if chk.certified:
                return gamma, X, chk
        return None

    found, how = None, "Riccati"
    k_ric = None
    for k in range(_MAX_CERT_ATTEMPTS):
        found = attempt(k, "Riccati")
        if found is not None:
            k_ric = k
            break
    sdp_ok = G.nstates <= SDP_MAX_STATES
    if k_ric != 0 and sdp_ok:  # the SDP candidate at the smallest gaps (all if Riccati never did)
        for k in range(_MAX_CERT_ATTEMPTS if k_ric is None else min(_SDP_ATTEMPTS, k_ric)):
            sdp = attempt(k, "SDP")
            if sdp is not None:
                found, how = sdp, "SDP"
                break
    if found is None:
        raise NumericalError(
            f"no bounded-real certificate could be verified up to gamma = "
            f"{lb + gap0 * 2.0**_MAX_CERT_ATTEMPTS:.6g} (lower bound {lb:.10g}); the system may "
            "be too ill-conditioned"
            + ("" if sdp_ok else f" (the SDP candidate is not tried above {SDP_MAX_STATES} "
                                 f"states; this system has {G.nstates})")
        )
    gamma, X, chk = found
    if rtol is not None and gamma - lb > rtol * gamma:
        raise NumericalError(
            f"the H-infinity norm could only be certified with a relative gap of "
            f"{(gamma - lb) / gamma:.3g} > rtol = {rtol:g} (lower {lb:.10g}, upper "
            f"{gamma:.10g}); use rtol >= {2 * (gamma - lb) / gamma:.2g} or rtol=None"
        )
    return HinfBound(
        lower=lb, upper=gamma, peak_frequency=pk.w,
        method="frequency grid + Bruinsma-Steinbuch peak search; upper: verified "
               f"bounded-real inequality ({how} certificate)",
        system=G, certificate=read_only(X), check=chk, rtol=rtol, evaluations=pk.count,
    )


def _static_bound(G: DiscreteSystem, rtol: float | None) -> HinfBound:
    s = float(np.linalg.norm(G.D, 2)) if G.D.size else 0.0
    rel = _static_rel_err(G)
    if rtol is not None and s > 0 and 2.0 * rel > rtol * (1.0 + rel):
        raise NumericalError(
            f"the norm of a static gain is certified with a relative gap of {2 * rel:.3g} > "
            f"rtol = {rtol:g}; use rtol >= {4 * rel:.2g} or rtol=None"
        )
    return HinfBound(
        lower=s * (1.0 - rel), upper=s * (1.0 + rel), peak_frequency=0.0,
        method="static gain: largest singular value of D", system=G,
        certificate=read_only(np.zeros((0, 0))), check=None, rtol=rtol, evaluations=1,
    )


def control_hinf_norm(sys: Any, *, tol: float = 1e-10) -> float:
    """H-infinity norm by python-control's ``system_norm(p="inf")``, as an independent check.

    python-control 0.10 (without slycot) rejects discrete systems with a pole at ``z = 0`` and
    mis-sizes its Hamiltonian when ``D`` is not square. This wrapper pads ``G`` with zero rows or
    columns (the norm is unchanged) and, when ``A`` has an eigenvalue near 0, passes the
    continuous-time system of the inverse bilinear transform ``z = (1 + s/2)/(1 - s/2)``
    instead, whose H-infinity norm is the same (the unit circle maps onto the imaginary axis).
    The result is python-control's bisection value, not a certified bound.

    Parameters
    ----------
    sys : system-like
        Stable discrete system.
    tol : float, optional
        Relative tolerance passed to ``control.system_norm``.

    Returns
    -------
    float

    Examples
    --------
    >>> round(control_hinf_norm(([[0.9]], [[0.1]], [[1.0]], [[0.0]])), 6)
    1.0
    """
    import control

    G = as_system(sys, "sys")
    G.check_stable()
    p, m = G.noutputs, G.ninputs
    k = max(p, m)
    B = np.hstack([G.B, np.zeros((G.nstates, k - m))])
    C = np.vstack([G.C, np.zeros((k - p, G.nstates))])
    D = np.zeros((k, k))
    D[:p, :m] = G.D
    if G.nstates == 0:
        return float(np.linalg.norm(D, 2))
    A = G.A
    if np.any(np.isclose(np.linalg.eigvals(A), 0.0)):
        n = A.shape[0]
        inv = np.linalg.inv(A + np.eye(n))
        sys_ct = control.ss(2 * (A - np.eye(n)) @ inv, 2 * inv @ B, 2 * C @ inv,
                            D - C @ inv @ B)
        return float(control.system_norm(sys_ct, p="inf", tol=tol))
    return float(control.system_norm(control.ss(A, B, C, D, True), p="inf", tol=tol))
