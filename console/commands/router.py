"""`xilbench router`: a Zenoh router (a session in router mode) for sites that cannot reach
each other directly; nodes and controllers ``--connect`` to it. Runs until interrupted."""

from __future__ import annotations

import argparse
import signal
import threading

from link.node_args import add_session_options, session_options


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("router", help="a Zenoh router between sites")
    add_session_options(p)
    p.add_argument("--seconds", type=float, default=None, help="stop after S seconds")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from link.session import open_session
    from sim.errors import ConfigError

    if not args.listen:
        raise ConfigError("router: give at least one --listen endpoint")
    done = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: done.set())
    session = open_session(session_options(args, mode="router"))
    try:
        print(f"router {session.zid()} listening on {', '.join(args.listen)}", flush=True)
        done.wait(args.seconds)
    finally:
        session.close()
    return 0
