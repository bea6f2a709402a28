"""`xilbench` with no subcommand: the operator console (TUI). Not built yet."""

from __future__ import annotations

import argparse

from sim.errors import XilbenchError


def main(args: argparse.Namespace) -> int:
    raise XilbenchError("the console (TUI) is not available yet; use 'xilbench run A1'")
