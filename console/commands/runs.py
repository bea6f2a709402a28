"""`xilbench runs`: not built yet (see the issue tracker)."""

from __future__ import annotations

import argparse

from sim.errors import XilbenchError


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("runs", help="(not available yet)")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    raise XilbenchError("'xilbench runs' is not available yet in this version")
