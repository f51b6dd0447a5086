"""Which reading of the paper's Section V reproduces its Figures 3-5? (evidence from simulations)

The paper does not give the state-space realization of ``G(z) = 0.1/(z − 0.9)``, nor
exactly where the disturbance enters relative to the actuator dynamics ``F``, nor whether the
``x`` fed back is the state of ``G`` or the output of ``G F``. This script simulates the paper's
C-OCO (``H = 1``, ``K = 0.15``, ``η = 5·10⁻⁴``, ``Q = 1``, ``R = 0.1``, ±100 step, ``T = 1000``)
under every combination of

``B``
    realization ``(A, B, C) = (0.9, B, 0.1/B)`` of ``G``: ``B = 0.1`` (``output``), ``0.25``
    (``scaled``, what MATLAB's ``ss(tf(0.1, [1 -0.9], 1))`` returns), and 0.15, 0.2, 0.3, 0.4,
    0.5 in between and beyond (``B = 1``, ``unit``, is excluded: ``K = 0.15`` does not stabilise
    ``G F`` there, which the paper rules out);
``ideal_index``
    ``"consistent"`` or ``"paper"`` (``OCOController(ideal_index=...)``);
``entry``
    ``"before F"``: ``v = F (u + d)`` (the paper's Figure 1 and eq. ``p_t = u_t + d_t``); or
    ``"after F"``: ``v = F u + d`` (the disturbance bypasses the actuator dynamics);
``measured``
    ``"state"``: the controller measures the state ``x`` of the realization (the paper's
    Figure 1); or ``"output"``: it measures the output ``y = C x`` of ``G`` (of ``G F`` for the true
    plant) but uses the model ``(A, B)`` of the realization as if ``y`` were its state (what a
    simulation of the transfer functions with a controller built on ``ss(G)`` would do; for
    ``B = 0.1`` the two coincide);

and reports, per variant, the quantities behind the paper's claims: whether U-OCO is stable on the
perfect plant and unstable on the imperfect one (Figure 3), C-OCO at β = 1.5 on both (Figure 4),
and the first unstable β of the imperfect plant in a sweep over β ∈ [0, 5] (Figure 5: "around
1.5"), including whether the unstable set is an interval.

The simulator below is a scalar-``H = 1`` specialisation, vectorised over runs; for
``entry="before F"`` and ``measured="state"`` it is checked against
:func:`robust_oco_cert.simulate.simulate` at start-up (same arithmetic to 1e-9). "Unstable" is the
criterion of :mod:`robust_oco_cert.reproduce`: divergence (``|x|`` or ``|u|`` above ``1e8``) or a
peak ``max(|x|, |u|)`` above 100 times that of pure state feedback on the perfect plant.

Run: ``PYTHONPATH=. python examples/realization_study.py`` (265 s measured on a shared 2-core
machine at load average 10 to 11); prints Markdown tables.
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from robust_oco_cert import certify_margin
from robust_oco_cert.examples import lai_seiler
from robust_oco_cert.lft import build_lft, closed_loop_with_delta
from robust_oco_cert.oco import OCOController
from robust_oco_cert.reproduce import GROWTH_LIMIT
from robust_oco_cert.simulate import simulate
from robust_oco_cert.systems import spectral_radius
from robust_oco_cert.validate import validate_certificate

BS = (0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5)
INDICES = ("consistent", "paper")
ENTRIES = ("before F", "after F")
MEASURED = ("state", "output")
BETAS = np.round(np.linspace(0.0, 5.0, 101), 12)
#: Multiples of the paper's learning rate tried in table 2.
ETA_FACTORS = (1, 2, 5, 10, 20, 50, 100)
DIVERGED = 1e8  # simulate's default: 1e6 * max(1, |d|)
EX = lai_seiler("output")
F = EX.F


def run(B: float, ideal_index: str, entry: str, measured: str, betas: np.ndarray,
        imperfect: np.ndarray, eta: float = EX.eta) -> dict[str, np.ndarray]:
    """Simulate runs with ``betas[r]`` on the perfect (``imperfect[r] = False``) or true plant.

    Returns peak ``max(|x|, |u|)``, ``J_T/T``, the first diverged step (-1 if none), the gain
    magnitude history maximum and the per-step cost.
    """
    A, C, K, Q, R = 0.9, 0.1 / B, 0.15, 1.0, 0.1
    d = EX.disturbance()
    n = betas.size
    Af, Bf, Cf, Df = F.A, F.B[:, 0], F.C[0], float(F.D[0, 0])
    xs = np.zeros(n)  # state of G's realization
    xf = np.zeros((n, Af.shape[0]))
    M = np.zeros(n)
    w_prev = np.zeros(n)
    y_prev = np.zeros(n)
    u_prev = np.zeros(n)
    cost = np.zeros((n, d.size))
    peak = np.zeros(n)
    gmax = np.zeros(n)
    div = np.full(n, -1)
    alive = np.ones(n, dtype=bool)
    consistent = ideal_index == "consistent"
    for t in range(d.size):
        y = xs if measured == "state" else C * xs  # what the controller calls x
        w = y - A * y_prev - B * u_prev  # eq. (what); zero history before t = 0
        u = -K * y + M * w
        bad = alive & ~((np.abs(y) <= DIVERGED) & (np.abs(u) <= DIVERGED))
        div[bad] = t
        alive &= ~bad
        y, u, w = np.where(alive, y, 0.0), np.where(alive, u, 0.0), np.where(alive, w, 0.0)
        cost[:, t] = np.where(alive, Q * y * y + R * u * u, np.nan)
        peak = np.maximum(peak, np.where(alive, np.maximum(np.abs(y), np.abs(u)), 0.0))
        gmax = np.maximum(gmax, np.where(alive, np.abs(M), 0.0))
        # OPGD step on the H = 1 ideal cost (Section IV-B): x~ = B M w_{t-1} + e, u~ = -K x~ + M w_t
        e = w if consistent else w_prev
        xt = B * M * w_prev + e
        ut = -K * xt + M * w
        grad = 2.0 * (R * ut * w + B * (Q * xt - K * R * ut) * w_prev)
        M = np.clip(M - eta * grad, -betas, betas)
        # plant
        p_in = u + d[t] if entry == "before F" else u
        f = xf @ Cf + Df * p_in
        xf = xf @ Af.T + np.outer(p_in, Bf)
        v = np.where(imperfect, f, p_in) + (0.0 if entry == "before F" else d[t])
        xs = np.where(alive, A * xs + B * v, 0.0)
        xf[~alive] = 0.0
        w_prev, y_prev, u_prev = w, y, u
    J = np.where(div < 0, np.nansum(cost, axis=1) / (d.size - 1), np.inf)
    return {"peak": peak, "J": J, "div": div, "gmax": gmax, "cost": cost}


#: Runs compared with the package: (B, ideal_index, beta, imperfect). Excluded: B = 0.25,
#: "consistent", beta = 1.5 on the imperfect plant, which is chaotic (the package's own scalar
#: and batch engines differ by 0.27 % in J_T/T there, robust_oco_cert.reproduce claim 3).
CHECK_RUNS = [(B, idx, beta, imp) for B, idx in ((0.1, "consistent"), (0.25, "paper"))
              for beta in (0.5, 1.5) for imp in (False, True)] + [
    (0.25, "consistent", 0.5, False), (0.25, "consistent", 1.5, False),
    (0.25, "consistent", 0.5, True)]


def check_against_package() -> float:
    """Largest relative J_T/T difference to robust_oco_cert.simulate over :data:`CHECK_RUNS`."""
    worst = 0.0
    for B, idx, beta, imp in CHECK_RUNS:
        ex = lai_seiler("output" if B == 0.1 else "scaled")
        c = OCOController(ex.plant, ex.K, H=1, eta=ex.eta, Q=ex.Q, R=ex.R, ideal_index=idx,
                          beta=beta)
        mine = run(B, idx, "before F", "state", np.array([beta]), np.array([imp]))["J"][0]
        tr = simulate(c, uncertainty=ex.Delta if imp else None, disturbance=ex.disturbance())
        worst = max(worst, abs(mine - tr.average_cost) / tr.average_cost)
    return worst


def study(B: float, idx: str, entry: str, measured: str, eta: float = EX.eta
          ) -> dict[str, object]:
    nb = BETAS.size
    betas = np.concatenate([BETAS, BETAS, [np.inf, np.inf]])
    imp = np.concatenate([np.zeros(nb, bool), np.ones(nb, bool), [False, True]])
    r = run(B, idx, entry, measured, betas, imp, eta)
    sf_peak = r["peak"][0]  # beta = 0, perfect plant
    stable = (r["div"] < 0) & (r["peak"] <= GROWTH_LIMIT * sf_peak)
    st_p, st_i = stable[:nb], stable[nb:2 * nb]
    u_p, u_i = stable[-2], stable[-1]
    k15 = int(np.argmin(np.abs(BETAS - 1.5)))
    bad = np.flatnonzero(~st_i)
    first = float(BETAS[bad[0]]) if bad.size else None
    interval = bool(bad.size == 0 or np.all(~st_i[bad[0]:]))
    late = {k: (float(np.mean(r["cost"][i, -100:])) if r["div"][i] < 0 else np.inf)
            for k, i in (("perfect", k15), ("imperfect", nb + k15))}
    return {
        "B": B, "ideal_index": idx, "entry": entry, "measured": measured, "eta": eta,
        "U perfect stable": bool(u_p), "U imperfect unstable": bool(not u_i),
        "U gain peak (perfect)": float(r["gmax"][-2]),
        "C1.5 perfect stable": bool(st_p[k15]), "C1.5 imperfect stable": bool(st_i[k15]),
        "late cost ratio 1.5": late["imperfect"] / late["perfect"],
        "first unstable beta": first, "unstable set is an interval": interval,
        "perfect stable everywhere": bool(st_p.all()),
    }


def score(s: dict[str, object]) -> int:
    """How many of the paper's qualitative statements the variant reproduces (of 6)."""
    first = s["first unstable beta"]
    return int(sum([
        bool(s["U perfect stable"]), bool(s["U imperfect unstable"]),
        bool(s["C1.5 perfect stable"] and s["C1.5 imperfect stable"]),
        bool(abs(float(s["late cost ratio 1.5"]) - 1.0) <= 0.10),
        first is not None and 1.0 <= float(first) <= 2.0,
        bool(s["unstable set is an interval"]) and first is not None,
    ]))


def ideal_optimum(B: float) -> float:
    """Minimiser of the H = 1 ideal cost for a constant estimate (g is quadratic in M)."""
    c = OCOController((0.9, B), 0.15, H=1, eta=EX.eta, Q=1.0, R=0.1)
    w = np.full((2, 1), B * 100.0)
    g0 = float(c.ideal_gradient(np.zeros((1, 1)), w)[0, 0])
    g1 = float(c.ideal_gradient(np.ones((1, 1)), w)[0, 0])
    return -g0 / (g1 - g0)


def constant_boundary(B: float) -> float:
    """Smallest |m| of a constant gain u_oco = m w_hat that destabilises the true loop."""
    T = closed_loop_with_delta(build_lft((0.9, B), 0.15), EX.Delta).T
    for m in np.linspace(0.0, 10.0, 100001):
        if max(spectral_radius(T.A + s * m * T.B @ T.C) for s in (1.0, -1.0)) >= 1.0:
            return float(m)
    return float("inf")


def boundaries() -> str:
    """Table 3: certified, known-Delta, adversarial-FIR, constant-gain beta; the learned gain."""
    lines = [
        "| B | certified beta (Thm 2) | beta*_known | adversarial FIR boundary (witness) | "
        "constant-gain boundary | ideal-cost optimum abs(M*) | U-OCO on G F |",
        "|---|---|---|---|---|---|---|",
    ]
    for B in BS:
        rep = certify_margin((0.9, B), 0.15, uncertainty=EX.Delta)
        v = validate_certificate((0.9, B), 0.15, beta=0.0, uncertainty=EX.Delta, T=2000, n_random=8)
        s, w = v.search, v.search.witness if v.search else None
        fir = "none" if s is None or s.upper is None else (
            f"({s.lower:.4g}, {s.upper:.4g}] ({w.family if w else '?'}"
            f"{'' if w is None else f', period {w.period}'})")
        u = study(B, "consistent", "before F", "state")
        lines.append(
            f"| {B:g} | {rep.beta:.4g} ({rep.status}) | {v.beta_known[0]:.4g} | {fir} | "
            f"{constant_boundary(B):.4g} | {abs(ideal_optimum(B)):.4g} | "
            f"{'unstable' if u['U imperfect unstable'] else 'stable'} |"
        )
    return "\n".join(lines)


HEADER = (
    "| B | ideal_index | d enters | controller measures | eta | U-OCO perfect | U-OCO imperfect "
    "| peak abs(M_t), U-OCO perfect | C-OCO 1.5 perfect / imperfect | late cost ratio at 1.5 "
    "| first unstable beta (imperfect) | unstable set an interval | score (of 6) |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
)


def row(s: dict[str, object]) -> str:
    first = s["first unstable beta"]
    return (
        f"| {s['B']:g} | {s['ideal_index']} | {s['entry']} | {s['measured']} | {s['eta']:g} | "
        f"{'stable' if s['U perfect stable'] else 'unstable'} | "
        f"{'unstable' if s['U imperfect unstable'] else 'stable'} | "
        f"{s['U gain peak (perfect)']:.3g} | "
        f"{'stable' if s['C1.5 perfect stable'] else 'unstable'} / "
        f"{'stable' if s['C1.5 imperfect stable'] else 'unstable'} | "
        f"{s['late cost ratio 1.5']:.3g} | {'none' if first is None else f'{first:g}'} | "
        f"{'yes' if s['unstable set is an interval'] else 'no'} | {score(s)} |"
    )


def main() -> int:
    t0 = time.perf_counter()
    dev = check_against_package()
    rows = []
    for B, idx, entry, meas in itertools.product(BS, INDICES, ENTRIES, MEASURED):
        if meas == "output" and B == 0.1:
            continue  # C = 1: identical to measuring the state
        rows.append(study(B, idx, entry, meas))
    print(f"check against robust_oco_cert.simulate ({len(CHECK_RUNS)} runs): max relative J/T "
          f"difference {dev:.2e}\n")
    print("Table 1: realization x ideal index x disturbance entry x measurement "
          "(eta = 5e-4, the paper's)\n")
    print(HEADER)
    for s in sorted(rows, key=lambda s: -score(s)):
        print(row(s))
    print("\nTable 2: the learning rate (d before F, the state measured)\n")
    print(HEADER)
    for B, idx, mult in itertools.product((0.1, 0.25), INDICES, ETA_FACTORS):
        print(row(study(B, idx, "before F", "state", EX.eta * mult)))
    print("\nTable 3: where the learned gain settles vs what destabilises the true loop (H = 1, "
          "consistent index)\n")
    print(boundaries())
    print(f"\n({len(rows)} + {4 * len(ETA_FACTORS)} variants, "
          f"{time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
