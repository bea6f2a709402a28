"""Options `run`, `study` and `sweep` share: what to run (cycle, duration, preset, seed), the
delay compensation, and ``--option KEY=VALUE`` pairs."""

from __future__ import annotations

import argparse

from sim.errors import ConfigError

COMPENSATION_HELP = (
    "delay compensation at the coupling point: none, hold, predictor[:WINDOW_S], model"
)


def add_run_options(p: argparse.ArgumentParser, compensation_help: str = COMPENSATION_HELP) -> None:
    p.add_argument("--cycle", default="wltc-class3b")
    p.add_argument("--duration", type=float, metavar="S", help="simulated seconds per run")
    p.add_argument("--preset", default="default")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--compensation", default="none", metavar="KIND", help=compensation_help)


def parse_options(pairs: list[str]) -> dict[str, str]:
    """``--option KEY=VALUE`` pairs as a dict; a pair without ``=`` is one line naming it."""
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ConfigError(f"--option {pair!r}: expected KEY=VALUE")
        out[key.strip()] = value.strip()
    return out


TRANSPORT_HELP = (
    "accelerated runs with both modules here: in-process (default: one process, virtual time) "
    "or nodes (two node processes over Zenoh, as real time and remote nodes run)"
)


def add_transport_option(p: argparse.ArgumentParser) -> None:
    # Not argparse choices: the value is checked where the run is planned, one line, status 2.
    p.add_argument("--transport", metavar="KIND", help=TRANSPORT_HELP)


def with_transport(options: dict[str, str], transport: str | None) -> dict[str, str]:
    """``--transport KIND`` as the run's ``transport`` option (``link.plan.options``)."""
    return options if transport is None else {**options, "transport": transport}
