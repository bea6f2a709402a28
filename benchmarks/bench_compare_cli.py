"""Benchmark: the whole ``xilbench compare`` command, 4 runs × 30,001 samples × 4 signals.

Goal: ≤ 1.5 s wall. Timed, interleaved, medians of ``--repeat``: this tree's command
(which saves the comparison as its own artefact, ``comparisons/…/comparison.rrd`` with one
recording per compared run, merged and verified, beside ``.json`` and ``.md``), the same with
``--no-rrd`` (nothing saved), the command of revision ``--against`` (exported with
``git archive``), and as the floor a bare interpreter importing what the command cannot do
without: numpy, scipy.special (the distributions), pyarrow.parquet and rerun. Beside each wall
time the child's CPU time (user + system, the ``rerun`` subprocesses included): on the shared
2-core machine other jobs stretch the wall time, the CPU time is closer to what an idle core
would take.
Run: ``uv run python benchmarks/bench_compare_cli.py [--repeat 3] --against REV``.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from analysis.synthetic import write_synthetic_run

ROOT = Path(__file__).resolve().parent.parent
N = 30_001
RUNS = [("A1", 0.0, 0.0), ("A2", 0.4, 0.5), ("A3", 0.35, 1.0), ("A4", 0.52, 1.5)]


def export(rev: str, into: Path) -> Path:
    into.mkdir()
    archive = subprocess.run(["git", "archive", rev], cwd=ROOT, capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive.stdout, check=True)
    return into


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument(
        "--against", required=True, metavar="REV", help="the revision to time beside this tree"
    )
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        runs = tmp / "runs"
        paths = [
            write_synthetic_run(runs, f"r{i}-{c}", c, n=N, delay_s=d, noise=z, seed=i, rtt_s=2 * d)
            for i, (c, d, z) in enumerate(RUNS)
        ]
        compare = [sys.executable, "-m", "console.cli", "compare", "r1", "r2", "r3",
                   "--baseline", "r0", "--runs-dir", str(runs)]  # fmt: skip
        variants = {
            "this tree": (ROOT, compare),
            "this tree --no-rrd": (ROOT, [*compare, "--no-rrd"]),
            args.against: (export(args.against, tmp / "against"), compare),
            "floor: import numpy, scipy.special, pyarrow.parquet, rerun": (
                ROOT,
                [sys.executable, "-c", "import numpy, scipy.special, pyarrow.parquet, rerun"],
            ),
        }
        walls: dict[str, list[float]] = {k: [] for k in variants}
        cpus: dict[str, list[float]] = {k: [] for k in variants}
        for i in range(args.repeat + 1):  # the first round warms caches and is not counted
            order = list(variants.items())
            for name, (tree, cmd) in order if i % 2 else order[::-1]:
                for p in paths[1:]:
                    (p / "recording.rrd").unlink(missing_ok=True)
                r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                t0 = time.perf_counter()
                subprocess.run(cmd, cwd=tree, capture_output=True, check=True)
                wall = time.perf_counter() - t0
                r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                if i:
                    walls[name].append(wall)
                    cpus[name].append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
    print(f"xilbench compare, 4 runs x {N:,} samples x 4 signals, medians of {args.repeat}:")
    here = statistics.median(walls["this tree"])
    for name, w in walls.items():
        runs_txt = " ".join(f"{x:.2f}" for x in w)
        cpu = statistics.median(cpus[name])
        print(f"  {name:<46} {statistics.median(w):5.2f} s wall, {cpu:5.2f} s CPU  ({runs_txt})")
    there = statistics.median(walls[args.against])
    cpu_here = statistics.median(cpus["this tree"])
    print(f"  goal <= 1.5 s: wall {'met' if here <= 1.5 else 'MISSED'}, "
          f"CPU {'met' if cpu_here <= 1.5 else 'MISSED'}; "
          f"ratio {args.against} / this tree {there / here:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
