"""Stress the modal route of the certified norms against an independent extended-precision truth.

Random systems of 40-70 states (``T diag(blocks) T^-1`` with a random similarity ``T``, or a
dense matrix), in seven spectral families: ``modal`` (rotations, radii 0.9-0.995), ``dense``,
``real`` (real eigenvalues only), ``repeated`` (one radius, half the angles equal),
``clustered`` (angles within ``1e-6``), ``nonnormal`` (``T = I + 2 randn``) and ``jordanish``
(each block coupled to the next by up to 0.05). For each:

- ``linf_induced_norm(sys)`` at its default settings (whichever engine answers);
- :func:`robust_oco_cert.modal_sums.modal_sums` alone, run to ``2**21`` terms (``None``:
  declined);
- :func:`robust_oco_cert.selfcheck.truth.truth_bracket` in ``numpy.longdouble``, an
  independent computation; a violation is a certified bracket (of either) disjoint from it.

Draws with spectral radius ``>= 0.999`` are skipped (counted). Prints one line per system and a
table per family; exit code 1 on a violation or an error.
Run from the repository root: ``python benchmarks/stress_modal.py [--seed 3] [--count 60]``.
"""

from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

import numpy as np  # noqa: E402

from robust_oco_cert import linf_induced_norm  # noqa: E402
from robust_oco_cert.modal_sums import modal_sums  # noqa: E402
from robust_oco_cert.selfcheck.truth import truth_bracket  # noqa: E402
from robust_oco_cert.systems import DiscreteSystem  # noqa: E402

FAMILIES = ("modal", "dense", "real", "repeated", "clustered", "nonnormal", "jordanish")


def draw(rng: np.random.Generator, family: str) -> np.ndarray:
    """One state matrix of ``family`` (spectral radius below 0.999)."""
    nm = int(rng.integers(20, 35))
    n = 2 * nm
    if family == "dense":
        A = rng.standard_normal((n, n))
        return A * rng.uniform(0.9, 0.995) / np.max(np.abs(np.linalg.eigvals(A)))
    r, th = rng.uniform(0.9, 0.995, nm), rng.uniform(0.001, 3.1, nm)
    if family == "repeated":
        r[:] = r[0]
        th[: nm // 2] = th[0]
    if family == "clustered":
        th = th[0] + 1e-6 * rng.standard_normal(nm)
    L = np.zeros((n, n))
    for i in range(nm):
        c, s = r[i] * np.cos(th[i]), r[i] * np.sin(th[i])
        if family == "real":
            L[2 * i, 2 * i] = r[i] * np.sign(rng.standard_normal())
            L[2 * i + 1, 2 * i + 1] = rng.uniform(-0.99, 0.99)
        else:
            L[2 * i: 2 * i + 2, 2 * i: 2 * i + 2] = [[c, s], [-s, c]]
    if family == "jordanish":  # couple each block to the next: block triangular, same spectrum
        sup = np.zeros(n - 1)
        sup[1::2] = rng.uniform(0.0, 0.05, nm - 1)
        L += np.diag(sup, 1)
    T = np.eye(n) + (2.0 if family == "nonnormal" else 0.3) * rng.standard_normal((n, n))
    return T @ L @ np.linalg.inv(T)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--count", type=int, default=60)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    rows: dict[str, list[tuple[float, bool, bool]]] = collections.defaultdict(list)
    bad = 0
    skipped: collections.Counter[str] = collections.Counter()
    for t in range(args.count):
        family = str(rng.choice(FAMILIES))
        A = draw(rng, family)
        if np.max(np.abs(np.linalg.eigvals(A))) >= 0.999:
            skipped[family] += 1  # drawn too close to the unit circle for the truth's budget
            continue
        n = A.shape[0]
        m, p = int(rng.integers(1, 5)), int(rng.integers(1, 5))
        G = DiscreteSystem(A, rng.standard_normal((n, m)), rng.standard_normal((p, n)),
                           np.zeros((p, m)))
        try:
            nb = linf_induced_norm(G)
        except Exception as exc:  # noqa: BLE001 - a refusal is a result
            print(f"{t:3d} {family:10s} n={n}: ERROR {type(exc).__name__}: {str(exc)[:70]}")
            bad += 1
            continue
        res = modal_sums(G.A, G.B, G.C, 2**21, lambda _: False)
        tb = truth_bracket(G, rel_tail=1e-13)
        ok = bool(np.all(nb.entrywise_lower <= tb.hi) and np.all(tb.lo <= nb.entrywise_upper))
        if res is not None:
            lo, hi = res.sums - res.margin, res.sums + res.margin + res.tail
            ok = ok and bool(np.all(lo <= tb.hi) and np.all(tb.lo <= hi))
        ok = ok or not tb.decided
        bad += not ok
        rows[family].append((nb.achieved_rtol, res is None, tb.decided))
        print(f"{t:3d} {family:10s} n={n}: rtol {nb.achieved_rtol:.1e}, modal "
              f"{'declined' if res is None else 'answered'}, truth "
              f"{'decided' if tb.decided else 'undecided'}{'' if ok else '  VIOLATION'}",
              flush=True)
    print(f"\n{'family':10s} {'systems':>7s} {'skipped':>7s} {'declined':>8s} "
          f"{'undecided':>9s} {'worst rtol':>10s}")
    for family in FAMILIES:
        r = rows.get(family, [])
        worst = f"{max(x[0] for x in r):10.1e}" if r else f"{'-':>10s}"
        print(f"{family:10s} {len(r):7d} {skipped[family]:7d} {sum(x[1] for x in r):8d} "
              f"{sum(not x[2] for x in r):9d} {worst}")
    print(f"violations or errors: {bad}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
