"""`xilbench node {I,II}`: run one module as a node at a site (the remote site's command).

The node waits for a run controller (``xilbench run`` at the other site, connected to this
node's ``--listen`` endpoint or reachable through ``--connect``), runs the run it is given and
exits (``--runs N`` for several). Exit status 0: complete; 3: the run was aborted. The node
itself is ``link.node.process`` (``python -m link.node`` takes the same options).
"""

from __future__ import annotations

import argparse

from link.node.args import add_node_arguments


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("node", help="run Module I or II as a node at a site")
    add_node_arguments(p)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from link.node.process import run_node  # zenoh loads only when a node runs

    return run_node(args)
