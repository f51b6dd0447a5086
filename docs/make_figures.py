"""Regenerate every figure under ``docs/figures/``: one command for the whole documentation.

Run from the repository root (the package need not be installed)::

    python docs/make_figures.py                 # everything (about 25 min on 2 busy cores)
    python docs/make_figures.py --only paper beta_sweep
    python docs/make_figures.py --list          # the steps and the files each one writes

Each step runs a script of the project with ``docs/figures`` as its output folder: the example
scripts (``python examples/NAME.py docs/figures``), the paper's Section V
(``robust-oco-cert reproduce``, whose PNGs are copied to ``paper_<realization>_<figure>.png``)
and the soundness campaign (``benchmarks/soundness_campaign.py``, the longest step). A step
that fails stops the run with its exit code; the scripts check their own claims.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"


def _example(name: str) -> Callable[[], list[str]]:
    return lambda: [sys.executable, str(ROOT / "examples" / f"{name}.py"), str(FIGURES)]


#: Step name -> (files it writes under docs/figures, command); the steps without a command
#: (the paper, the safety-filter experiment) copy figures from a temporary folder.
STEPS: dict[str, tuple[tuple[str, ...], Callable[[], list[str]] | None]] = {
    "certify_your_plant": (("certify_your_plant.png",), _example("certify_your_plant")),
    "custom_estimator_and_lti_baseline": (("custom_estimator.png", "lti_baseline_sweep.png"),
                                          _example("custom_estimator_and_lti_baseline")),
    "choose_projection": (("choose_projection.png",), _example("choose_projection")),
    "beta_sweep": (("beta_sweep.png",), _example("beta_sweep")),
    "field_plant": (("field_plant.png",), _example("field_plant")),
    "validate_certificate": (("validate_certificate.png",), _example("validate_certificate")),
    "projection_closed_loop": (("projection_closed_loop.png",),
                               _example("projection_closed_loop")),
    "projection_study": (("projection_study.png",), _example("projection_study")),
    "certificate_gap": (("certificate_gap.png",), _example("certificate_gap")),
    "conservatism_study": (("conservatism_study.png", "conservatism_weights.png",
                            "conservatism_study.json"), _example("conservatism_study")),
    "paper": (tuple(f"paper_{r}_{f}.png" for r in ("output", "scaled", "unit")
                    for f in ("u_oco", "c_oco", "beta_sweep"))
              + ("paper_scaled_paper-index_beta_sweep.png", "paper_scaled_paper-index_c_oco.png"),
              None),
    "safety_filter": (("safety_filter_tutorial.png",), _example("safety_filter")),
    "safety_filter_experiment": (("safety_filter_experiment.png",), None),
    "margin_curve": (("margin_curve.png",), lambda: [
        sys.executable, "-c",
        "import matplotlib; matplotlib.use('Agg'); "
        "from robust_oco_cert import certify_margin, lai_seiler; ex = lai_seiler(); "
        "ax = certify_margin(ex.plant, ex.K, uncertainty=ex.Delta).plot(l2_points=24); "
        f"ax.figure.savefig({str(FIGURES / 'margin_curve.png')!r}, dpi=120)"]),
    "soundness_campaign": (("soundness_campaign.png",), lambda: [
        sys.executable, str(ROOT / "benchmarks" / "soundness_campaign.py"), "--cases", "300",
        "--workers", "2", "--json", os.path.join(tempfile.gettempdir(), "campaign.json"),
        "--figure", str(FIGURES / "soundness_campaign.png")]),
}


def _run(cmd: list[str]) -> None:
    env = dict(os.environ, MPLBACKEND="Agg",
               PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    print("$", " ".join(cmd), flush=True)
    subprocess.run(cmd, cwd=ROOT, env=env, check=True)


def _safety_experiment() -> None:
    """``robust-oco-cert reproduce --experiment safety-filter``, its figure under its docs name."""
    with tempfile.TemporaryDirectory() as tmp:
        _run([sys.executable, "-m", "robust_oco_cert", "reproduce", "--experiment",
              "safety-filter", "--out", tmp])
        shutil.copyfile(f"{tmp}/safety_filter.png", FIGURES / "safety_filter_experiment.png")


def _paper() -> None:
    """``robust-oco-cert reproduce``, then copy its PNGs under their documentation names."""
    cli = [sys.executable, "-m", "robust_oco_cert", "reproduce", "--quiet"]
    with tempfile.TemporaryDirectory() as tmp:
        _run([*cli, "--out", f"{tmp}/consistent"])
        _run([*cli, "--out", f"{tmp}/paper", "--realization", "scaled", "--ideal-index", "paper"])
        for r in ("output", "scaled", "unit"):
            for f in ("u_oco", "c_oco", "beta_sweep"):
                shutil.copyfile(f"{tmp}/consistent/{r}/{f}.png", FIGURES / f"paper_{r}_{f}.png")
        for f in ("beta_sweep", "c_oco"):
            shutil.copyfile(f"{tmp}/paper/scaled/{f}.png",
                            FIGURES / f"paper_scaled_paper-index_{f}.png")


def main(argv: list[str] | None = None) -> int:
    """Run the selected steps (all by default); return the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="+", choices=list(STEPS), metavar="STEP",
                        help=f"run only these steps (of: {', '.join(STEPS)})")
    parser.add_argument("--list", action="store_true", help="list the steps and their files")
    args = parser.parse_args(argv)
    if args.list:
        for name, (files, _) in STEPS.items():
            print(f"{name}: {', '.join(files)}")
        return 0
    FIGURES.mkdir(parents=True, exist_ok=True)
    for name in args.only or STEPS:
        t0 = time.perf_counter()
        command = STEPS[name][1]
        try:
            if command is not None:
                _run(command())
            elif name == "paper":
                _paper()
            else:
                _safety_experiment()
        except subprocess.CalledProcessError as exc:
            print(f"step {name} failed with exit code {exc.returncode}", file=sys.stderr)
            return exc.returncode or 1
        print(f"-- {name}: {time.perf_counter() - t0:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
