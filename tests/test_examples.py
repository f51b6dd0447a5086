"""Every script in ``examples/`` runs headless, succeeds, and writes only figures the docs embed.

Each script is run in a subprocess (its own interpreter, ``MPLBACKEND=Agg``, working directory a
temporary directory) with the temporary directory as its output argument, the convention all
example scripts follow: ``python examples/NAME.py [OUTDIR]`` (``OUTDIR`` defaults to
``docs/figures``, which is how the committed figures are regenerated). A script fails the test
if it exits non-zero (the scripts check their own claims and exit 1 when one fails), if it
writes no figure, or if it writes a PNG that is not committed under ``docs/figures`` (the docs
would then embed a stale or missing figure).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
FIGURES = ROOT / "docs" / "figures"

#: Scripts that take more than a few seconds (measured on the 2-core CI machine).
SLOW = {"projection_study.py"}
#: Upper bound on one script's run time; a script that hangs fails instead of blocking CI.
TIMEOUT_S = 300


def _param(path: Path) -> object:
    marks = [pytest.mark.slow] if path.name in SLOW else []
    return pytest.param(path, id=path.stem, marks=marks)


def test_examples_exist() -> None:
    assert len(EXAMPLES) >= 5, [p.name for p in EXAMPLES]


@pytest.mark.parametrize("script", [_param(p) for p in EXAMPLES])
def test_example_runs_headless(script: Path, tmp_path: Path) -> None:
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(ROOT))
    proc = subprocess.run(
        [sys.executable, str(script), str(tmp_path)],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=TIMEOUT_S,
        stdin=subprocess.DEVNULL, check=False,
    )
    assert proc.returncode == 0, f"{script.name} failed:\n{proc.stdout[-3000:]}\n{proc.stderr}"
    assert proc.stdout.strip(), f"{script.name} printed nothing"
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert pngs, f"{script.name} wrote no figure into {tmp_path}"
    stale = [name for name in pngs if not (FIGURES / name).is_file()]
    assert not stale, f"{script.name} writes {stale}, which are not committed in docs/figures"
