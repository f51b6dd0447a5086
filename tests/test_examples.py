"""Every script in ``examples/`` runs headless, succeeds, and writes only figures the docs embed.

Each script is run in a subprocess (its own interpreter, ``MPLBACKEND=Agg``, working directory a
temporary directory) with that directory as its output argument, the convention the example
scripts follow: ``python examples/NAME.py [OUTDIR]`` (``OUTDIR`` defaults to ``docs/figures``,
which is how the committed figures are regenerated). A script fails the test if it exits
non-zero (the scripts check their own claims and exit 1 when one fails), prints nothing, or
writes a PNG that is not committed under ``docs/figures`` (the docs would then embed a stale or
missing figure).

The scripts are independent, so the selected ones are started together on a pool of
``os.cpu_count()`` workers when the first of these tests runs; each test then waits for its own
script. This halves the wall time on the two-core CI machine.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
FIGURES = ROOT / "docs" / "figures"

#: Scripts that take more than ~10 s on the 2-core CI machine (studies, not tutorials).
SLOW = {"certificate_gap.py", "conservatism_study.py", "projection_study.py",
        "realization_study.py"}
#: Upper bound on one script's run time; a script that hangs fails instead of blocking CI.
TIMEOUT_S = 600


def _param(path: Path) -> object:
    marks = [pytest.mark.slow] if path.name in SLOW else []
    return pytest.param(path, id=path.stem, marks=marks)


def _run(script: Path, outdir: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(ROOT))
    return subprocess.run(
        [sys.executable, str(script), str(outdir)],
        cwd=outdir, env=env, capture_output=True, text=True, timeout=TIMEOUT_S,
        stdin=subprocess.DEVNULL, check=False,
    )


@pytest.fixture(scope="module")
def launched(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[dict[Path, tuple[Path, Future[subprocess.CompletedProcess[str]]]]]:
    """Start every selected example script at once; map script -> (outdir, future result)."""
    selected = [
        item.callspec.params["script"]
        for item in request.session.items
        if getattr(item, "originalname", None) == "test_example_runs_headless"
    ]
    pool = ThreadPoolExecutor(max_workers=os.cpu_count() or 1)
    runs = {}
    # longest first, so the pool finishes as early as possible
    for script in sorted(selected, key=lambda p: p.name not in SLOW):
        outdir = tmp_path_factory.mktemp(script.stem)
        runs[script] = (outdir, pool.submit(_run, script, outdir))
    yield runs
    pool.shutdown(wait=True, cancel_futures=True)


def test_examples_exist() -> None:
    assert len(EXAMPLES) >= 5, [p.name for p in EXAMPLES]


@pytest.mark.parametrize("script", [_param(p) for p in EXAMPLES])
def test_example_runs_headless(script: Path, launched: dict) -> None:
    outdir, future = launched[script]
    proc = future.result()
    assert proc.returncode == 0, f"{script.name} failed:\n{proc.stdout[-3000:]}\n{proc.stderr}"
    assert proc.stdout.strip(), f"{script.name} printed nothing"
    pngs = sorted(p.relative_to(outdir) for p in outdir.rglob("*.png"))
    stale = [str(rel) for rel in pngs if not (FIGURES / rel).is_file()]
    assert not stale, f"{script.name} writes {stale}, which are not committed in docs/figures"
