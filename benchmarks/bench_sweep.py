"""Benchmark: a 21-point sweep (`xilbench sweep A2 --rtt 0:2:0.1`) on this machine's cores.

Goals (whole WLTC class 3b, 2 cores, the default LocalCluster): 21 points ≤ 60 s; with
``--compensation none,predictor`` (41 runs) ≤ 2 min. Each run goes in its worker's process
(virtual time on the emulated link, no node processes). Baseline measured in the same run: one
run of the same configuration alone (`xilbench run A2`, same duration), so the printed ratio —
sweep wall time / (runs × one run's wall time) — is the share of the serial time the parallel
sweep needs (below 1: the workers overlap and a run in a worker skips the command's start-up).
Where the rest goes: ``--startup`` also times a 1-point sweep (the cluster's start, its
workers' imports and their first run). Medians of ``--repeat`` interleaved measurements.

    uv run python benchmarks/bench_sweep.py [--duration 300] [--repeat 3] [--full]
        [--compensation none,predictor] [--startup]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def timed(cmd: list[str]) -> float:
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    t0 = time.perf_counter()
    subprocess.run(
        cmd, check=True, env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--duration", type=float, default=300.0)
    p.add_argument("--full", action="store_true", help="the whole cycle (ignores --duration)")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--compensation", default="none")
    p.add_argument("--startup", action="store_true", help="also a 1-point sweep")
    args = p.parse_args(argv)
    comp = ["--compensation", args.compensation]
    n_comp = len(args.compensation.split(","))
    n_runs = 1 + 20 * n_comp
    dur = [] if args.full else ["--duration", str(args.duration)]
    cli = [sys.executable, "-m", "console.cli"]
    sweeps, singles, smalls = [], [], []
    with tempfile.TemporaryDirectory(prefix="xil-sweep-") as tmp:
        for i in range(args.repeat):
            out = Path(tmp) / f"s{i}"
            sweep = [*cli, "sweep", "A2", *comp, *dur]
            sweeps.append(timed([*sweep, "--rtt", "0:2:0.1", "--out", str(out)]))
            if args.startup:
                smalls.append(timed([*sweep, "--rtt", "0.4:0.4:0.1", "--out", str(out / "s")]))
            singles.append(timed([*cli, "run", "A2", "--runs-dir", str(out / "one"), *dur]))
    sweep, single = statistics.median(sweeps), statistics.median(singles)
    what = "whole cycle" if args.full else f"{args.duration:g} s"
    print(
        f"sweep A2 --rtt 0:2:0.1 --compensation {args.compensation} ({what}, {n_runs} runs): "
        f"median {sweep:.1f} s (runs: {', '.join(f'{t:.1f}' for t in sweeps)}); "
        f"load {os.getloadavg()[0]:.1f}"
    )
    print(f"one A2 run alone: median {single:.1f} s")
    print(f"sweep / ({n_runs} × one run): {sweep / (n_runs * single):.2f}")
    if smalls:
        small = statistics.median(smalls)
        print(
            f"1-point sweep (cluster start-up, imports, {1 + n_comp} runs): median {small:.1f} s; "
            f"per further run {(sweep - small) / (n_runs - 1 - n_comp):.2f} s"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
