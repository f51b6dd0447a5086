"""The reports quoted in the README and the quick start are the CLI's real output.

They are pasted by hand into Markdown; this test keeps them from drifting when the report
format or the numbers change.
"""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

from robust_oco_cert.cli import main

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def report() -> list[str]:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["certify", "--example", "lai-seiler"]) == 0
    return buf.getvalue().rstrip("\n").splitlines()


def _first_block(path: Path, after: str, lang: str) -> list[str]:
    text = path.read_text()
    start = text.index(after)
    m = re.compile(rf"```{lang}\n(.*?)```", re.S).search(text, start)
    assert m, f"no ```{lang} block after {after!r} in {path.name}"
    return m.group(1).rstrip("\n").splitlines()


def test_quickstart_report_is_the_cli_output(report):
    assert _first_block(ROOT / "docs" / "quickstart.md", "The first command prints", "text") \
        == report


def test_readme_report_lines_are_cli_output_lines(report):
    block = _first_block(ROOT / "README.md", "## What the main job prints", "")
    shown = [line for line in block if line.strip() != "..."]
    assert len(shown) >= 5
    for line in shown:
        assert line in report, f"README line not in the CLI output: {line!r}"
