"""Benchmark: a 21-point sweep (`xilbench sweep A2 --rtt 0:2:0.1`) on this machine's cores.

Goal: the whole WLTC class 3b in ≤ 10 minutes on 2 cores. Baseline measured in the
same run: one run of the same configuration alone (`xilbench run A2`, same duration), so the
printed ratio — sweep wall time / (points × one run's wall time) — is the share of the serial
time the parallel sweep needs (below 1: the workers overlap; the runs are round-trip bound, so
two share a core well). Medians of ``--repeat`` interleaved measurements.

    uv run python benchmarks/bench_sweep.py [--duration 300] [--repeat 3] [--full]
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
    args = p.parse_args(argv)
    dur = [] if args.full else ["--duration", str(args.duration)]
    cli = [sys.executable, "-m", "console.cli"]
    sweeps, singles = [], []
    with tempfile.TemporaryDirectory(prefix="xil-sweep-") as tmp:
        for i in range(args.repeat):
            out = Path(tmp) / f"s{i}"
            sweeps.append(timed([*cli, "sweep", "A2", "--rtt", "0:2:0.1", "--out", str(out), *dur]))
            singles.append(timed([*cli, "run", "A2", "--runs-dir", str(out / "one"), *dur]))
    sweep, single = statistics.median(sweeps), statistics.median(singles)
    what = "whole cycle" if args.full else f"{args.duration:g} s"
    print(
        f"sweep A2 --rtt 0:2:0.1 ({what}, 21 points): median {sweep:.1f} s "
        f"(runs: {', '.join(f'{t:.1f}' for t in sweeps)})"
    )
    print(f"one A2 run alone: median {single:.1f} s")
    print(f"sweep / (21 × one run): {sweep / (21 * single):.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
