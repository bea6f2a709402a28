"""Where the time of `xilbench run A1` goes: start-up, imports, numba cache, loop, files.

Each repetition starts a fresh interpreter that runs the same path as the command
(``console.cli.main(["run", "A1", ...])``) with timers wrapped around its phases, plus one
plain run of the command for the whole wall time (the baseline the shares refer to, measured
in the same run). Prints medians over ``--repeat`` runs, in seconds and as a share of the
instrumented run's wall time.

Bytecode: with ``PYTHONDONTWRITEBYTECODE=1`` and no ``.pyc`` files every start compiles
the source of ~1,500 modules again. ``--bytecode cold`` measures that case (a fresh, empty
pycache prefix per run), ``warm`` with compiled bytecode present (a prefix filled once),
``as-is`` leaves the environment alone.

    uv run python benchmarks/bench_a1_breakdown.py [--repeat 3] [--bytecode as-is|cold|warm]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHILD = r"""
import json, sys, time
T = {"child_start": time.time()}
t = time.perf_counter
marks = []
def mark(name):
    marks.append((name, t()))
mark("start")
import console.cli
mark("import console.cli")
try:
    console.cli.build_parser("run")  # what `xilbench run` builds
except TypeError:  # a revision whose parser always registers every subcommand
    console.cli.build_parser()
mark("build the CLI parser (subcommand modules)")
import numpy
mark("import numpy")
import numba
mark("import numba")
import pandas, pyarrow.parquet
mark("import pandas, pyarrow")
import rerun, rerun.blueprint
mark("import rerun")
import console.rerun.recorder, link.run, link.runs.direct, link.runs.direct_run, link.runs.finish
mark("import xilbench's run modules")
from sim.cycles import load_cycle
from sim.presets import load_preset
link.runs.direct.run_direct(load_preset("default"), load_cycle("wltc-class3b"), 0.02, batch=10,
                       on_batch=lambda *a: True)
mark("numba: load compiled models from cache")

acc = {}
def add(key, dt):
    acc[key] = acc.get(key, 0.0) + dt

def timed(key, fn):
    def wrapper(*a, **k):
        t0 = t()
        try:
            return fn(*a, **k)
        finally:
            add(key, t() - t0)
    return wrapper

stamps = {}
orig_run_direct = link.runs.direct_run.run_direct
def run_direct(*a, on_batch, **k):
    stamps["loop_start"] = t()
    out = orig_run_direct(*a, on_batch=timed("loop: per-batch callbacks", on_batch), **k)
    stamps["loop_end"] = t()
    return out
link.runs.direct_run.run_direct = run_direct
link.runs.finish.trace_check = timed("WLTP trace check", link.runs.finish.trace_check)
R = console.rerun.recorder.RerunRecorder
R.on_samples = timed("recording: send samples", R.on_samples)
R.on_start = timed("recording: open", R.on_start)
R.on_finish = timed("recording: flush and close", R.on_finish)
import store.writer as W
orig_table = W.RunWriter.write_table
def write_table(self, name, frame):
    stamps.setdefault("first_table", t())
    t0 = t()
    try:
        return orig_table(self, name, frame)
    finally:
        add(f"write {name}.parquet", t() - t0)
W.RunWriter.write_table = write_table
W.RunWriter.write_meta = timed("write run.json", W.RunWriter.write_meta)
W.RunWriter.commit = timed("commit the folder", W.RunWriter.commit)

t_main = t()
rc = console.cli.main(sys.argv[1:])
t_end = t()
loop = stamps["loop_end"] - stamps["loop_start"]
cb = acc.pop("loop: per-batch callbacks", 0.0)
rec_samples = acc.pop("recording: send samples", 0.0)
phases = [(name, b - a) for (_, a), (name, b) in zip(marks, marks[1:])]
phases.append(("setup (config, preset, cycle, run.json)",
               stamps["loop_start"] - t_main - acc.get("recording: open", 0.0)))
phases.append(("model loop (Python + compiled models)", loop - cb))
phases.append(("recording: send samples (in the loop)", rec_samples))
phases.append(("live check, batch copies, progress", cb - rec_samples))
tables = stamps["first_table"] - stamps["loop_end"] - acc.get("WLTP trace check", 0.0)
phases.append(("DataFrames, link summary", tables))
covered = sum(v for _, v in phases)
for key, v in acc.items():
    phases.append((key, v))
    covered += v
phases.append(("rest of the command", (t_end - marks[0][1]) - covered))
T["phases"] = phases
T["child_end"] = time.time()
T["loop_s"] = loop - cb
print("BREAKDOWN " + json.dumps(T), file=sys.stderr)
sys.exit(rc)
"""


def env_for(mode: str, prefix: Path) -> dict[str, str]:
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    if mode == "cold":
        env["PYTHONDONTWRITEBYTECODE"] = "1"
        env["PYTHONPYCACHEPREFIX"] = str(prefix)  # empty: nothing to read
    elif mode == "warm":
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(prefix)  # filled by a first run
    return env


def plain(runs: Path, env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "console.cli", "run", "A1", "--quiet", "--runs-dir", str(runs)],
        check=True, capture_output=True, env=env, cwd=ROOT,
    )  # fmt: skip
    return time.perf_counter() - t0


def instrumented(runs: Path, env: dict[str, str]) -> tuple[float, dict]:
    t0 = time.time()
    out = subprocess.run(
        [sys.executable, "-c", CHILD, "run", "A1", "--quiet", "--runs-dir", str(runs)],
        check=True, capture_output=True, text=True, env=env, cwd=ROOT,
    )  # fmt: skip
    t1 = time.time()
    line = next(x for x in out.stderr.splitlines() if x.startswith("BREAKDOWN "))
    data = json.loads(line.removeprefix("BREAKDOWN "))
    phases = [("interpreter start (python, site)", data["child_start"] - t0), *data["phases"]]
    phases.append(("interpreter exit", t1 - data["child_end"]))
    return t1 - t0, {"phases": phases, "loop_s": data["loop_s"]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--bytecode", choices=("as-is", "cold", "warm"), default="as-is")
    args = ap.parse_args()
    walls, plains, runs_phases, loops = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        runs = Path(tmp) / "runs"
        warm_prefix = Path(tmp) / "pyc"
        if args.bytecode == "warm":
            plain(runs, env_for("warm", warm_prefix))  # fills the prefix
        for i in range(args.repeat):
            prefix = Path(tmp) / f"cold{i}" if args.bytecode == "cold" else warm_prefix
            plains.append(plain(runs, env_for(args.bytecode, prefix)))
            prefix = Path(tmp) / f"cold{i}b" if args.bytecode == "cold" else warm_prefix
            wall, d = instrumented(runs, env_for(args.bytecode, prefix))
            walls.append(wall)
            runs_phases.append(d["phases"])
            loops.append(d["loop_s"])
    names = [n for n, _ in runs_phases[0]]
    med = {n: statistics.median(dict(p)[n] for p in runs_phases) for n in names}
    wall = statistics.median(walls)
    print(f"`xilbench run A1`, WLTC class 3b (1800 s), bytecode {args.bytecode}, "
          f"medians of {args.repeat}")  # fmt: skip
    print(f"  plain command      : {statistics.median(plains):6.2f} s  "
          f"({1800 / statistics.median(plains):6.1f}x real time)  runs: "
          + " ".join(f"{w:.2f}" for w in plains))  # fmt: skip
    print(f"  instrumented       : {wall:6.2f} s  ({1800 / wall:6.1f}x real time)")
    print(f"  model loop alone   : {statistics.median(loops):6.2f} s  "
          f"({1800 / statistics.median(loops):6.1f}x real time)")  # fmt: skip
    print(f"  {'phase':<58} {'s':>7} {'share':>7}")
    for n in names:
        print(f"  {n:<58} {med[n]:7.3f} {med[n] / wall:7.1%}")
    print(f"  {'sum of medians':<58} {sum(med.values()):7.3f}")


if __name__ == "__main__":
    main()
