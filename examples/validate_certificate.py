"""Validate a certificate in simulation: try to break it, then find where it does break.

A certified ``beta`` claims that *every* gain sequence with ``||M_t||_{inf->inf} <= beta`` keeps
the true loop stable. Simulating one OCO run cannot test that claim (gradient descent picks one
particular sequence); :func:`robust_oco_cert.validate_certificate` simulates adversarial
admissible sequences instead (random, bang-bang, periodic vertex products, impulse-sign,
greedy) and searches above ``beta`` for the smallest value at which one of them diverges.

On the paper's Section V example (``output`` realization) this script

1. certifies with ``certify_margin`` (norm-bounded Theorem 2 ``beta`` and known-Delta ``beta``);
2. validates the known-Delta ``beta`` on the true plant ``G F``, and the norm-bounded ``beta``
   on the two extreme static uncertainties ``Delta = +delta I`` and ``-delta I``: no run may
   diverge at the certified value (exit code 1 otherwise);
3. reports the smallest diverging ``beta`` found and its witness (how conservative each
   certificate is against this gain class);
4. runs the actual OCO controller at the certified known-Delta ``beta`` with ``simulate``.

Run headless: ``python examples/validate_certificate.py [DIR]`` (11 s measured on a shared
2-core machine at load average 2.5); writes ``validate_certificate.png`` into ``DIR`` (default:
``robust_oco_cert_examples`` in the system's temporary directory).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from robust_oco_cert import (
    OCOController,
    certify_margin,
    lai_seiler,
    simulate,
    validate_certificate,
)  # noqa: E402

#: Where the figures go unless a folder is given (docs/make_figures.py passes docs/figures).
DEFAULT_OUT = Path(tempfile.gettempdir()) / "robust_oco_cert_examples"

T_RUNS = 1000  # horizon of each adversarial run
SEED = 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("outdir", nargs="?", default=DEFAULT_OUT,
                        help="directory for the figure (default: %(default)s)")
    args = parser.parse_args(argv)
    out = Path(args.outdir)
    out.mkdir(parents=True, exist_ok=True)

    ex = lai_seiler()
    rep = certify_margin(ex.plant, ex.K, uncertainty=ex.Delta)
    known = rep.known_delta.beta
    print(f"certified: beta = {rep.beta:.6g} for every ||Delta|| <= {rep.delta:.6g}; "
          f"beta = {known:.6g} for the paper's F")

    cases = {
        "known Delta (true plant G F)": validate_certificate(
            ex.plant, ex.K, beta=known, uncertainty=ex.Delta, T=T_RUNS, seed=SEED),
        f"norm bound (Delta = +/-{rep.delta:.3g} I)": validate_certificate(
            ex.plant, ex.K, beta=rep.beta, delta=rep.delta, T=T_RUNS, seed=SEED),
    }
    ok = True
    for name, v in cases.items():
        ok &= v.passed
        print(f"\n{name}: beta = {v.beta:.6g}, {v.runs.n_runs} adversarial runs, "
              f"{int(v.runs.diverged.sum())} diverged -> passed = {v.passed}")
        print(f"  largest exact rate at beta: {v.runs.max_exact_rate:.4g} per step "
              f"({v.runs.most_destabilising_family}); observed growth at most "
              f"{v.runs.max_growth_rate:.4g}")
        s = v.search
        if s is not None and s.upper is not None:
            print(f"  smallest diverging beta found: {s.upper:.9g} "
                  f"({s.upper / v.beta:.3g} x the certified value; rho(product) = 1 in "
                  f"[{s.marginal:.9g}, {s.upper:.9g}])")
            w = s.witness
            print(f"  witness: gains of the {w.family} family ({w.label}) on the '{w.plant}' "
                  f"plant;\n           its period ({w.period} steps) repeated grows the loop by "
                  f"exactly {w.exact_rate:.4g} per step at beta = {w.beta:.6g}")
        else:
            print("  no diverging beta found up to the search limit")

    ctrl = OCOController(ex.plant, ex.K, H=ex.H, eta=ex.eta, Q=ex.Q, R=ex.R, beta=known)
    tr = simulate(ctrl, uncertainty=ex.Delta, disturbance=ex.disturbance())
    print(f"\nOCO controller at beta = {known:.6g} on G F: diverged = {tr.diverged}, "
          f"J_T/T = {tr.average_cost:.2f}, sup_t ||M_t|| = {np.abs(tr.gains).max():.4f}")

    fig, axes = plt.subplots(1, 2, figsize=(10.0, 3.6), layout="constrained")
    for ax, (name, v) in zip(axes, cases.items(), strict=True):
        tested = [(v.beta, v.runs.max_exact_rate)]
        tested += [(b, g) for b, g, _ in (v.search.evaluations if v.search else ())]
        ev = np.array(tested)
        order = np.argsort(ev[:, 0])
        ax.plot(ev[order, 0], ev[order, 1], "o-", ms=4, lw=1.2, label="worst adversarial run")
        ax.axhline(0.0, color="C3", lw=1, ls="--", label="rho(period product) = 1")
        ax.axvline(v.beta, color="C2", lw=1.5, label=f"certified beta = {v.beta:.3g}")
        if v.search is not None and v.search.upper is not None:
            ax.axvline(v.search.upper, color="C3", lw=1.2, ls=":",
                       label=f"diverges from beta = {v.search.upper:.3g}")
        ax.set_xlabel(r"$\beta$")
        ax.set_ylabel("exact rate log rho(product) / period")
        ax.set_title(name, fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
    path = out / "validate_certificate.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f"wrote {path}")
    return 0 if ok and not tr.diverged else 1


if __name__ == "__main__":
    raise SystemExit(main())
