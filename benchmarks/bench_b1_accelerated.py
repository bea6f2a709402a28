"""B1–B3 in virtual time: real-time factors of the software bench in lock step.

Runs, ``--repeat`` times each (median reported), in this order and on the same machine:

* ``A2`` accelerated — the baseline: the model drivetrain over two nodes, 0.4 s roundtrip;
* ``B1`` accelerated — both modules in one process, the software bench in lock step over a
  python-can ``virtual`` channel (one command frame and its status frames per exchange);
* ``B2`` accelerated — the bench in Module II's node over two nodes, 0.4 s roundtrip.

Prints each run's real-time factor (simulated s / wall s), the medians, B1/A2 and B2/A2, and
whether B1 reaches its goal (≥ 20× real time). Wall time on a shared machine
depends on what else runs, so each run also gets its CPU factor: simulated s per CPU s of
this process and its node processes (what the run would reach with a core of its own).
``--realtime S`` adds a real-time B1 of S seconds (the bench on the wall clock, factor ≈ 1).

    uv run python benchmarks/bench_b1_accelerated.py [--duration 120] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import tempfile
from pathlib import Path

from link.plan.request import Mode
from link.run import RunRequest, execute_run

GOAL_B1 = 20.0


def _cpu_s() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)  # the nodes, once reaped
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def rtf(config: str, seconds: float, mode: Mode, runs: Path, seed: int) -> tuple[float, float]:
    """(real-time factor, CPU factor) of one run."""
    cpu0 = _cpu_s()
    folder = execute_run(
        RunRequest(config=config, duration_s=seconds, mode=mode, runs_dir=runs, seed=seed)
    )
    cpu = _cpu_s() - cpu0
    meta = json.loads((folder / "run.json").read_text())
    if meta["status"] != "complete":
        raise SystemExit(f"{config}: {meta['status']}: {meta.get('reason')}")
    return float(meta["realtime_factor"]), float(meta["simulated_s"]) / cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=120.0, help="simulated s per run")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--realtime", type=float, default=0.0, help="also a real-time B1 of S s")
    args = ap.parse_args()
    medians: dict[str, float] = {}
    cpu: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        runs = Path(tmp)
        for config in ("A2", "B1", "B2"):
            pairs = [rtf(config, args.duration, "accelerated", runs, k) for k in range(args.repeat)]
            factors = [p[0] for p in pairs]
            medians[config] = statistics.median(factors)
            cpu[config] = statistics.median(p[1] for p in pairs)
            shown = ", ".join(f"{f:.1f}" for f in factors)
            print(f"{config} accelerated, {args.duration:g} s of WLTC 3b: {shown} x real time "
                  f"(median {medians[config]:.1f}x; per CPU s {cpu[config]:.1f}x)")  # fmt: skip
        if args.realtime > 0:
            print(f"B1 real time, {args.realtime:g} s: "
                  f"{rtf('B1', args.realtime, 'realtime', runs, 0)[0]:.2f}x real time")  # fmt: skip
    print(f"B1/A2 {medians['B1'] / medians['A2']:.2f}, B2/A2 {medians['B2'] / medians['A2']:.2f}")
    print(f"CPU factors: B1/A2 {cpu['B1'] / cpu['A2']:.2f}, B2/A2 {cpu['B2'] / cpu['A2']:.2f}")
    verdict = "met" if medians["B1"] >= GOAL_B1 else "NOT met"
    print(
        f"goal B1 accelerated >= {GOAL_B1:g}x real time: {verdict} ({medians['B1']:.1f}x wall, "
        f"{cpu['B1']:.1f}x per CPU second; load average now {os.getloadavg()[0]:.1f})"
    )


if __name__ == "__main__":
    main()
