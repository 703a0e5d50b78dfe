"""The `graspkit` command's entry point: a Ctrl-C while the libraries load is one line, not a traceback."""

from __future__ import annotations

import sys


def main() -> None:
    """Import the command line (typer, numpy, ...) under a KeyboardInterrupt guard, then run it."""
    try:
        from graspkit.cli.app import run_program
    except KeyboardInterrupt:
        sys.stderr.write("graspkit: interrupted\n")
        sys.exit(130)
    run_program()
