"""Time certify_margin on the field's plants: lightly damped flexible structures, 20-1000 states.

Plants: :func:`robust_oco_cert.examples.flexible_structure` with ``n_modes = 10, 50, 200, 500``
(20, 100, 400 and 1000 states), 6 inputs, damping 0.5-2 %, modes 0.5-60 rad/s, ZOH at
``dt = 0.01``, seed 0, baseline ``K`` from ``control.dlqr`` (``Q = I``, ``R = I``). The plant and
its gain are generated once per size (not timed: one Riccati solve, ``O(n^3)``).

For each size, in the same run:

- ``certify_margin((A, B), K, delta=0.05)`` end to end (default settings): time, status, the
  truncation horizon and the relative gap ``(upper - lower) / upper`` of the bounds on
  ``||P11||`` it certified; a refusal (any exception) is printed with its message;
- python-control's route, uncertified: ``control.impulse_response`` of ``P11`` over the same
  horizon (or, if ``certify_margin`` refused, the horizon at which ``rho(A - B K)^k`` falls below
  ``1e-12``, marked ``est``) followed by the sums of ``|h|`` (``N_ij`` and the row-sum norm);
- the ratio ``python-control time / certify_margin time`` (above 1: the certified route is
  faster; ``> r`` when python-control was stopped at the time limit, ``r = limit / certify
  time``).

Each measurement runs in a child process with a time limit (``--time-limit`` seconds); one that
exceeds it is stopped and reported as ``timeout``. Timings depend on the load of the machine:
the load average is printed with them.

Run from the repository root: ``python benchmarks/bench_field.py [--sizes 20,100,400,1000]
[--time-limit 600] [--json out.json]``. Exit code 0 (a benchmark, not a test).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

import numpy as np  # noqa: E402

from robust_oco_cert import build_lft, certify_margin  # noqa: E402
from robust_oco_cert.examples import flexible_structure  # noqa: E402

#: Uncertainty bound of the benchmark.
DELTA = 0.05
#: Default sizes (states); each is 2 n_modes.
SIZES = (20, 100, 400, 1000)
#: End-to-end time targets (seconds) by number of states, each certified to rtol <= 1e-9.
TIME_TARGETS = {400: 3.0, 1000: 20.0}
#: Relative size of ``rho^k`` that defines the estimated horizon when certify_margin refused.
EST_TAIL = 1e-12


def _certify(A: np.ndarray, B: np.ndarray, K: np.ndarray) -> dict[str, Any]:
    start = time.perf_counter()
    try:
        rep = certify_margin((A, B), K, delta=DELTA)
    except Exception as exc:  # noqa: BLE001 - a refusal is a result of the benchmark
        return {"seconds": time.perf_counter() - start, "error": f"{type(exc).__name__}: {exc}"}
    seconds = time.perf_counter() - start
    nb = rep.norm_bound
    return {"seconds": seconds, "status": rep.status, "beta": rep.beta,
            "horizon": int(nb.horizon), "achieved_rtol": (nb.upper - nb.lower) / nb.upper}


def _control_route(A: np.ndarray, B: np.ndarray, K: np.ndarray, horizon: int) -> dict[str, Any]:
    import control

    P11 = build_lft((A, B), K).P11
    sys_ = control.ss(P11.A, P11.B, P11.C, P11.D, True)
    start = time.perf_counter()
    resp = control.impulse_response(sys_, T=np.arange(horizon))
    h = np.asarray(resp.outputs)  # (outputs, inputs, time) for a MIMO system
    h = h.reshape(P11.noutputs, P11.ninputs, -1) if h.ndim == 3 else h.reshape(1, 1, -1)
    N = np.abs(h).sum(axis=2)
    norm = float(N.sum(axis=1).max())
    return {"seconds": time.perf_counter() - start, "norm": norm}


def _child(fn_name: str, args: tuple[Any, ...], queue: Any) -> None:
    fn = {"certify": _certify, "control": _control_route}[fn_name]
    try:
        queue.put(fn(*args))
    except Exception as exc:  # noqa: BLE001 - reported, not raised
        queue.put({"error": f"{type(exc).__name__}: {exc}"})


def run_limited(fn_name: str, args: tuple[Any, ...], limit: float) -> dict[str, Any]:
    """Run ``fn_name(*args)`` in a child process; ``{"timeout": limit}`` if it takes longer."""
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_child, args=(fn_name, args, queue))
    proc.start()
    start = time.perf_counter()
    try:
        out = queue.get(timeout=limit)
    except Exception:  # noqa: BLE001 - queue.Empty: over the time limit
        out = {"timeout": limit, "seconds": time.perf_counter() - start}
    proc.join(timeout=5)
    if proc.is_alive():
        proc.terminate()
        proc.join()
    return out


def estimated_horizon(rho: float) -> int:
    """Smallest ``k`` with ``rho^k <= EST_TAIL``."""
    return int(math.ceil(math.log(EST_TAIL) / math.log(rho)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default=",".join(map(str, SIZES)),
                    help="comma-separated numbers of states (even)")
    ap.add_argument("--time-limit", type=float, default=600.0,
                    help="seconds allowed for each measurement")
    ap.add_argument("--json", default=None, help="also write the results to this file")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    if any(s < 2 or s % 2 for s in sizes):
        ap.error(f"--sizes must be even numbers >= 2 (2 states per mode); found {sizes}")

    rows = []
    print(f"load average {os.getloadavg()[0]:.2f} (1 min) at start; delta = {DELTA}")
    head = (f"{'states':>6} {'rho(A-BK)':>11} {'gen s':>7} {'horizon':>9} {'rtol':>9} "
            f"{'certify s':>10} {'control s':>10} {'ratio':>7}  status")
    print(head)
    print("-" * len(head))
    for n in sizes:
        t0 = time.perf_counter()
        fs = flexible_structure(n // 2)
        gen = time.perf_counter() - t0
        A, B, K = np.array(fs.A), np.array(fs.B), np.array(fs.K)
        cert = run_limited("certify", (A, B, K), args.time_limit)
        horizon = cert.get("horizon")
        est = horizon is None
        if est:
            horizon = estimated_horizon(fs.spectral_radius)
        ctrl = run_limited("control", (A, B, K, horizon), args.time_limit)
        ok_c, ok_p = "seconds" in cert and "timeout" not in cert and "error" not in cert, \
            "norm" in ctrl
        ratio = ctrl["seconds"] / cert["seconds"] if ok_c and ok_p else math.nan
        # python-control stopped at the time limit: the ratio is at least limit / certify time
        ratio_s = (f"{'>' + format(args.time_limit / cert['seconds'], '.0f'):>7}"
                   if ok_c and "timeout" in ctrl else f"{ratio:>7.2f}")
        if "timeout" in cert:
            status = f"certify_margin: timeout after {args.time_limit:g} s"
        elif "error" in cert:
            status = f"certify_margin refused: {cert['error']}"
        else:
            status = f"{cert['status']}, beta = {cert['beta']:.6g}"
        if "timeout" in ctrl:
            status += f"; python-control: timeout after {args.time_limit:g} s"
        elif "error" in ctrl:
            status += f"; python-control: {ctrl['error']}"
        rt = f"{cert['achieved_rtol']:.1e}" if "achieved_rtol" in cert else "-"
        cs = f"{cert['seconds']:.2f}" if ok_c else ("timeout" if "timeout" in cert else
                                                     f"({cert['seconds']:.1f})")
        ps = f"{ctrl['seconds']:.2f}" if ok_p else "timeout" if "timeout" in ctrl else "-"
        print(f"{n:>6} {fs.spectral_radius:>11.7f} {gen:>7.1f} "
              f"{str(horizon) + (' est' if est else ''):>9} {rt:>9} {cs:>10} {ps:>10} "
              f"{ratio_s}  {status}", flush=True)
        rows.append({"states": n, "rho": fs.spectral_radius, "generate_s": gen,
                     "horizon": horizon, "horizon_estimated": est, "certify": cert,
                     "control": ctrl, "ratio": ratio})
    print(f"load average {os.getloadavg()[0]:.2f} (1 min) at end")
    for row in rows:
        cert, n = row["certify"], row["states"]
        ok_c = "seconds" in cert and "achieved_rtol" in cert
        budget = TIME_TARGETS.get(n)
        if budget is not None:
            met = ok_c and cert["seconds"] <= budget and cert["achieved_rtol"] <= 1e-9
            got = (f"{cert['seconds']:.2f} s, rtol {cert['achieved_rtol']:.1e}" if ok_c
                   else "not certified")
            print(f"target {n} states: certified to rtol <= 1e-9 in <= {budget:g} s: "
                  f"{'met' if met else 'MISSED'} ({got})")
        ctrl = row["control"]
        if n >= 100 and ok_c and "error" in ctrl:
            print(f"target {n} states: >= 10x python-control's route: no ratio (the route "
                  f"failed: {ctrl['error'][:60]})")
        elif n >= 100 and ok_c:
            low = (ctrl["seconds"] if "norm" in ctrl else args.time_limit) / cert["seconds"]
            print(f"target {n} states: >= 10x python-control's route: "
                  f"{'met' if low >= 10 else 'MISSED'} ({'' if 'norm' in ctrl else '> '}"
                  f"{low:.0f}x)")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
