"""Time the projections onto the induced ∞-norm ball against the cvxpy anchor.

For each size (nu, nx*H) in (1, 1), (5, 50), (20, 500) it times, on the same random gradient
steps (beta = 0.75 x the median row l1 norm: more than half the rows are outside the ball):

- ``exact``: ``project_linf_ball(V, beta)`` (public function, with input checks),
- ``kernel``: ``project_rows_l1(V, beta)`` (the check-free fast path the simulator uses),
- ``radial``: ``project_linf_ball(V, beta, method="radial")`` (paper eq. projection-explicit),
- ``cvxpy cold``: the first solve for a shape (canonicalisation + Clarabel),
- ``cvxpy warm``: re-solves with new data (the cached, parameterised problem),

and prints the ratio warm-cvxpy / exact next to the issue's targets. Timings are the best of
several repeats (robust to other load on the machine), per call.

Run from the repository root: ``PYTHONPATH=. python benchmarks/bench_projections.py
[--seed 0] [--json out.json]`` (``PYTHONPATH`` is not needed once the package is installed).
Exit code 1 if a target is missed.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable

import cvxpy  # noqa: F401  (imported here so that "cvxpy cold" does not include the import)
import numpy as np

from robust_oco_cert.projections import project_linf_ball, project_rows_l1

SIZES = [(1, 1), (5, 50), (20, 500)]
N_STEPS = 8  # distinct gradient steps cycled through in every timing loop

# targets on this machine
TARGET_EXACT_US = {(1, 1): 20.0, (5, 50): 100.0}
TARGET_RATIO = {(20, 500): 1000.0}


def best_time_per_call(fn: Callable[[np.ndarray, float], object], steps, *, budget: float) -> float:
    """Best-of-repeats seconds per call, cycling through ``steps``; about ``budget`` s in total."""
    start = time.perf_counter()
    for V, beta in steps:  # calibrate the loop length
        fn(V, beta)
    per_call = (time.perf_counter() - start) / len(steps)
    loops = max(1, int(budget / 7 / max(per_call, 1e-9) / len(steps)))
    best = float("inf")
    for _ in range(7):
        start = time.perf_counter()
        for _ in range(loops):
            for V, beta in steps:
                fn(V, beta)
        best = min(best, (time.perf_counter() - start) / (loops * len(steps)))
    return best


def random_steps(
    rng: np.random.Generator, shape: tuple[int, int]
) -> list[tuple[np.ndarray, float]]:
    steps = []
    for _ in range(N_STEPS):
        V = rng.normal(size=shape)
        steps.append((V, 0.75 * float(np.median(np.abs(V).sum(axis=1)))))
    return steps


def bench_size(shape: tuple[int, int], rng: np.random.Generator) -> dict[str, object]:
    steps = random_steps(rng, shape)
    # every shape is timed once: its first cvxpy call builds and canonicalises the problem
    start = time.perf_counter()
    project_linf_ball(*steps[0], method="cvxpy")
    cold = time.perf_counter() - start
    cvx_budget = 3.0 if shape[0] * shape[1] > 1000 else 1.0
    row: dict[str, object] = {
        "shape": list(shape),
        "exact_s": best_time_per_call(project_linf_ball, steps, budget=0.5),
        "kernel_s": best_time_per_call(project_rows_l1, steps, budget=0.5),
        "radial_s": best_time_per_call(
            lambda V, b: project_linf_ball(V, b, method="radial"), steps, budget=0.5
        ),
        "cvxpy_cold_s": cold,
        "cvxpy_warm_s": best_time_per_call(
            lambda V, b: project_linf_ball(V, b, method="cvxpy"), steps, budget=cvx_budget
        ),
    }
    row["ratio_cvxpy_over_exact"] = row["cvxpy_warm_s"] / row["exact_s"]
    row["max_abs_diff_exact_cvxpy"] = max(
        float(np.abs(project_linf_ball(V, b) - project_linf_ball(V, b, method="cvxpy")).max())
        for V, b in steps
    )
    return row


def verdicts(row: dict[str, object]) -> list[str]:
    shape = tuple(row["shape"])
    out = []
    if shape in TARGET_EXACT_US:
        got = row["exact_s"] * 1e6
        ok = got <= TARGET_EXACT_US[shape]
        out.append(
            f"exact {got:.1f} us <= {TARGET_EXACT_US[shape]:.0f} us: {'PASS' if ok else 'FAIL'}"
        )
    if shape in TARGET_RATIO:
        got = row["ratio_cvxpy_over_exact"]
        ok = got >= TARGET_RATIO[shape]
        out.append(
            f"warm cvxpy / exact {got:.0f}x >= {TARGET_RATIO[shape]:.0f}x: "
            f"{'PASS' if ok else 'FAIL'}"
        )
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", help="also write the results to this JSON file")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    rows = [bench_size(shape, rng) for shape in SIZES]

    header = (
        f"{'shape':>10} {'exact':>10} {'kernel':>10} {'radial':>10} {'cvxpy warm':>12} "
        f"{'cvxpy cold':>12} {'cvxpy/exact':>12} {'max|exact-cvxpy|':>17}"
    )
    print(header)
    print("-" * len(header))
    for row in rows:
        print(
            f"{str(tuple(row['shape'])):>10} {row['exact_s'] * 1e6:>8.1f}us "
            f"{row['kernel_s'] * 1e6:>8.1f}us {row['radial_s'] * 1e6:>8.1f}us "
            f"{row['cvxpy_warm_s'] * 1e3:>10.2f}ms {row['cvxpy_cold_s'] * 1e3:>10.2f}ms "
            f"{row['ratio_cvxpy_over_exact']:>11.0f}x {row['max_abs_diff_exact_cvxpy']:>17.1e}"
        )
    print()
    failed = False
    for row in rows:
        for line in verdicts(row):
            failed |= line.endswith("FAIL")
            print(f"{str(tuple(row['shape'])):>10}  {line}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
