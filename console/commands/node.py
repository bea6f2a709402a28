"""`xilbench node {I,II}`: run one module as a node at a site (the remote site's command).

The node waits for a run controller (``xilbench run`` at the other site, connected to this
node's ``--listen`` endpoint or reachable through ``--connect``), runs the run it is given and
exits (``--runs N`` for several). Exit status 0: complete; 3: the run was aborted.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from link.session import SessionMode, SessionOptions


def add_session_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to listen on, e.g. tcp/127.0.0.1:7447 or tls/host:7448",
    )
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to connect to (a peer node, a controller or a router)",
    )
    p.add_argument(
        "--mode",
        choices=("peer", "client"),
        default="peer",
        help="Zenoh session mode (client: everything through a router)",
    )
    p.add_argument("--tls-root-ca", type=Path, help="CA certificate (PEM) to trust")
    p.add_argument("--tls-cert", type=Path, help="this side's certificate (PEM), to listen")
    p.add_argument("--tls-key", type=Path, help="this side's private key (PEM)")
    p.add_argument("--tls-mutual", action="store_true", help="mutual TLS (client certificates)")
    p.add_argument(
        "--lease-ms",
        type=int,
        default=1000,
        help="Zenoh lease [ms]: a silent peer is lost after this (default 1000)",
    )


def session_options(args: argparse.Namespace, mode: SessionMode | None = None) -> SessionOptions:
    from link.session import SessionOptions, TlsOptions, check_endpoint

    tls = None
    if args.tls_root_ca or args.tls_cert or args.tls_key:
        tls = TlsOptions(
            root_ca=args.tls_root_ca,
            certificate=args.tls_cert,
            private_key=args.tls_key,
            mutual=args.tls_mutual,
        )
    chosen: SessionMode = "client" if args.mode == "client" else "peer"
    return SessionOptions(
        mode=mode or chosen,
        listen=tuple(check_endpoint(e) for e in args.listen),
        connect=tuple(check_endpoint(e) for e in args.connect),
        lease_ms=args.lease_ms,
        tls=tls,
    )


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("node", help="run Module I or II as a node at a site")
    p.add_argument("role", choices=("I", "II"), help="which module this node runs")
    add_session_options(p)
    p.add_argument(
        "--wait",
        type=float,
        default=600.0,
        metavar="S",
        help="give up if no run controller comes within S seconds (default 600)",
    )
    p.add_argument("--runs", type=int, default=1, help="runs to serve before exiting")
    add_can_options(p, "Module II's MiniHiL bench at this site (B1-B3)")
    p.add_argument("--can-log", type=Path, help="write the bench's CAN traffic here (.blf/.asc)")
    p.set_defaults(func=main)


def add_can_options(p: argparse.ArgumentParser, what: str) -> None:
    """``--can-interface/--can-channel/--can-bitrate``: where the bench is (none: embedded)."""
    g = p.add_argument_group(
        "bench", f"{what}; without these the embedded software bench is started"
    )
    g.add_argument("--can-interface", help="python-can interface, e.g. socketcan, pcan, remote")
    g.add_argument("--can-channel", help="CAN channel, e.g. can0, PCAN_USBBUS1, ws://host:port/")
    g.add_argument("--can-bitrate", type=int, help="CAN bitrate [bit/s] (default 500000)")


def main(args: argparse.Namespace) -> int:
    from link.node import Node
    from link.wire import Role
    from sim.errors import ConfigError

    if not args.listen and not args.connect:
        raise ConfigError("node: give --listen and/or --connect endpoints")
    bench = None
    if args.can_interface or args.can_channel or args.can_bitrate or args.can_log:
        from hw.bus import spec_from_options
        from link.bench import BenchOptions

        if args.role != "II":
            raise ConfigError("node I: the --can-* options belong to node II (the bench)")
        spec_from_options(
            args.can_interface, args.can_channel, args.can_bitrate, where="xilbench node II"
        )
        bench = BenchOptions(args.can_interface, args.can_channel, args.can_bitrate, args.can_log)
    node = Node(Role[args.role], session_options(args), bench=bench)
    return node.serve(hello_timeout_s=args.wait, runs=args.runs)


def run_alone(name: str, module_main: Callable[[argparse.Namespace], int]) -> None:
    """``python -m console.commands.<name> ...``: one command without importing the rest of the
    console (pandas, rerun) — quick to start; the run controller starts its nodes this way."""
    import sys

    from sim.errors import XilbenchError

    parser = argparse.ArgumentParser(prog="xilbench")
    sys.modules[f"console.commands.{name}"].register(parser.add_subparsers(dest="command"))
    ns = parser.parse_args([name, *sys.argv[1:]])
    try:
        sys.exit(module_main(ns))
    except XilbenchError as err:
        print(f"xilbench: error: {err}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        sys.exit(130)


if __name__ == "__main__":
    import sys

    sys.modules["console.commands.node"] = sys.modules["__main__"]
    run_alone("node", main)
