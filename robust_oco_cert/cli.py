"""Command-line interface ``robust-oco-cert`` (a thin layer over the public functions)."""

from __future__ import annotations

import argparse
import sys

from . import __version__

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    parser = argparse.ArgumentParser(prog="robust-oco-cert", description=__doc__)
    parser.add_argument("--version", action="version", version=f"robust-oco-cert {__version__}")
    parser.parse_args(argv)
    print(f"robust-oco-cert {__version__}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
