"""`xilbench configs`: the test configurations of Table 8 and whether they can run here."""

from __future__ import annotations

import argparse
from pathlib import Path

from link.plan.configs import load_configurations
from link.plan.runnable import default_mode, runnable_reason


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("configs", help="list the test configurations (Table 8 of the paper)")
    p.add_argument("--file", type=Path, help="a TOML file with more configurations")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    configs = load_configurations(args.file)
    head: tuple[str, ...] = ("config", "location", "roundtrip delay", "operating environment",
                             "runs here")  # fmt: skip
    rows: list[tuple[str, ...]] = []
    for cfg in configs.values():
        reason = runnable_reason(cfg)
        rows.append(
            (
                cfg.name,
                cfg.location,
                cfg.delay,
                cfg.environment,
                reason
                if reason is not None
                else "yes (real time; accelerated: software bench)"
                if default_mode(cfg) == "realtime"
                else "yes",
            )
        )
    if any(cfg.fmus for cfg in configs.values()):  # a user's file names FMUs: show them
        head = (*head, "FMUs")
        rows = [
            (*row, " ".join(f"{role}={Path(path).name}" for role, path in cfg.fmus) or "-")
            for row, cfg in zip(rows, configs.values(), strict=True)
        ]
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    for row in [head, *rows]:
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip())
    return 0
