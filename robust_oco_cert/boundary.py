r"""The exact stability boundary of the OCO loop for a known uncertainty ``Δ``.

With ``Δ`` known, the loop of the true plant ``G (I + Δ)``, the estimator ``E(z)`` and the
baseline ``K`` is LTI apart from the OCO gains. With the loop state ``s_t`` (plant, estimator,
baseline and ``Δ`` states) and the ``H − 1`` past estimates,
``z_t = [s_t; ŵ_{t−1}; …; ŵ_{t−H+1}]`` and the window ``W_t = [ŵ_t; …; ŵ_{t−H+1}] = C_z z_t``,
the controller ``u^{oco}_t = M_t W_t`` (eq. oco-control) closes the loop

.. math::  z_{t+1} = Φ(M_t) z_t, \\qquad Φ(M) = A_z + B_z M C_z,

affine in ``M`` when the estimator has no feedthrough from ``u`` (as the one-step estimator,
eq. what). The admissible set ``{M : ‖M‖_{∞→∞} ≤ β}`` (eq. constraint-set) is a polytope:
each row of ``M`` lies in an ℓ1 ball, so its vertices are the gains whose every row is
``±β e_j``. The image of the polytope under ``Φ`` is the convex hull of the vertex matrices, and
``JSR(conv Σ) = JSR(Σ)``, so the loop is stable for *every* admissible gain sequence if and only
if ``JSR{Φ(V) : V a vertex} < 1``. The joint spectral radius is non-decreasing in ``β`` (the
polytope grows and contains ``M = 0``), so the boundary is a single ``β``, bracketed below.

:func:`stability_boundary` returns the bracket ``[β, β_upper]``:

* ``β`` is **certified**: a verified extremal norm
  (:mod:`robust_oco_cert.extremal_norms`) in which every vertex matrix contracts. For
  loops of up to 4 states and 8 vertex matrices it is the invariant polytope of the witness's
  product (:func:`robust_oco_cert.extremal_norms.hull_polytope`) at ``β_upper / (1 + rtol)``;
  when the polytope keeps growing instead, its vertices' words contain a product of a larger
  rate, whose crossing lowers ``β_upper``, and the search restarts from it. Otherwise, and when no
  polytope closes, quadratic norms on lifted products, bisected;
* the witness is found by branch and bound, greedy cycles and joins of the sequences found
  (:func:`robust_oco_cert.matrix_products.best_concatenation`), repeated at each lower crossing;
* ``β_upper`` has a **witness**: a periodic vertex sequence whose one-period product has spectral
  radius ``> 1 + 1e-10`` at ``β_upper``, proven for the exact product of the stored vertex
  matrices (:func:`robust_oco_cert.matrix_products.proven_rate`; the margin covers the
  rounding of forming the loop matrices); repeated, it makes the true loop grow exponentially.

Between the two no claim is made; the boundary itself is where ``ρ(Π(β)) = 1`` for the
spectrum-maximising product, not where a simulated growth rate crosses a threshold. The
boundary of *constant* gains (an LTI ``M``) is reported as a search result: a constant gain
found to destabilise the loop, never a proof that smaller ones do not (they are only proven
stable up to the certified ``β``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._json import json_float
from ._validation import check_count, check_positive, read_only
from .adversaries import affine_error, window_realization
from .exceptions import InputError, NumericalError
from .extremal_norms import (
    MAX_LIFT_PRODUCTS,
    PolytopeNorm,
    QuadraticNorm,
    grown_as_hull,
    hull_polytope,
    quadratic_norm,
)
from .lft import DeltaLoop, Estimator, build_lft, closed_loop_with_delta
from .matrix_products import (
    WITNESS_MARGIN,
    best_concatenation,
    best_products,
    product_rate,
    proven_rate,
)
from .oco import MAX_H
from .rounding import directed
from .systems import as_plant, as_system

__all__ = [
    "SwitchedLoop",
    "switched_loop",
    "marginal_beta",
    "ConstantGainSearch",
    "StabilityBoundary",
    "stability_boundary",
]

#: Relative gap between the witness ``β`` and the certified one that is aimed at by default.
DEFAULT_RTOL = 1e-6
#: The quadratic norm is asked for ``max ‖Φ(V)‖_P ≤ 1 − this``.
_QUAD_MARGIN = 1e-7
#: Relative width at which the bisection of the certified end stops (when the first attempt,
#: just below the witness, cannot be certified), on single matrices and on lifted products.
_BISECTION_RTOL = 1e-4
_LIFTED_RTOL = 1e-3
#: Bisection steps of the certified end at most.
_MAX_BISECTIONS = 40
#: Candidates the invariant-polytope search tries (each failure gives a better one).
_MAX_CANDIDATES = 20
#: The stored witness simulation runs at ``beta_upper (1 + this)``, where growth is visible.
_DEMO_EXCESS = 0.05
#: Products kept per level by the witness search's branch and bound (divided by the number
#: of vertices), and 20 times this is its budget.
_SEARCH_PRODUCTS = 4096
#: Greedy cycle searches per candidate search, and their length.
_GREEDY_STARTS = 2
_GREEDY_STEPS = 3000
#: Largest vertex set handled.
_MAX_VERTICES = 4096
#: Most loop states handled: the extremal-norm SDPs grow fast with the states (loops of a
#: flexible structure, 2-core machine: 32 states and 32 vertex gains took 64 s and 1.1 GB; 48
#: states had used 6.6 GB and five minutes when stopped).
MAX_LOOP_STATES = 32
#: Default length of the lifted products (at most this, and at most this many products).
_DEFAULT_LIFT = 4
_LIFT_PRODUCTS = 4096


def _delta_loop(plant: Any, K: Any, uncertainty: Any, estimator: Estimator | None) -> DeltaLoop:
    """Return the baseline loop with ``Δ`` absorbed (the one place that builds the LFT)."""
    G = as_plant(plant)
    return closed_loop_with_delta(build_lft(G, K, estimator=estimator), uncertainty)


@dataclass(frozen=True, eq=False)
class SwitchedLoop:
    """The loop ``z_{t+1} = (A_z + B_z M_t C_z) z_t`` of the module docstring.

    Attributes
    ----------
    Az : ndarray, shape (nz, nz)
        Loop with ``M = 0`` (the baseline loop of the true plant, plus the window shift).
    Bz : ndarray, shape (nz, nu)
        Where ``u^{oco}`` enters.
    Cz : ndarray, shape (nw, nz)
        The window ``W_t`` (``nw = nx H``).
    H : int
        FIR length.
    nloop : int
        States of the baseline loop ``s_t`` (the first ``nloop`` entries of ``z``).

    Examples
    --------
    >>> from robust_oco_cert import lai_seiler
    >>> ex = lai_seiler("output")
    >>> sl = switched_loop((ex.A, ex.B), ex.K, ex.Delta)
    >>> sl.nz, sl.nu, sl.nw, sl.vertex_gains(1.0).ravel().tolist()
    (4, 1, 1, [1.0, -1.0])
    """

    Az: np.ndarray
    Bz: np.ndarray
    Cz: np.ndarray
    H: int
    nloop: int

    @property
    def nz(self) -> int:
        """Dimension of ``z``."""
        return int(self.Az.shape[0])

    @property
    def nu(self) -> int:
        """Rows of ``M``."""
        return int(self.Bz.shape[1])

    @property
    def nw(self) -> int:
        """Columns of ``M`` (``nx H``)."""
        return int(self.Cz.shape[0])

    @property
    def n_vertices(self) -> int:
        """Number of vertices ``(2 nw)^nu`` of the gain polytope."""
        return (2 * self.nw) ** self.nu

    def matrix(self, M: Any) -> np.ndarray:
        """``Φ(M)`` for one gain ``(nu, nw)`` or a batch ``(n, nu, nw)``."""
        return self.Az + self.Bz @ np.asarray(M, float) @ self.Cz

    def vertex_gains(self, beta: float) -> np.ndarray:
        """Return the vertices of ``{‖M‖_{∞→∞} ≤ β}`` (each row ``±β e_j``), ``(nv, nu, nw)``.

        Vertex ``v`` has in row ``r`` the code ``c_r`` (digit ``r`` of ``v`` in base ``2 nw``):
        ``+β e_{c_r}`` for ``c_r < nw`` and ``−β e_{c_r − nw}`` otherwise.
        """
        nu, nw = self.nu, self.nw
        codes = np.array(list(itertools.product(range(2 * nw), repeat=nu)), dtype=int)
        V = np.zeros((codes.shape[0], nu, nw))
        rows = np.arange(nu)
        for v, code in enumerate(codes):
            V[v, rows, code % nw] = np.where(code < nw, beta, -beta)
        return V

    def vertices(self, beta: float) -> np.ndarray:
        """``Φ(V)`` for every vertex ``V`` of :meth:`vertex_gains`."""
        return self.matrix(self.vertex_gains(beta))

    def proven_rate(self, beta: float, sequence: tuple[int, ...]) -> float:
        """Proven lower bound on ``ρ(Π)^{1/p}`` of the vertex sequence at ``beta`` (or ``0``).

        The rounding of the vertex matrices enters through
        :func:`robust_oco_cert.adversaries.affine_error`.
        """
        idx = list(sequence)
        V = self.vertex_gains(beta)[idx]
        return proven_rate(self.matrix(V), affine_error(self.Az, self.Bz, V, self.Cz))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready data."""
        return {"Az": self.Az.tolist(), "Bz": self.Bz.tolist(), "Cz": self.Cz.tolist(),
                "H": self.H, "nloop": self.nloop}


def switched_loop(
    plant: Any, K: Any, uncertainty: Any, *, H: int = 1, estimator: Estimator | None = None
) -> SwitchedLoop:
    """Build ``z_{t+1} = (A_z + B_z M_t C_z) z_t`` for a known uncertainty (module docstring).

    Parameters
    ----------
    plant : tuple (A, B), DiscreteSystem, StateSpace or dlti
        Nominal plant whose output is its state (:func:`robust_oco_cert.systems.as_plant`).
    K : array_like or system
        Baseline (static gain ``u = −K x`` or LTI ``K(z)``).
    uncertainty : system
        The known ``Δ(z)`` (``nu × nu``); the true plant is ``G (I + Δ)``.
    H : int, optional
        FIR length of the OCO gains.
    estimator : Estimator, optional
        ``E(z)``; default the one-step estimator, eq. what. It must have no feedthrough from
        ``u`` to ``ŵ`` (``D_e2 = 0``), which makes the loop affine in ``M``.

    Returns
    -------
    SwitchedLoop

    Raises
    ------
    InputError
        If the estimator has a feedthrough from ``u`` (the vertex reduction needs an affine loop).
    UnstableSystemError
        If the baseline does not stabilise the true plant.
    """
    H = check_count(H, "H", minimum=1, maximum=MAX_H)
    loop = _delta_loop(plant, K, uncertainty, estimator)
    Az, Bz, Cz, Dz = window_realization(loop, H)
    if np.any(Dz):
        raise InputError(
            "the estimator has a feedthrough from u to w_hat (D_e2 != 0): the loop is not affine "
            "in M and the vertex gains do not decide stability; use an estimator with D_e2 = 0"
        )
    n = loop.system.nstates
    return SwitchedLoop(Az=read_only(Az), Bz=read_only(Bz), Cz=read_only(Cz), H=H, nloop=n)


# --------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ConstantGainSearch:
    """A constant gain ``M`` found to destabilise the loop (search result, not a proof).

    Attributes
    ----------
    beta : float
        ``‖M‖_{∞→∞}`` of the destabilising gain found (``nan`` if none was found).
    gain : ndarray, shape (nu, nw)
        That gain.
    spectral_radius : float
        ``ρ(Φ(M)) ≥ 1``.
    directions : int
        Number of gain directions searched.
    """

    beta: float
    gain: np.ndarray
    spectral_radius: float
    directions: int

    @property
    def proven(self) -> bool:
        """Always ``False``: that no smaller constant gain destabilises the loop is not proven."""
        return False

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {"beta_found": json_float(self.beta), "gain": self.gain.tolist(),
                "spectral_radius": json_float(self.spectral_radius),
                "directions": self.directions,
                "proven": False}


@dataclass(frozen=True, eq=False)
class StabilityBoundary:
    """Result of :func:`stability_boundary`: the exact boundary lies in ``[beta, beta_upper]``.

    Attributes
    ----------
    beta : float
        Certified: for every gain sequence with ``‖M_t‖_{∞→∞} ≤ beta`` the loop is exponentially
        stable (``certificate.upper < 1``).
    beta_upper : float
        Witnessed: the periodic vertex sequence ``witness`` at ``beta_upper`` has
        ``ρ(Π)^{1/p} ≥ witness_rate > 1 + WITNESS_MARGIN``, proven for the stored loop matrices
        (``nan`` if no witness was found up to ``beta_max``).
    certified : bool
        Whether ``beta`` carries a verified certificate (``False`` only if even ``beta = 0``
        could not be certified, which cannot happen for a stable baseline loop).
    reason : str
        How the bracket was obtained.
    norm : str
        ``"linf"``: the gain sets are ``‖M_t‖_{∞→∞} ≤ β``.
    loop : SwitchedLoop
        The loop.
    certificate : PolytopeNorm or QuadraticNorm
        Extremal-norm certificate at ``beta`` (:mod:`robust_oco_cert.extremal_norms`).
    jsr_upper : float
        Its verified bound on the JSR of the vertex set at ``beta`` (``< 1``).
    witness : tuple of int
        Vertex indices of one period (:meth:`SwitchedLoop.vertex_gains` numbering).
    witness_rate : float
        Proven lower bound on ``ρ(Π(beta_upper))^{1/p}``
        (:meth:`SwitchedLoop.proven_rate`).
    growth : ndarray, shape (T,)
        ``log10 ‖x_t‖`` of the true loop driven by the witness sequence repeated at
        ``growth_beta`` from a unit impulse of ``d`` (empty without a witness; ``-inf`` at
        ``t = 0``, where ``x_0 = 0``).
    growth_beta : float
        ``beta_upper (1 + 0.05)``: at ``beta_upper`` itself the growth rate exceeds zero by
        less than the width of the bracket and is invisible in a short simulation.
    constant : ConstantGainSearch
        The constant-gain search.
    uncertainty : DiscreteSystem or None
        The known ``Δ`` the boundary is for; a safety filter built from this result rebuilds
        the loop of the wrapped controller with it and re-checks the certificate there.

    Examples
    --------
    >>> from robust_oco_cert import lai_seiler
    >>> ex = lai_seiler("output")
    >>> b = stability_boundary((ex.A, ex.B), ex.K, ex.Delta, lift=1, n_constant=0)
    >>> round(b.beta_upper, 7), b.witness_period, b.width < 1e-5
    (1.8235532, 61, True)
    >>> b.verify()
    True
    """

    beta: float
    beta_upper: float
    certified: bool
    reason: str
    norm: str
    loop: SwitchedLoop
    certificate: PolytopeNorm | QuadraticNorm
    jsr_upper: float
    witness: tuple[int, ...]
    witness_rate: float
    growth: np.ndarray
    growth_beta: float
    constant: ConstantGainSearch
    uncertainty: Any = field(default=None, repr=False)

    @property
    def width(self) -> float:
        """``beta_upper / beta − 1`` (``inf`` without a witness)."""
        if self.beta > 0 and math.isfinite(self.beta_upper):
            return self.beta_upper / self.beta - 1.0
        return math.inf

    @property
    def witness_period(self) -> int:
        """Period of the witness sequence."""
        return len(self.witness)

    @property
    def witness_gains(self) -> np.ndarray:
        """The gains ``M_t`` of one period at ``beta_upper``, shape ``(p, nu, nw)``."""
        return self.loop.vertex_gains(self.beta_upper)[list(self.witness)]

    def verify(self) -> bool:
        """Re-check both ends without any solver.

        The stored extremal norm must bound the JSR of the vertex set at ``beta`` below 1, and
        the witness product at ``beta_upper`` must have a proven ``ρ^{1/p} > 1 + WITNESS_MARGIN``.
        """
        A = self.loop.vertices(self.beta)
        ok = self.certificate.bound(A) < 1.0
        if self.witness:
            ok = ok and (self.loop.proven_rate(self.beta_upper, self.witness)
                         > 1.0 + WITNESS_MARGIN)
        return bool(ok)

    def __repr__(self) -> str:
        # each figure rounded in the direction that keeps its claim true
        upper = (f"{directed(self.beta_upper, 8, up=True)} (witness period "
                 f"{self.witness_period}, rate >= {directed(self.witness_rate, 12, up=False)})"
                 if self.witness else "nan (no witness found)")
        const = (f"destabilising M found at {self.constant.beta:.6g}"
                 if math.isfinite(self.constant.beta) else "no destabilising M found")
        return (
            f"StabilityBoundary(beta={directed(self.beta, 8, up=False)} (certified, JSR <= "
            f"{directed(self.jsr_upper, 9, up=True)}), beta_upper={upper}, "
            f"width={self.width:.2e}, constant gains: {const})"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "beta": self.beta, "beta_upper": json_float(self.beta_upper),
            "certified": self.certified, "reason": self.reason, "norm": self.norm,
            "width": json_float(self.width), "jsr_upper": self.jsr_upper,
            "certificate": self.certificate.to_dict(), "growth_beta": json_float(self.growth_beta),
            "witness": list(self.witness), "witness_rate": json_float(self.witness_rate),
            "witness_gains": self.witness_gains.tolist(),
            "growth_log10": [json_float(g) for g in self.growth],
            "constant": self.constant.to_dict(),
        }

    def plot(self, ax: Any = None) -> Any:
        """Plot ``log10 ‖x_t‖`` of the true loop under the witness; returns the Axes."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots()
        t = np.arange(self.growth.size)
        shown = np.isfinite(self.growth)  # x_0 = 0: log10 is -inf
        ax.plot(t[shown], self.growth[shown], lw=1)
        ax.set_xlabel("t")
        ax.set_ylabel("log10 ‖x_t‖")
        ax.set_title(f"witness of period {self.witness_period} at β = {self.growth_beta:.6g}")
        return ax


# --------------------------------------------------------------------------------------------
# algorithm
# --------------------------------------------------------------------------------------------
def marginal_beta(rate: Callable[[float], float], lo: float, hi: float) -> tuple[float, float]:
    """Bracket a ``β`` where a periodic sequence becomes marginal, ``ρ(Π(β))^{1/p} = 1``.

    ``rate(β)`` is a lower bound on ``ρ(Π(β))^{1/p}`` of one fixed periodic gain sequence
    scaled to ``β``: with a proven bound (:meth:`SwitchedLoop.proven_rate`,
    :func:`robust_oco_cert.adversaries.proven_period_rate`) the sequence provably diverges at
    the returned ``hi``. The bracket (regula falsi on ``log rate`` with the Illinois
    modification, safeguarded by bisection) keeps ``rate(lo) ≤ 1 < rate(hi)`` and stops at
    the resolution of floating point.

    Parameters
    ----------
    rate : callable
        ``β ↦`` a lower bound on ``ρ(Π(β))^{1/p}``.
    lo, hi : float
        ``rate(lo) ≤ 1 < rate(hi)`` (not checked at ``lo``; ``rate(hi)`` is).

    Returns
    -------
    (float, float)
        ``(lo, hi)``: ``rate(hi) > 1``, and, the true rate being continuous and above
        ``rate``, ``ρ = 1`` at some ``β ≤ hi``.

    Raises
    ------
    InputError
        If ``rate(hi) ≤ 1``.

    Examples
    --------
    >>> lo, hi = marginal_beta(lambda b: 0.5 + b, 0.0, 2.0)
    >>> round(hi, 9), hi - lo < 1e-15
    (0.5, True)
    """
    r_hi = rate(hi)
    if not r_hi > 1.0:
        raise InputError(f"rate(hi) must exceed 1 at hi = {hi!r}")
    # regula falsi on log rate (Illinois: a kept end's value is halved), bisection when a
    # step leaves the bracket or two steps do not halve it
    r_lo = rate(lo)
    f_lo = math.log(r_lo) if 0.0 < r_lo <= 1.0 else -math.inf
    f_hi, kept, width = math.log(r_hi), 0, hi - lo
    for it in range(200):
        if hi - lo <= 4e-16 * hi:
            break
        mid = hi - f_hi * (hi - lo) / (f_hi - f_lo) if math.isfinite(f_lo) else math.nan
        if not lo < mid < hi or (it and it % 2 == 0 and hi - lo > 0.5 * width):
            mid = 0.5 * (lo + hi)
        if it % 2 == 0:
            width = hi - lo
        r = rate(mid)
        if r > 1.0:
            hi, f_hi = mid, math.log(r)
            f_lo, kept = (0.5 * f_lo if kept == -1 else f_lo), -1
        else:
            lo = mid
            f_lo = math.log(r) if r > 0.0 else -math.inf
            f_hi, kept = (0.5 * f_hi if kept == 1 else f_hi), 1
    return lo, hi


def _crossing(loop: SwitchedLoop, seq: tuple[int, ...], lo: float, hi: float,
              prove: bool = True) -> float | None:
    """Smallest ``β ≤ hi`` found where ``seq`` diverges (``None``: not found, or not provable).

    The crossing ``ρ(Π(β))^{1/p} = 1`` is bracketed on the floating-point rate (``hi`` must
    have one above ``1 + WITNESS_MARGIN``). With ``prove``, the end returned is the crossing
    raised by the smallest power of ten (from ``1e-15`` to ``1e-6``, relative) at which
    :meth:`SwitchedLoop.proven_rate` exceeds ``1 + WITNESS_MARGIN``; without, it is the
    floating-point end (for comparing candidates). The proof is for the stored loop matrices;
    the margin covers the rounding of forming them from the plant, which a loop built another
    way (the soundness campaign's) sees as ``~1e-13``.
    """
    if not product_rate(loop.vertices(hi), seq) > 1.0 + WITNESS_MARGIN:
        return None
    end = marginal_beta(lambda b: product_rate(loop.vertices(b), seq), lo, hi)[1]
    return _proven_end(loop, seq, end) if prove else end


def _proven_end(loop: SwitchedLoop, seq: tuple[int, ...], end: float) -> float | None:
    """Raise ``end`` until ``seq`` has a proven rate above ``1 + WITNESS_MARGIN``.

    The raise is by the smallest power of ten (``1e-15`` … ``1e-6``, relative, or none) that
    proves it, found by bisection on the power; ``None`` if even ``1e-6`` does not.
    """
    bumps = (0.0, *(10.0**-k for k in range(15, 5, -1)))

    def ok(i: int) -> bool:
        return loop.proven_rate(end * (1.0 + bumps[i]), seq) > 1.0 + WITNESS_MARGIN

    if not ok(len(bumps) - 1):
        return None
    lo, hi = -1, len(bumps) - 1  # ok(hi); ok(lo) unknown (or the virtual "never")
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return end * (1.0 + bumps[hi])


def _greedy_cycles(A: np.ndarray, weights: list[np.ndarray], starts: int, steps: int,
                   rng: np.random.Generator, max_period: int = 600
                   ) -> list[tuple[float, tuple[int, ...]]]:
    """Follow ``z ← argmax_i ‖R A_i z‖_2`` (normalised) and return the cycles it settles on.

    One run per weight ``R`` and start (random ``z_0``), all stepped together. Found products
    (the rates of the cycles' products), not bounds on anything else.
    """
    Rs = np.repeat(np.array(weights), starts, axis=0)  # (r, n, n)
    RA = np.einsum("rij,mjk->rmik", Rs, A)
    z = rng.standard_normal((len(Rs), A.shape[1]))
    picks = np.empty((steps, len(Rs)), dtype=int)
    runs = np.arange(len(Rs))
    for t in range(steps):
        Y = np.einsum("mij,rj->rmi", A, z)
        nrm = np.linalg.norm(np.einsum("rmij,rj->rmi", RA, z), axis=2)
        i = np.argmax(nrm, axis=1)
        picks[t] = i
        z = Y[runs, i] / np.maximum(nrm[runs, i], 1e-300)[:, None]
    out = []
    for tail in picks[steps // 2:].T:
        got: tuple[float, tuple[int, ...]] = (0.0, (0,))
        for p in range(1, min(max_period, tail.size // 3) + 1):
            if np.array_equal(tail[p:], tail[:-p]):
                seq = tuple(int(c) for c in tail[-p:])
                got = (product_rate(A, seq), seq)
                break
        out.append(got)
    return out


def _best_candidate(A: np.ndarray, weights: list[np.ndarray], max_length: int,
                    rng: np.random.Generator, seen: list[tuple[int, ...]]
                    ) -> tuple[float, tuple[int, ...]]:
    """Best product of the branch-and-bound search and of greedy cycles in a few norms.

    They are improved by joining them with each other and with the ``seen`` sequences
    (:func:`~robust_oco_cert.matrix_products.best_concatenation`).
    """
    found = [best_products(A, max_length=max_length, keep=max(32, _SEARCH_PRODUCTS // len(A)),
                           budget=20 * _SEARCH_PRODUCTS)]
    found += _greedy_cycles(A, weights, _GREEDY_STARTS, _GREEDY_STEPS, rng)
    return best_concatenation(A, [seq for _, seq in found] + seen)


def _lower_witness(
    loop: SwitchedLoop, hi: float, seq: tuple[int, ...], seen: list[tuple[int, ...]],
    search: Callable[[np.ndarray], tuple[float, tuple[int, ...]]],
) -> tuple[float, tuple[int, ...]]:
    """Lower the proven witness end ``hi`` of ``seq`` with the products ``search`` finds.

    ``search`` is run on the vertex matrices just below the current crossing; a product it
    finds diverging there has a lower crossing, and the search repeats from it (which of two
    sequences grows faster depends on ``β``, so what lost at an earlier crossing can win at a
    lower one). Candidates are compared by their floating-point crossings and only the last
    is proven. Appends what it finds to ``seen``.
    """
    start, first = hi, seq
    for _ in range(_MAX_CANDIDATES):
        below = hi * (1 - 1e-9)
        rate, w = search(loop.vertices(below))
        if rate <= 1.0 + WITNESS_MARGIN:
            break
        h2 = _crossing(loop, w, 0.0, below, prove=False)
        if h2 is None or not h2 < hi:
            break
        hi, seq = h2, w
        seen.append(w)
    if hi < start:
        proven = _proven_end(loop, seq, hi)
        if proven is not None and proven < start:
            return proven, seq
    return start, first


def _greedy_weights(loop: SwitchedLoop) -> list[np.ndarray]:
    """``I`` and the Cholesky factor of the observability Gramian of the window ``W``.

    The Gramian weighs a state by the energy of the future estimates it produces with the
    gains switched off (the quantity the gains feed back).
    """
    from scipy.linalg import solve_discrete_lyapunov  # lazy: keeps the package import light

    G = solve_discrete_lyapunov(loop.Az.T, loop.Cz.T @ loop.Cz)
    G = 0.5 * (G + G.T) + 1e-12 * float(np.trace(G)) * np.eye(loop.nz)
    return [np.eye(loop.nz), np.linalg.cholesky(G).T]


def _find_witness(
    loop: SwitchedLoop, beta_max: float, max_length: int, rng: np.random.Generator
) -> tuple[float, tuple[int, ...]] | None:
    """Smallest ``β`` found with a vertex product of rate ``> 1``, and its sequence."""
    weights = _greedy_weights(loop)
    scale = float(np.linalg.norm(loop.Bz, 2) * np.linalg.norm(loop.Cz, 2))
    b = 1.0 / max(scale, 1e-300)
    lo = 0.0
    seen: list[tuple[int, ...]] = []
    while True:
        rate, seq = _best_candidate(loop.vertices(b), weights, max_length, rng, seen)
        if rate > 1.0 + WITNESS_MARGIN:
            break
        lo = b
        if b >= beta_max:
            return None
        b = min(2.0 * b, beta_max)
    hi = _crossing(loop, seq, lo, b)
    if hi is None:
        return None
    seen.append(seq)
    return _lower_witness(loop, hi, seq, seen,
                          lambda A: _best_candidate(A, weights, max_length, rng, seen))


def _certify(loop: SwitchedLoop, beta: float, *lengths: int
             ) -> tuple[QuadraticNorm, float] | None:
    """Return a verified quadratic norm in which every vertex matrix at ``beta`` contracts.

    The norm is built on products of the first of ``lengths`` that gives one.
    """
    A = loop.vertices(beta)
    for k in dict.fromkeys(lengths):
        q = quadratic_norm(A, 1.0 - _QUAD_MARGIN, length=k)
        if q is not None:
            up = q.bound(A)
            if up < 1.0:
                return q, up
    return None


def _polytope_search(
    loop: SwitchedLoop, hi: float, seq: tuple[int, ...], want: float, max_vertices: int
) -> tuple[float, tuple[int, ...], tuple[PolytopeNorm, float] | None]:
    """Invariant polytopes at ``hi / (1 + want)``, each failure giving a better witness.

    Returns the (possibly lowered) witness end and sequence and, if a polytope closed and
    verifies, the certificate at ``hi / (1 + want)`` with its bound.
    """
    seen = [seq]
    for _ in range(_MAX_CANDIDATES):
        A = loop.vertices(hi / (1.0 + want))
        # images may stick out by a quarter of the candidate's distance to rate 1
        slack = max(1e-10, 0.25 * (1.0 - product_rate(A, seq)))
        cert, better = hull_polytope(A, seq, max_vertices=max_vertices, slack=slack)
        if cert is not None:
            up = cert.bound(A)
            return hi, seq, ((cert, up) if up < 1.0 else None)
        if better is None:
            break
        h2 = _crossing(loop, better, 0.0, hi)
        if h2 is None or not h2 < hi:
            break
        seen.append(better)
        hi, seq = _lower_witness(loop, h2, better, seen,
                                 lambda A: best_concatenation(A, seen))
    return hi, seq, None


def _constant_search(loop: SwitchedLoop, beta_hint: float, n_dir: int,
                     rng: np.random.Generator) -> ConstantGainSearch:
    """Smallest ``‖M‖`` found with ``ρ(Φ(M)) ≥ 1`` over directions (vertices, then random)."""
    nu, nw = loop.nu, loop.nw

    def rho(M: np.ndarray) -> float:
        return float(np.abs(np.linalg.eigvals(loop.matrix(M))).max())

    def first_unstable(V: np.ndarray) -> float:
        ts = beta_hint * np.geomspace(0.5, 64.0, 96)
        r = np.abs(np.linalg.eigvals(loop.matrix(ts[:, None, None] * V))).max(axis=1)
        hit = np.flatnonzero(r >= 1.0)
        if not hit.size:
            return math.inf
        i = int(hit[0])
        lo, hi = (0.0 if i == 0 else float(ts[i - 1])), float(ts[i])
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if rho(mid * V) >= 1.0 else (mid, hi)
        return hi

    dirs = list(loop.vertex_gains(1.0)) if loop.n_vertices <= 256 else []
    if nu * nw == 1:  # a scalar gain: the two vertices are all the directions there are
        n_dir = 0
    for _ in range(n_dir):
        V = rng.standard_normal((nu, nw))
        dirs.append(V / np.abs(V).sum(axis=1).max())
    best_t, best_V = math.inf, np.zeros((nu, nw))
    for V in dirs:
        t = first_unstable(V)
        if t < best_t:
            best_t, best_V = t, V
    if math.isfinite(best_t) and nu * nw > 1:  # local refinement of the best direction
        step = 0.3
        for _ in range(300):
            V = best_V + step * rng.standard_normal((nu, nw))
            V /= np.abs(V).sum(axis=1).max()
            t = first_unstable(V)
            if t < best_t:
                best_t, best_V = t, V
            else:
                step = max(step * 0.97, 1e-3)
    if not math.isfinite(best_t):
        return ConstantGainSearch(math.nan, read_only(np.zeros((nu, nw))), math.nan, len(dirs))
    M = best_t * best_V
    return ConstantGainSearch(float(np.abs(M).sum(axis=1).max()), read_only(M), rho(M), len(dirs))


def _simulate_witness(loop: SwitchedLoop, gains: np.ndarray, T: int) -> np.ndarray:
    """``log10 ‖x_t‖`` under the periodic ``gains`` from a unit impulse of ``d`` in the loop.

    The impulse enters through the plant input, i.e. the ``d`` column of the baseline loop,
    which equals the ``u^{oco}`` column ``B_z`` (``p = u + d``); ``x_0 = 0``, so the first
    entry is ``-inf``.
    """
    z = loop.Bz[:, 0].copy()
    out = np.empty(T)
    log_scale = 0.0
    nx = loop.Cz.shape[0] // loop.H
    for t in range(T):
        x = float(np.linalg.norm(z[:nx]))
        out[t] = log_scale + math.log10(x) if x > 0 else -math.inf
        z = loop.matrix(gains[t % len(gains)]) @ z
        s = float(np.linalg.norm(z))
        if s > 0:
            z /= s
            log_scale += math.log10(s)
    return out


def stability_boundary(
    plant: Any,
    K: Any,
    uncertainty: Any,
    *,
    H: int = 1,
    estimator: Estimator | None = None,
    rtol: float | None = None,
    lift: int | None = None,
    beta_max: float = 1e6,
    max_length: int = 14,
    max_vertices: int = 20000,
    n_constant: int = 200,
    T: int = 2000,
    seed: int = 0,
) -> StabilityBoundary:
    """Exact stability boundary of the OCO loop over all admissible gain sequences.

    Brackets the largest ``β`` such that the loop of the true plant ``G (I + Δ)`` is stable for
    *every* gain sequence ``‖M_t‖_{∞→∞} ≤ β`` of the ``H``-tap OCO controller (module
    docstring): the lower end with a verified extremal norm, the upper end with a periodic
    witness.

    Parameters
    ----------
    plant : tuple (A, B), DiscreteSystem, StateSpace or dlti
        Nominal plant whose output is its state.
    K : array_like or system
        Baseline controller.
    uncertainty : system or array_like
        The known ``Δ(z)`` (a number or matrix is a static ``Δ``: a known gain, not a bound on
        ``‖Δ‖``; for a norm bound see :func:`~robust_oco_cert.certify_margin`).
    H : int, optional
        FIR length of the OCO gains.
    estimator : Estimator, optional
        ``E(z)`` without feedthrough from ``u`` (default the one-step estimator).
    rtol : float, optional
        Relative bracket width asked for. ``None`` aims at ``1e-6`` and returns the best
        certified bracket (never raises for want of precision). An explicit ``rtol`` is the
        widest bracket accepted: a polytope is tried at the tighter of ``rtol`` and ``1e-6``
        first, and an ``rtol`` that cannot be met raises
        :class:`~robust_oco_cert.exceptions.NumericalError`.
    lift : int, optional
        Length of the products the quadratic norm is built on after single matrices (default
        the largest ``k ≤ 4`` with ``(2 nw)^{nu k} ≤ 4096``; the inequalities are imposed by
        cutting planes). At most 65 536 products are accepted.
    beta_max : float, optional
        Largest ``β`` searched for a witness.
    max_length : int, optional
        Longest product examined by the witness search.
    max_vertices : int, optional
        Largest invariant polytope tried (vertex pairs; loops of up to 4 states).
    n_constant : int, optional
        Random directions of the constant-gain search.
    T : int, optional
        Steps of the witness simulation stored in ``growth``.
    seed : int, optional
        Seed of the greedy witness search and the constant-gain search.

    Returns
    -------
    StabilityBoundary

    Raises
    ------
    InputError
        On invalid arguments, an estimator with feedthrough from ``u``, or a loop of more than
        :data:`MAX_LOOP_STATES` states.
    UnstableSystemError
        If the baseline does not stabilise the true plant.
    NumericalError
        If an explicit ``rtol`` cannot be certified.
    """
    want = DEFAULT_RTOL if rtol is None else check_positive(rtol, "rtol")
    beta_max = check_positive(beta_max, "beta_max")
    max_length = check_count(max_length, "max_length", minimum=1, maximum=64)
    max_vertices = check_count(max_vertices, "max_vertices", minimum=1, maximum=10**5)
    n_constant = check_count(n_constant, "n_constant", minimum=0, maximum=10**6)
    T = check_count(T, "T", minimum=1, maximum=10**7)
    loop = switched_loop(plant, K, uncertainty, H=H, estimator=estimator)
    if loop.nz > MAX_LOOP_STATES:
        raise InputError(
            f"the switched loop has {loop.nz} states; stability_boundary handles at most "
            f"{MAX_LOOP_STATES} (its extremal-norm SDPs grow fast with the states); for a "
            "certified beta of a large plant use certify_margin or known_delta_beta"
        )
    if loop.n_vertices > _MAX_VERTICES:
        raise InputError(
            f"the gain polytope has (2 nx H)^nu = {loop.n_vertices} vertices; at most "
            f"{_MAX_VERTICES} are handled"
        )
    if lift is None:
        lift = max([1] + [k for k in range(1, _DEFAULT_LIFT + 1)
                          if loop.n_vertices**k <= _LIFT_PRODUCTS])
    lift = check_count(lift, "lift", minimum=1, maximum=8)
    if loop.n_vertices**lift > MAX_LIFT_PRODUCTS:
        raise InputError(
            f"lift = {lift} gives {loop.n_vertices}^{lift} products of the vertex matrices; at "
            f"most {MAX_LIFT_PRODUCTS} are handled"
        )
    rng = np.random.default_rng(seed)
    found = _find_witness(loop, beta_max, max_length, rng)
    seq: tuple[int, ...] | None
    if found is None:
        b_up, seq, rate, hi = math.nan, None, math.nan, beta_max
    else:
        b_up, seq = found
        hi = b_up
    got: tuple[PolytopeNorm | QuadraticNorm, float] | None = None
    # a norm just below the witness, at the tighter of rtol and the default aim first (rtol
    # bounds the width; what certifies there costs no more), then at the looser
    polytope = seq is not None and grown_as_hull(loop.nz, loop.n_vertices)
    for aim in dict.fromkeys((min(want, DEFAULT_RTOL), max(want, DEFAULT_RTOL))):
        if polytope:
            b_up, seq, got = _polytope_search(loop, b_up, seq, aim, max_vertices)
            hi = b_up
        if got is None:
            got = _certify(loop, hi / (1.0 + aim), 1, lift)
        if got is not None:
            break
    if seq is not None:
        rate = loop.proven_rate(b_up, seq)
    if got is not None:
        beta, (cert, up) = hi / (1.0 + aim), got
    else:  # bisection between beta = 0 (the stable baseline loop) and the witness
        base = _certify(loop, 0.0, 1)
        if base is None:
            raise NumericalError("no norm certifies beta = 0 (the baseline loop is too close "
                                 "to instability)")
        beta, (cert, up), lo, top = 0.0, base, 0.0, hi
        # single matrices first, then the lifted products from where they stopped (a norm on
        # single matrices is one on products too, so the lifted end is never lower)
        for k, tol in ((1, _BISECTION_RTOL), (lift, _LIFTED_RTOL))[: 2 if lift > 1 else 1]:
            hi = top
            for _ in range(_MAX_BISECTIONS):
                if hi <= (1.0 + max(want, tol)) * lo:
                    break
                mid = 0.5 * (lo + hi) if lo > 0 else hi / 2
                got = _certify(loop, mid, k)
                if got is None:
                    hi = mid
                else:
                    lo, beta, (cert, up) = mid, mid, got
    kind = ("polytope" if isinstance(cert, PolytopeNorm)
            else f"quadratic (products of length {cert.length})")
    reason = f"JSR < 1 at beta by a verified {kind} norm (bound {up:.12g})"
    width = b_up / beta - 1.0 if beta > 0 and found is not None else math.inf
    if rtol is not None and not width <= rtol * (1.0 + 1e-9):  # beta = hi / (1 + rtol), rounded
        raise NumericalError(
            f"the bracket [{directed(beta, 10, up=False)}, {directed(b_up, 10, up=True)}] has "
            f"relative width {width:.3g} > rtol = "
            f"{rtol:g}; use rtol=None for the best certified bracket"
        )
    hint = b_up if found is not None else max(beta, 1.0)
    const = _constant_search(loop, hint, n_constant, rng)
    growth, demo = np.empty(0), math.nan
    if seq is None:
        reason += f"; no witness found up to beta_max = {beta_max:g}"
    else:
        demo = b_up * (1.0 + _DEMO_EXCESS)
        gains = loop.vertex_gains(demo)[list(seq)]
        growth = _simulate_witness(loop, gains, T)
        reason += (f"; witness of period {len(seq)} with rho^(1/p) >= {rate:.15g} (proven) at "
                   "beta_upper")
    return StabilityBoundary(
        beta=beta, beta_upper=b_up, certified=True, reason=reason, norm="linf", loop=loop,
        certificate=cert, jsr_upper=up, witness=() if seq is None else seq, witness_rate=rate,
        growth=read_only(growth), growth_beta=demo, constant=const,
        uncertainty=as_system(uncertainty, "uncertainty"),
    )
