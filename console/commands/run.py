"""`xilbench run CONFIG`: one headless run; the last stdout line is the run folder."""

from __future__ import annotations

import argparse

from sim.errors import XilbenchError


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("run", help="run one test configuration headless")
    p.add_argument("config")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    raise XilbenchError("'xilbench run' is being built")
