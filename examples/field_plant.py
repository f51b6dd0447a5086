"""Certify a lightly damped flexible structure: 100 states, closed-loop spectral radius 0.9996.

The plant is :func:`robust_oco_cert.examples.flexible_structure` with 50 modes (damping 0.5-2 %,
0.5-60 rad/s, six actuators, zero-order hold at 10 ms) and its LQR baseline. The script

1. certifies the margin at ``delta = 0.05`` with :func:`robust_oco_cert.certify_margin` at its
   default settings and prints the report;
2. recomputes the certified bracket on ``||P11||`` with the truncation horizon capped at
   ``512, 1024, ..., 65536`` terms (:func:`robust_oco_cert.linf_induced_norm` with
   ``max_horizon``): below about ``1 / (1 - rho)`` terms the tail bound dominates the gap, then it
   falls like ``rho^N`` until the rounding margin (a few ``1e-11`` of the norm here) is all that
   is left;
3. checks that every bracket contains every other one's lower end (they bound the same number)
   and that the default one is certified to a relative gap of ``1e-9``;
4. draws the brackets and the two parts of the gap against the horizon.

Run: ``PYTHONPATH=. python examples/field_plant.py [outdir]`` (30 s on a 2-core machine at load
average 5.5);
writes ``field_plant.png`` into ``outdir`` (default: ``robust_oco_cert_examples`` in the system's
temporary directory). Exit code 1 if a check fails.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from robust_oco_cert import build_lft, certify_margin, linf_induced_norm  # noqa: E402
from robust_oco_cert.examples import flexible_structure  # noqa: E402

HORIZONS = [2**k for k in range(9, 17)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("outdir", nargs="?",
                        default=Path(tempfile.gettempdir()) / "robust_oco_cert_examples")
    outdir = Path(parser.parse_args(argv).outdir)
    outdir.mkdir(parents=True, exist_ok=True)

    fs = flexible_structure(50)
    print(f"flexible structure: {fs.A.shape[0]} states, {fs.B.shape[1]} inputs, "
          f"rho(A - B K) = {fs.spectral_radius:.7f}")
    start = time.perf_counter()
    report = certify_margin((fs.A, fs.B), fs.K, delta=0.05)
    print(f"certify_margin: {time.perf_counter() - start:.2f} s")
    print(report)

    P11 = build_lft((fs.A, fs.B), fs.K).P11
    rows = []
    for h in HORIZONS:
        nb = linf_induced_norm(P11, max_horizon=h)
        rows.append((nb.horizon, nb.lower, nb.upper, float(nb.tail_bound.sum(axis=1).max()),
                     float(nb.fp_margin.sum(axis=1).max())))
    default = report.norm_bound
    print("\n| horizon | lower | upper | relative gap | tail bound | rounding margin |")
    print("|--:|--:|--:|--:|--:|--:|")
    for h, lo, up, tail, margin in rows:
        print(f"| {h} | {lo:.10g} | {up:.10g} | {(up - lo) / up:.2e} | {tail:.2e} | "
              f"{margin:.2e} |")

    ok = True
    lowers = [r[1] for r in rows] + [default.lower]
    uppers = [r[2] for r in rows] + [default.upper]
    if max(lowers) > min(uppers):
        print("FAILED: two brackets of the same norm do not overlap")
        ok = False
    if not default.achieved_rtol <= 1e-9:
        print(f"FAILED: the default bracket reached only {default.achieved_rtol:.2g}")
        ok = False

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    hs = np.array([r[0] for r in rows], dtype=float)
    ax1.fill_between(hs, [r[1] for r in rows], [r[2] for r in rows], alpha=0.3,
                     label="certified bracket at that horizon")
    ax1.plot(hs, [r[1] for r in rows], "o-", ms=3, label="lower bound")
    ax1.plot(hs, [r[2] for r in rows], "s-", ms=3, label="upper bound")
    ax1.axhline(default.upper, color="k", lw=0.8, ls="--",
                label=f"default: [{default.lower:.9g}, {default.upper:.9g}]")
    ax1.set_xscale("log", base=2)
    ax1.set_xlabel("truncation horizon N (terms)")
    ax1.set_ylabel(r"$\|P_{11}\|_{\infty\to\infty}$")
    ax1.set_title(f"{fs.A.shape[0]}-state flexible structure, "
                  f"$\\rho = {fs.spectral_radius:.5f}$")
    ax1.legend(fontsize=8)
    ax2.loglog(hs, [(r[2] - r[1]) / r[2] for r in rows], "o-", label="relative gap")
    ax2.loglog(hs, [r[3] / r[2] for r in rows], "^--", label="tail bound / upper")
    ax2.loglog(hs, [r[4] / r[2] for r in rows], "v--", label="rounding margin / upper")
    ax2.axhline(1e-9, color="k", lw=0.8, ls=":", label="1e-9 (default aim)")
    ax2.set_xscale("log", base=2)
    ax2.set_xlabel("truncation horizon N (terms)")
    ax2.set_title("where the gap comes from")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(outdir / "field_plant.png", dpi=120)
    print(f"\nwrote {outdir / 'field_plant.png'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
