"""`xilbench bench-emulator`: the software MiniHiL on a python-can bus until SIGINT/SIGTERM.

The options and the loop live in ``hw.service`` (``python -m hw.service`` is the same program,
which is how ``hw.launch`` starts the embedded bench without importing the console).
"""

from __future__ import annotations

import argparse

from hw import service


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "bench-emulator",
        help="the software MiniHiL drivetrain bench on a python-can interface",
        description="Run the software MiniHiL (two motors on one shaft, Table 7 of the paper) on "
        "a python-can bus until SIGINT/SIGTERM. Across processes use the bench bridge "
        "(python -m hw.unix_bridge --socket PATH, this user only): --interface unix --channel "
        "PATH; or a site's python-can-remote server: --interface remote --channel "
        "ws://HOST:PORT/. On the wall clock by default; "
        "--lockstep for virtual time (one exchange of physics per command frame).",
    )
    service.add_arguments(p)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    return service.run_from_args(args)
