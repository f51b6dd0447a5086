"""Adversarial gain sequences of the FIR class in the true loop.

The families that :func:`~robust_oco_cert.validate.validate_certificate` runs, and the loop they
run in.

Closed loop. With the loop state ``s`` (``[x; x^e; x_K; x_Δ]``) and the ``H − 1`` past estimates,
``z_t = [s_t; ŵ_{t−1}; …; ŵ_{t−H+1}]`` evolves as ``z_{t+1} = Φ(M_t) z_t`` with
``Φ(M) = A_z + B_z M C_z`` (affine in ``M`` when the estimator has no feedthrough from ``u``, as
eq. what; otherwise ``u = (I − M D_z)^{-1} M C_z z`` is solved exactly at every step). Because
the admissible set is convex, the worst sequences switch among its vertices, which are the gains
whose every row is ``±β e_j`` (one entry per row): for ``H = 1`` and ``nu = nx = 1`` this is
``m_t ∈ {−β, +β}``. The boundary of the FIR class is therefore the β at which the joint spectral
radius of ``{Φ(V) : V a vertex}`` reaches 1; it is monotone in β (the set grows with β), it is
``≥ β*_known = 1/‖T‖_{∞→∞}`` (the class is smaller than all LTV operators, Khammash &
Pearson), and it is ``≤`` the boundary of constant gains (an LTI ``M`` is admissible).

Families of adversarial sequences (:data:`FAMILIES`); all satisfy ``‖M_t‖_{∞→∞} ≤ β`` exactly:

``"random"``
    ``M_t = β V / ‖V‖_{∞→∞}`` (on the boundary of 𝓜), ``V`` Gaussian, redrawn every ``d`` steps,
    ``d`` cycling through :data:`DWELLS`.
``"bang_bang"``
    every entry ``±β/(nx H)`` (row sums exactly β): the constant patterns ``±1``, square waves
    between ``S`` and ``−S`` (``S`` all ones) with the half-periods :data:`HALF_PERIODS`, and
    random sign patterns redrawn with probability ``1/d`` per step.
``"vertex"``
    random vertices (one entry ``±β`` per row), redrawn with probability ``1/d``; only when
    ``nx H > 1`` (otherwise identical to ``"bang_bang"``).
``"periodic"``
    every product of vertex matrices of length ``k ≤ k_max`` is enumerated (at most
    ``max_products`` in total) and the ``n_periodic`` sequences with the largest
    ``ρ(Φ_{v_k} ⋯ Φ_{v_1})^{1/k}`` are repeated periodically; their exact growth rate
    ``log ρ(Π)/k`` is reported next to the simulated one (a lower bound on the log joint spectral
    radius).
``"impulse"``
    the Khammash–Pearson construction restricted to the FIR class: with ``h_k`` the impulse
    response of ``T`` and ``i*`` its row of largest ℓ1 norm, the input that maximises
    ``ŵ_{t*}[i*]`` is ``u_τ[j] = U sign(h_{t*−τ}[i*, j])``. The FIR realises it with
    ``U = β max|W_τ|``: row ``j`` of ``M_τ`` is ``β sign(h_{t*−τ}[i*, j]) sign(W_τ[l*]) e_{l*}``,
    ``l*`` the largest entry of the window ``W_τ = [ŵ_τ; …; ŵ_{τ−H+1}]``. Targets ``t*`` advance
    in blocks of length ``N_b`` (one run per block length).
``"greedy"``
    state feedback: at each step the vertex that maximises ``z_{t+1}ᵀ P z_{t+1}`` with ``P = I``
    or ``P`` = the observability Gramian of the window (energy of the future ``ŵ`` if the gain
    were switched off).

Divergence verdict. Every run starts from a seeded random unit initial state with ``d = 0``;
the state is renormalised at each step (exactly — the loop is linear and every family is
scale-invariant), so there is no overflow, and ``log ‖z_t‖`` is accumulated. Two rates are
reported per run:

* the **observed** growth rate, the least-squares slope of ``log ‖z_t‖`` over the second half
  of the horizon (natural log per step) — a simulation statistic, never a verdict;
* the **exact** rate ``log ρ(Π)/p`` of an explicit periodic admissible sequence taken from the
  run: one period of the pattern for the periodic runs (``"bang_bang"`` square waves and
  constants, ``"periodic"``), and for every other run (random, switching, feedback) its gains
  over the second half of the horizon, ``p = T − ⌊T/2⌋``, repeated periodically.

A run **diverges** if its exact rate, computed in floating point, exceeds ``log(1 + m)`` with
the margin ``m`` = :data:`robust_oco_cert.matrix_products.WITNESS_MARGIN`: repeating its period
is found to make the loop grow exponentially (``ρ(Π) > 1``), whatever the horizon simulated;
:func:`proven_period_rate` turns such a finding into a proof. A run that does not diverge is
*not* a proof of stability — only of having found nothing; a proof is
:func:`robust_oco_cert.boundary.stability_boundary`.

References
----------
.. [1] M. Khammash, J. B. Pearson, "Performance robustness of discrete-time systems with
   structured uncertainty", IEEE TAC 36(4), 1991. doi:10.1109/9.75101
.. [2] R. Jungers, *The Joint Spectral Radius: Theory and Applications*, Springer, 2009.
   doi:10.1007/978-3-540-95980-9
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .lft import DeltaLoop
from .matrix_products import WITNESS_MARGIN, RunningProduct, product_rate, proven_rate
from .norms import NormBound, linf_induced_norm
from .rounding import gamma_n
from .systems import DiscreteSystem, markov

__all__ = [
    "DWELLS",
    "FAMILIES",
    "HALF_PERIODS",
    "AugmentedLoop",
    "augment_loop",
    "diverging",
    "make_families",
    "period_rate",
    "run_families",
    "run_periods",
    "window_realization",
]

#: Adversarial families, in the order their runs are stored.
FAMILIES: tuple[str, ...] = ("random", "bang_bang", "vertex", "periodic", "impulse", "greedy")
#: Dwell times (steps between redraws) cycled through by the random and switching families.
DWELLS: tuple[int, ...] = (1, 2, 4, 8, 16, 32, 64)
#: Half-periods of the bang-bang square waves.
HALF_PERIODS: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 8, 10, 12, 16, 24, 32, 48, 64)
#: Number of steps of open-loop gains generated at once.
_CHUNK = 128
#: Largest vertex set enumerated (greedy and periodic families); above it a random subset.
_MAX_VERTICES = 4096
#: Longest impulse response used by the "impulse" family.
_MAX_IMPULSE = 400
#: Fraction of ‖T‖'s row ℓ1 norm the "impulse" family's longest block captures.
_IMPULSE_FRACTION = 0.99



# --------------------------------------------------------------------------------------------
# the augmented loop z_{t+1} = Φ(M_t) z_t
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class AugmentedLoop:
    """Loop of one plant with the FIR memory appended (module docstring)."""

    name: str
    Az: np.ndarray  # (nz, nz)
    Bz: np.ndarray  # (nz, nu)
    Cz: np.ndarray  # (nw, nz): window W_t without the D_z u term
    Dz: np.ndarray  # (nw, nu)
    T: DiscreteSystem
    norm: NormBound | None  # None: T vanishes (see _t_norm)

    @property
    def known(self) -> tuple[float, float]:
        """Certified bracket of ``1/‖T‖_{∞→∞}`` (``inf`` when ``T`` vanishes)."""
        if self.norm is None:
            return math.inf, math.inf
        lo = 1.0 / self.norm.upper
        return lo, (math.inf if self.norm.lower == 0.0 else 1.0 / self.norm.lower)

    @property
    def nz(self) -> int:
        """Dimension of ``z``."""
        return int(self.Az.shape[0])

    @property
    def nu(self) -> int:
        """Number of gain rows (plant inputs)."""
        return int(self.Bz.shape[1])

    @property
    def nw(self) -> int:
        """Length ``nx H`` of the window ``W_t``."""
        return int(self.Cz.shape[0])

    @property
    def implicit(self) -> bool:
        """Whether the window depends on ``u_t`` (estimator feedthrough ``D_z ≠ 0``)."""
        return bool(np.any(self.Dz))

    def closed(self, M: np.ndarray) -> np.ndarray:
        """``Φ(M)`` for a batch ``M`` of shape ``(n, nu, nw)``: ``(n, nz, nz)``."""
        G = M @ self.Cz  # (n, nu, nz)
        if self.implicit:
            G = np.linalg.solve(np.eye(self.nu) - M @ self.Dz, G)
        return self.Az + self.Bz @ G


def affine_error(Az: np.ndarray, Bz: np.ndarray, M: np.ndarray, Cz: np.ndarray) -> np.ndarray:
    """Entrywise bound on the rounding of ``Az + (Bz M) Cz`` for a batch ``M`` ``(n, nu, nw)``.

    ``|fl(Az + Bz M Cz) − (Az + Bz M Cz)| ≤ γ_{nu+nw+1} (|Az| + |Bz||M||Cz|)``, the right side
    itself rounded upwards.
    """
    k = Bz.shape[1] + Cz.shape[0] + 1
    S = np.abs(Az) + (np.abs(Bz) @ np.abs(M)) @ np.abs(Cz)
    return gamma_n(k) * S * (1.0 + 2.0 * gamma_n(k + 2))


def proven_period_rate(loop: AugmentedLoop, gains: np.ndarray) -> float:
    """Proven lower bound on ``ρ(Φ(M_{p-1}) ⋯ Φ(M_0))^{1/p}``; ``0.0`` when none is proven.

    The factors' rounding enters through :func:`affine_error`; a loop with an estimator
    feedthrough (``D_z ≠ 0``, factors through a linear solve) is not handled (``0.0``).
    """
    if loop.implicit:
        return 0.0
    M = np.asarray(gains, float)
    return proven_rate(loop.closed(M), affine_error(loop.Az, loop.Bz, M, loop.Cz))


def window_realization(
    loop: DeltaLoop, H: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A_z, B_z, C_z, D_z)`` of the loop with the ``H − 1`` past estimates in its state.

    ``z_t = [s_t; ŵ_{t−1}; …; ŵ_{t−H+1}]`` with ``s_t`` the state of ``loop``;
    ``z_{t+1} = A_z z_t + B_z u_t`` and the window ``W_t = C_z z_t + D_z u_t`` (module
    docstring). ``D_z`` is the estimator's feedthrough from ``u`` (zero for the one-step
    estimator).

    Examples
    --------
    >>> from robust_oco_cert import build_lft
    >>> from robust_oco_cert.lft import closed_loop_with_delta
    >>> loop = closed_loop_with_delta(build_lft((0.9, 0.1), 0.15), 0.1)
    >>> [M.shape for M in window_realization(loop, 2)]
    [(3, 3), (3, 1), (2, 3), (2, 1)]
    """
    S = loop.system
    iu, iw = loop.input_slices["u_oco"], loop.output_slices["w_hat"]
    A, Bu = S.A, S.B[:, iu]
    Cw, Dwu = S.C[iw], S.D[iw, iu]
    n, nx, nu = A.shape[0], Cw.shape[0], Bu.shape[1]
    nm = nx * (H - 1)  # past estimates held in z
    nz, nw = n + nm, nx * H
    Cz = np.zeros((nw, nz))
    Cz[:nx, :n] = Cw
    Cz[nx:, n:] = np.eye(nm)
    Dz = np.zeros((nw, nu))
    Dz[:nx] = Dwu
    Az = np.zeros((nz, nz))
    Az[:n, :n] = A
    Az[n:] = Cz[:nm]  # shift: z+ holds [ŵ_t; …; ŵ_{t-H+2}] = W_t[:nm]
    Bz = np.zeros((nz, nu))
    Bz[:n] = Bu
    Bz[n:] = Dz[:nm]
    return Az, Bz, Cz, Dz


def augment_loop(name: str, loop: DeltaLoop, H: int) -> AugmentedLoop:
    """Append the ``H − 1`` past estimates to the state of ``loop`` (module docstring)."""
    Az, Bz, Cz, Dz = window_realization(loop, H)
    return AugmentedLoop(name=name, Az=Az, Bz=Bz, Cz=Cz, Dz=Dz, T=loop.T, norm=_t_norm(loop.T))


def _t_norm(T: DiscreteSystem) -> NormBound | None:
    """Certified ``‖T‖_{∞→∞}``, or ``None`` if ``T`` vanishes.

    ``T`` vanishes when ``D = 0`` and ``C A^j B = 0`` for ``j < n`` (then every Markov parameter
    is zero by Cayley–Hamilton), tested to rounding: ``|C A^j B| ≤ 1e-12 ‖C‖ ‖A‖^j ‖B‖``. This
    is the case of the nominal plant with the one-step estimator (``ŵ ← u^{oco}`` is
    identically zero), where no norm bound with a relative tolerance exists.
    """
    X, nA = T.B, float(np.linalg.norm(T.A, 2)) if T.nstates else 0.0
    scale = float(np.linalg.norm(T.C, 2) * np.linalg.norm(T.B, 2)) if T.nstates else 0.0
    zero = not np.any(T.D)
    for _ in range(T.nstates):
        if not zero:
            break
        zero = float(np.abs(T.C @ X).max()) <= 1e-12 * scale
        X, scale = T.A @ X, scale * nA
    return None if zero else linf_induced_norm(T)


def _unit_vertices(nu: int, nw: int, rng: np.random.Generator) -> np.ndarray:
    """Vertices of the unit ball of ‖·‖_{∞→∞}: each row ``±e_j`` (a random subset if many)."""
    per_row = 2 * nw
    if per_row**nu <= _MAX_VERTICES:
        codes = np.array(list(itertools.product(range(per_row), repeat=nu)), dtype=int)
    else:
        codes = rng.integers(0, per_row, size=(_MAX_VERTICES, nu))
    V = np.zeros((codes.shape[0], nu, nw))
    rows = np.arange(nu)
    for v, code in enumerate(codes):
        V[v, rows, code % nw] = np.where(code < nw, 1.0, -1.0)
    return V


# --------------------------------------------------------------------------------------------
# families
# --------------------------------------------------------------------------------------------
class _OpenLoop:
    """Gain sequences fixed in advance (given the seed): ``block`` returns ``(n, L, nu, nw)``."""

    feedback = False

    def __init__(self, name: str, labels: list[str]) -> None:
        self.name, self.labels = name, labels

    @property
    def n(self) -> int:
        return len(self.labels)


def _hold(prev: np.ndarray, fresh: np.ndarray, redraw: np.ndarray) -> np.ndarray:
    """Gains of a block: ``fresh[:, k]`` where ``redraw[:, k]``, else the last value held.

    ``prev`` (n, nu, nw) is the value held before the block, ``fresh`` (n, L, nu, nw) the
    candidates, ``redraw`` (n, L) the redraw mask.
    """
    n, L = redraw.shape
    ext = np.concatenate((prev[:, None], fresh), axis=1)
    pos = np.where(redraw, np.arange(1, L + 1), 0)
    pos = np.maximum.accumulate(pos, axis=1)
    return ext[np.arange(n)[:, None], pos]


class _Switching(_OpenLoop):
    """Gains redrawn from a distribution, every ``d`` steps or with probability ``1/d``."""

    def __init__(
        self, name: str, labels: list[str], dwell: np.ndarray, draw: Any, *, random_times: bool
    ) -> None:
        super().__init__(name, labels)
        self.dwell, self.draw, self.random_times = dwell, draw, random_times
        self.prev: np.ndarray | None = None

    def block(self, t0: int, L: int, rng: np.random.Generator) -> np.ndarray:
        fresh = self.draw((self.n, L), rng)
        t = t0 + np.arange(L)
        if self.random_times:
            redraw = rng.random((self.n, L)) < 1.0 / self.dwell[:, None]
        else:
            redraw = (t[None, :] % self.dwell[:, None]) == 0
        if t0 == 0:
            redraw[:, 0] = True
        prev = fresh[:, 0] if self.prev is None else self.prev
        out = _hold(prev, fresh, redraw)
        self.prev = out[:, -1]
        return out


class _Cyclic(_OpenLoop):
    """Run ``r`` cycles through ``patterns[r, 0..period[r]-1]`` (index ``t mod period``)."""

    def __init__(
        self, name: str, labels: list[str], patterns: np.ndarray, period: np.ndarray,
    ) -> None:
        super().__init__(name, labels)
        self.patterns, self.period = patterns, period

    def block(self, t0: int, L: int, rng: np.random.Generator) -> np.ndarray:
        idx = (t0 + np.arange(L))[None, :] % self.period[:, None]
        return self.patterns[np.arange(self.n)[:, None], idx]

    def rates(self, loop: AugmentedLoop) -> np.ndarray:
        """Exact rate ``log ρ(Π)/p`` of one period of each run."""
        return np.array([period_rate(loop, self.patterns[r, :p])
                         for r, p in enumerate(self.period)])


class _Impulse:
    """The Khammash–Pearson sign construction restricted to the FIR class (module docstring)."""

    feedback = True
    name = "impulse"

    def __init__(self, loop: AugmentedLoop, beta: float) -> None:
        nx = loop.T.noutputs
        h = markov(loop.T, _MAX_IMPULSE)  # (N, nx, nu)
        N_ij = np.abs(h).sum(axis=0)
        i_star = int(np.argmax(N_ij.sum(axis=1)))
        row = np.abs(h[:, i_star]).sum(axis=1)
        cum = np.cumsum(row)
        n_max = int(np.searchsorted(cum, _IMPULSE_FRACTION * cum[-1]) + 1)
        n_max = max(2, min(n_max, _MAX_IMPULSE - 1))
        blocks = np.unique(np.round(np.geomspace(1, n_max, 12)).astype(int))
        self.blocks = blocks
        self.labels = [f"target row {i_star} of {nx}, block length {b}" for b in blocks]
        self.sign_h = np.sign(h[:, i_star, :])  # (N, nu)
        self.beta, self.nu, self.nw = beta, loop.nu, loop.nw
        self._rows = np.arange(len(self.labels))

    @property
    def n(self) -> int:
        return len(self.labels)

    def gains(self, t: int, z: np.ndarray, W: np.ndarray) -> np.ndarray:
        lag = self.blocks - (t % self.blocks)  # t* - τ ∈ {N_b, …, 1}
        l_star = np.abs(W).argmax(axis=1)
        sw = np.sign(W[self._rows, l_star])
        sw[sw == 0.0] = 1.0
        M = np.zeros((self.n, self.nu, self.nw))
        M[self._rows, :, l_star] = self.sign_h[lag] * (self.beta * sw)[:, None]
        return M


class _Greedy:
    """Vertex that maximises ``z⁺ᵀ P z⁺`` for each run (module docstring)."""

    feedback = True
    name = "greedy"

    def __init__(self, loop: AugmentedLoop, beta: float, V: np.ndarray) -> None:
        from scipy.linalg import solve_discrete_lyapunov  # lazy: keeps the package import light

        gram = solve_discrete_lyapunov(loop.Az.T, loop.Cz.T @ loop.Cz)
        P = np.stack([np.eye(loop.nz), 0.5 * (gram + gram.T)])
        self.labels = ["maximise |z+|^2", "maximise future window energy (Gramian)"]
        Phi = loop.closed(beta * V)  # (nv, nz, nz)
        # score_bv(z) = zᵀ Φ_vᵀ P_b Φ_v z
        self.Q = np.einsum("vki,bkl,vlj->bvij", Phi, P, Phi)
        self.V = beta * V

    @property
    def n(self) -> int:
        return len(self.labels)

    def gains(self, t: int, z: np.ndarray, W: np.ndarray) -> np.ndarray:
        Qz = self.Q @ z[:, None, :, None]  # (n, nv, nz, 1)
        score = (z[:, None, None, :] @ Qz)[:, :, 0, 0]
        return self.V[np.argmax(score, axis=1)]


def _periodic(
    loop: AugmentedLoop, beta: float, V: np.ndarray, n_periodic: int, max_products: int
) -> _Cyclic:
    """Best periodic vertex sequences by enumeration of products (module docstring)."""
    Phi = loop.closed(beta * V)
    nv, nz = Phi.shape[0], loop.nz
    k_max = max(1, int(math.floor(math.log(max(max_products, nv)) / math.log(max(nv, 2)))))
    cand: list[tuple[float, tuple[int, ...]]] = []
    P = np.eye(nz)[None]
    codes = np.zeros((1, 0), dtype=int)  # codes[p] = vertex indices, first applied first
    for k in range(1, k_max + 1):
        P = np.einsum("vij,pjk->vpik", Phi, P).reshape(-1, nz, nz)
        codes = np.concatenate(
            (np.tile(codes, (nv, 1)), np.repeat(np.arange(nv), codes.shape[0])[:, None]), axis=1
        )
        with np.errstate(divide="ignore"):
            rate = np.log(np.abs(np.linalg.eigvals(P)).max(axis=1)) / k
        top = np.argsort(-rate)[: 4 * n_periodic]
        cand.extend((float(rate[i]), tuple(int(c) for c in codes[i])) for i in top)
    cand.sort(key=lambda c: -c[0])
    chosen: list[tuple[float, tuple[int, ...]]] = []
    seen: set[tuple[int, ...]] = set()
    for rate, seq in cand:
        key = _primitive_rotation(seq)
        if key in seen:
            continue
        seen.add(key)
        chosen.append((rate, seq))
        if len(chosen) == n_periodic:
            break
    k_top = max(len(s) for _, s in chosen)
    patterns = np.zeros((len(chosen), k_top, loop.nu, loop.nw))
    period = np.array([len(s) for _, s in chosen])
    labels = []
    for r, (_, seq) in enumerate(chosen):
        patterns[r, : len(seq)] = beta * V[list(seq)]
        labels.append(f"period {len(seq)}, vertices {list(seq)}")
    return _Cyclic("periodic", labels, patterns, period)


def _primitive_rotation(seq: tuple[int, ...]) -> tuple[int, ...]:
    """Canonical form of a periodic sequence: its primitive period, smallest rotation."""
    n = len(seq)
    for p in range(1, n + 1):
        if n % p == 0 and seq == seq[:p] * (n // p):
            seq = seq[:p]
            break
    return min(seq[i:] + seq[:i] for i in range(len(seq)))


def make_families(
    loop: AugmentedLoop, beta: float, families: tuple[str, ...], n_random: int, n_periodic: int,
    max_products: int, rng: np.random.Generator,
) -> list[Any]:
    """Build the runs of the requested families for one loop at ``beta`` (module docstring)."""
    nu, nw = loop.nu, loop.nw
    shape = (nu, nw)
    dwell = np.array([DWELLS[r % len(DWELLS)] for r in range(n_random)])
    out: list[Any] = []
    V = _unit_vertices(nu, nw, rng)
    for fam in families:
        if fam == "random":
            def draw_random(sz: tuple[int, int], g: np.random.Generator) -> np.ndarray:
                G = g.standard_normal(sz + shape)
                return beta * G / np.abs(G).sum(axis=-1).max(axis=-1)[..., None, None]

            out.append(_Switching("random", [f"Gaussian direction, dwell {d}" for d in dwell],
                                  dwell, draw_random, random_times=False))
        elif fam == "bang_bang":
            S = np.full(shape, beta / nw)
            pats, per, labels = [], [], []
            for sgn in (1.0, -1.0):
                pats.append(np.stack([sgn * S, sgn * S]))
                per.append(1)
                labels.append(f"constant {'+' if sgn > 0 else '-'}beta/(nx H)")
            for p in HALF_PERIODS:
                pats.append(np.concatenate([np.repeat(S[None], p, 0), np.repeat(-S[None], p, 0)]))
                per.append(2 * p)
                labels.append(f"square wave, half-period {p}")
            k_top = max(len(x) for x in pats)
            P = np.zeros((len(pats), k_top) + shape)
            for r, x in enumerate(pats):
                P[r, : len(x)] = x
            out.append(_Cyclic("bang_bang", labels, P, np.array(per)))

            def draw_signs(sz: tuple[int, int], g: np.random.Generator) -> np.ndarray:
                return (beta / nw) * np.where(g.random(sz + shape) < 0.5, -1.0, 1.0)

            out.append(_Switching("bang_bang", [f"random signs, mean dwell {d}" for d in dwell],
                                  dwell, draw_signs, random_times=True))
        elif fam == "vertex":
            if nw == 1:
                continue  # the vertices are the bang-bang gains

            def draw_vertex(sz: tuple[int, int], g: np.random.Generator) -> np.ndarray:
                return beta * V[g.integers(0, V.shape[0], size=sz)]

            out.append(_Switching("vertex", [f"random vertices, mean dwell {d}" for d in dwell],
                                  dwell, draw_vertex, random_times=True))
        elif fam == "periodic":
            out.append(_periodic(loop, beta, V, n_periodic, max_products))
        elif fam == "impulse":
            out.append(_Impulse(loop, beta))
        else:
            out.append(_Greedy(loop, beta, V))
    return out


# --------------------------------------------------------------------------------------------
# the kernel
# --------------------------------------------------------------------------------------------
def _slope(c: np.ndarray) -> np.ndarray:
    """Least-squares slope of each row of ``c`` over its second half."""
    T = c.shape[1]
    tail = c[:, T // 2:]
    s = np.arange(tail.shape[1], dtype=float)
    s -= s.mean()
    with np.errstate(invalid="ignore"):
        out = (tail - tail.mean(axis=1, keepdims=True)) @ s / float(s @ s)
    return np.where(np.isneginf(c[:, -1]), -np.inf, out)


def run_families(
    loop: AugmentedLoop, fams: list[Any], T: int, rng: np.random.Generator,
    record: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Simulate every run of ``fams`` (module docstring).

    Returns the observed growth rates, the exact rates, and the gains and log-norms of run
    ``record``. Open-loop families first (in order), then feedback families, each a contiguous
    row block.
    """
    open_f = [f for f in fams if not f.feedback]
    fb_f = [f for f in fams if f.feedback]
    n_open = sum(f.n for f in open_f)
    slices, start = [], n_open
    for f in fb_f:
        slices.append(slice(start, start + f.n))
        start += f.n
    nb, nz, nu, nw = start, loop.nz, loop.nu, loop.nw
    z = rng.standard_normal((nb, nz))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    AzT, BzT, CzT = loop.Az.T.copy(), loop.Bz.T.copy(), loop.Cz.T.copy()
    logs = np.empty((nb, T))
    M = np.zeros((nb, nu, nw))
    rec = None if record is None else np.empty((T, nu, nw))
    eye, implicit = np.eye(nu), loop.implicit
    tail = RunningProduct(nz, nb)  # the second half of every run, as one period
    with np.errstate(divide="ignore", invalid="ignore"):
        for t0 in range(0, T, _CHUNK):
            L = min(_CHUNK, T - t0)
            if open_f:
                Ob = np.concatenate([f.block(t0, L, rng) for f in open_f], axis=0)
            for k in range(L):
                t = t0 + k
                W = z @ CzT
                if open_f:
                    M[:n_open] = Ob[:, k]
                for f, sl in zip(fb_f, slices, strict=True):
                    M[sl] = f.gains(t, z[sl], W[sl])
                u = (M @ W[:, :, None])[:, :, 0]
                if implicit:
                    u = np.linalg.solve(eye - M @ loop.Dz, u[:, :, None])[:, :, 0]
                z = z @ AzT + u @ BzT
                if t >= T // 2:
                    tail.push(loop.closed(M))
                r = np.sqrt(np.einsum("bi,bi->b", z, z))
                logs[:, t] = np.log(r)
                z = np.where(r[:, None] > 0.0, z / np.where(r > 0.0, r, 1.0)[:, None], 0.0)
                if rec is not None:
                    rec[t] = M[record]
    exact = tail.log_rate()
    row = 0
    for f in open_f:  # periodic runs: the exact rate of one period of their own pattern
        if isinstance(f, _Cyclic):
            exact[row:row + f.n] = f.rates(loop)
        row += f.n
    c = np.cumsum(logs, axis=1)
    return _slope(c), exact, rec, (None if record is None else c[record])


def run_periods(fams: list[Any], T: int) -> np.ndarray:
    """Period ``p`` of the sequence each run's exact rate is about (rows as :func:`run_families`).

    The pattern's period for the periodic runs, ``T − ⌊T/2⌋`` (the second half) for the others;
    the sequence is the run's last ``p`` gains, repeated.
    """
    out = [f.period if isinstance(f, _Cyclic) else np.full(f.n, T - T // 2)
           for f in fams if not f.feedback]
    out += [np.full(f.n, T - T // 2) for f in fams if f.feedback]
    return np.concatenate(out).astype(int)


def diverging(exact_rate: np.ndarray) -> np.ndarray:
    """Return which exact rates prove divergence, ``log ρ(Π)/p > log(1 + WITNESS_MARGIN)``."""
    return np.asarray(exact_rate) > math.log1p(WITNESS_MARGIN)


def period_rate(loop: AugmentedLoop, gains: np.ndarray) -> float:
    """``log ρ(Φ(M_{p-1}) ⋯ Φ(M_0)) / p`` for one period ``gains`` of shape ``(p, nu, nw)``."""
    rho = product_rate(loop.closed(gains), range(gains.shape[0]))
    return math.log(rho) if rho > 0.0 else -math.inf
