"""Time the exact stability boundary (``stability_boundary``) per plant, with its bracket width.

Plants (the three of ``examples/conservatism_study.py``): the paper's Section V example in the
realizations ``output`` and ``scaled`` (``Delta = F - 1``, ``H = 1``: two vertex matrices of
size 4) and the two-mass-spring MIMO benchmark (4 states, 2 inputs, two actuator lags: 64 vertex
matrices of size 10).

For each plant one cold call (the boundary is not cached) is timed; printed are the certified
``beta``, the witness ``beta_upper``, the width ``beta_upper / beta - 1``, the certificate kind,
the witness period, the time, how far the proven witness end lies above the floating-point
crossing ``ρ(Π(β)) = 1`` of the same sequence, and the ratios to the targets (width <= 1e-3
in <= 10 s for the paper example, <= 1e-2 in <= 60 s for the two-mass-spring plant). The
anchor is the target: ratio = measured / target, <= 1 meets it; the script exits 1 when a
plant misses its target. ``uptime`` load is printed: the machine is shared.

Run from the repository root: ``python benchmarks/bench_jsr.py [--plants output scaled tms]
[--json out.json]``.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout

from robust_oco_cert import lai_seiler  # noqa: E402
from robust_oco_cert.boundary import marginal_beta, stability_boundary  # noqa: E402
from robust_oco_cert.matrix_products import product_rate  # noqa: E402
from robust_oco_cert.structure import block_diagonal  # noqa: E402

#: (width, seconds) targets per plant.
TARGETS = {"output": (1e-3, 10.0), "scaled": (1e-3, 10.0), "tms": (1e-2, 60.0)}


def _study_module():
    spec = importlib.util.spec_from_file_location("conservatism_study",
                                                  ROOT / "examples" / "conservatism_study.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["conservatism_study"] = mod
    spec.loader.exec_module(mod)
    return mod


def plant(name: str):
    """``(plant, K, Delta)`` of a benchmark plant."""
    if name in ("output", "scaled"):
        ex = lai_seiler(name)
        return (ex.A, ex.B), ex.K, ex.Delta
    cs = _study_module()
    A, B, K = cs.two_mass_spring()
    return (A, B), K, block_diagonal([cs.actuator_delta(0.2, 1.0), cs.actuator_delta(0.3, 0.9)])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", nargs="+", default=list(TARGETS), choices=list(TARGETS))
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()}")
    rows = []
    for name in args.plants:
        p, K, D = plant(name)
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            b = stability_boundary(p, K, D)
        dt = time.perf_counter() - t0
        w_t, s_t = TARGETS[name]
        kind = type(b.certificate).__name__
        if kind == "PolytopeNorm":
            kind += f" of {b.certificate.n_vertices} vertices"
        row = {"plant": name, "beta": b.beta, "beta_upper": b.beta_upper, "width": b.width,
               "certificate": kind, "period": b.witness_period, "seconds": dt,
               "width_ratio": b.width / w_t, "time_ratio": dt / s_t,
               "constant_found": b.constant.beta, "verified": b.verify()}
        # how far the proven witness end lies above the floating-point crossing rho(Pi) = 1
        crossing = marginal_beta(
            lambda x, b=b: product_rate(b.loop.vertices(x), b.witness), 0.0, b.beta_upper * 1.01)[1]
        row["proof_gap"] = b.beta_upper / crossing - 1.0
        rows.append(row)
        print(f"{name:7s} proven witness end / floating-point crossing - 1 = "
              f"{row['proof_gap']:.2e}")
        print(f"{name:7s} beta={b.beta:.7g} beta_upper={b.beta_upper:.7g} width={b.width:.2e} "
              f"({kind}, witness period {b.witness_period}) {dt:6.1f} s | width/target "
              f"{row['width_ratio']:.3g}, time/target {row['time_ratio']:.3g} | constant M "
              f"found at {b.constant.beta:.6g} | verify {row['verified']}", flush=True)
    print(f"load average after: {os.getloadavg()}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    missed = [r["plant"] for r in rows
              if not (r["width_ratio"] <= 1 and r["time_ratio"] <= 1 and r["verified"])]
    if missed:
        print(f"target missed: {', '.join(missed)}")
        sys.exit(1)


if __name__ == "__main__":
    main()
