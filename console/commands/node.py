"""`xilbench node {I,II}`: run one module as a node at a site (the remote site's command).

The node waits for a run controller (``xilbench run`` at the other site, connected to this
node's ``--listen`` endpoint or reachable through ``--connect``), runs the run it is given and
exits (``--runs N`` for several). Exit status 0: complete; 3: the run was aborted.
"""

from __future__ import annotations

import argparse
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
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from link.node import Node
    from link.wire import Role
    from sim.errors import ConfigError

    if not args.listen and not args.connect:
        raise ConfigError("node: give --listen and/or --connect endpoints")
    node = Node(Role[args.role], session_options(args))
    return node.serve(hello_timeout_s=args.wait, runs=args.runs)
