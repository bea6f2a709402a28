"""`xilbench router`: a Zenoh router between sites that cannot reach each other directly
(``link.router``; ``python -m link.router`` takes the same options)."""

from __future__ import annotations

import argparse

from link.router import add_router_arguments, run_router


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("router", help="a Zenoh router between sites")
    add_router_arguments(p)
    p.set_defaults(func=run_router)
