"""`xilbench` with no subcommand: the operator console (TUI)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path


def main(args: argparse.Namespace) -> int:
    from console.tui.app import XilbenchApp

    runs_dir = Path(os.environ.get("XILBENCH_RUNS_DIR", "runs"))
    XilbenchApp(runs_dir=runs_dir).run()
    return 0
