"""Accelerated A2–A4 in one process (virtual time on the emulated link), whole commands.

Goals: `xilbench run A2|A3|A4` (whole WLTC 3b, whole command: start-up, the run, Parquet,
`recording.rrd`) ≥ 800× real time; A1 stays ≥ 1000×. Baselines measured in the same run,
interleaved: `xilbench run A1` (the same models in one process, no link) and, with
``--nodes-duration``, A2 over the two node processes (`--transport nodes`) on a shorter
stretch. Each figure is the median of ``--repeat`` runs; the child's CPU seconds are printed
beside the wall time (on a shared machine the CPU time is the steadier of the two).

Where the time goes: each run's run.json gives the run's own wall time (the coupled loop,
journal and tables in memory), the rest of the command is start-up and writing; with
``--breakdown`` the in-process loop of A2 is timed alone, per part.

    uv run python benchmarks/bench_virtual_time.py [--repeat 3] [--duration S]
        [--nodes-duration 120] [--breakdown]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).parent))
from machine import Steal  # noqa: E402


def command(config: str, runs: Path, extra: list[str]) -> tuple[float, float, dict]:
    """One `xilbench run` in a child process: (wall s, CPU s, run.json)."""
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    cmd = [sys.executable, "-m", "console.cli", "run", config, "--runs-dir", str(runs)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [*cmd, "--quiet", *extra], env=env, cwd=ROOT, capture_output=True, text=True, check=True
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    path = Path(proc.stdout.strip().splitlines()[-1])
    return wall, cpu, json.loads((path / "run.json").read_text())


def breakdown(duration: float | None) -> None:
    """A2's run in this process, its parts timed (after a warm-up that loads the kernels)."""
    import cProfile
    import pstats

    from link.run import RunRequest, execute_run

    with tempfile.TemporaryDirectory(prefix="xil-vt-") as tmp:
        execute_run(RunRequest(config="A2", duration_s=5.0, runs_dir=Path(tmp)))
        prof = cProfile.Profile()
        prof.enable()
        execute_run(RunRequest(config="A2", duration_s=duration, runs_dir=Path(tmp)))
        prof.disable()
    stats = pstats.Stats(prof)
    parts = {
        "coupled loop (compiled calls)": "scheduled_exchanges",
        "schedules, sides, steppers": "_sides",
        "journal and live batches": "step",
        "tables (signals, link) in memory": "_outcome",
        "Parquet and run.json": "finish_run",
    }
    table = {f[2]: v[3] for f, v in stats.stats.items()}  # type: ignore[attr-defined]
    total = sum(v[2] for v in stats.stats.values())  # type: ignore[attr-defined]
    print(f"A2 in process, execute_run parts (cumulative, of {total:.2f} s profiled):")
    for label, fn in parts.items():
        print(f"  {label:36s} {table.get(fn, 0.0):6.2f} s")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--duration", type=float, help="simulated s (default: the whole cycle)")
    p.add_argument("--nodes-duration", type=float, default=0.0, help="0: no two-node baseline")
    p.add_argument("--breakdown", action="store_true")
    args = p.parse_args(argv)
    dur = [] if args.duration is None else ["--duration", str(args.duration)]
    configs = ["A1", "A2", "A3", "A4"]
    got: dict[str, list[tuple[float, float, dict]]] = {c: [] for c in [*configs, "nodes"]}
    steal = Steal()
    with tempfile.TemporaryDirectory(prefix="xil-vt-") as tmp:
        runs = Path(tmp)
        command("A1", runs, ["--duration", "5"])  # the compiled kernels into numba's cache
        command("A2", runs, ["--duration", "5"])
        for _ in range(args.repeat):
            for c in configs:
                got[c].append(command(c, runs, dur))
            if args.nodes_duration:
                nodes = ["--duration", str(args.nodes_duration), "--transport", "nodes"]
                got["nodes"].append(command("A2", runs, nodes))
    print(f"steal {steal.share():.1%}, load {os.getloadavg()[0]:.1f}")
    for c in [*configs, "nodes"]:
        if not got[c]:
            continue
        sim = got[c][0][2]["simulated_s"]
        walls = [w for w, _, _ in got[c]]
        wall, cpu = statistics.median(walls), statistics.median(x for _, x, _ in got[c])
        loop = statistics.median(m["wall_time_s"] for _, _, m in got[c])
        name = "A2 --transport nodes" if c == "nodes" else c
        transport = got[c][0][2].get("transport", "direct")
        print(
            f"{name:22s} {sim:7.1f} s simulated: whole command {wall:6.2f} s = "
            f"{sim / wall:6.0f}x (runs {', '.join(f'{w:.2f}' for w in walls)}; "
            f"{sim / cpu:6.0f}x per CPU s); the run itself {loop:5.2f} s; "
            f"start-up and writing {wall - loop:5.2f} s [{transport}]"
        )
    a1 = statistics.median(w for w, _, _ in got["A1"])
    for c in configs[1:]:
        ratio = a1 / statistics.median(w for w, _, _ in got[c])
        print(f"{c} / A1 speed (whole command): {ratio:.2f}")
    if args.breakdown:
        breakdown(args.duration)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
