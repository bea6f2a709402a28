"""Where the time of `xilbench run A2` goes, as far as the controlling process sees it.

Each repetition starts a fresh interpreter that runs the command's own path
(``console.cli.main(["run", "A2", ...])``) with timers around the controller's phases: start-up
and imports, starting the two node processes until they show up, the handshake (HELLO until
both nodes are READY: each builds its module and loads the compiled models), the exchange
loop (START until both are DONE and all rows are in), stopping the nodes, merging the tables,
writing the files. The nodes' own loop time and how long each waited for the other come from
run.json (``sites``). Medians over ``--repeat`` runs, in seconds and as a share of the wall
time of the whole command measured from outside.

    uv run python benchmarks/bench_a2_breakdown.py [--repeat 3] [--duration S]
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
T0 = time.time()
t = time.perf_counter
start = t()
import console.cli, console.rerun.recorder, link.run, link.runs.networked_run,
link.controller.controller, link.runs.finish
import link.controller.local_nodes
import store.writer as W
imported = t()
acc = {}
def timed(key, fn):
    def wrapper(*a, **k):
        t0 = t()
        try:
            return fn(*a, **k)
        finally:
            acc[key] = acc.get(key, 0.0) + t() - t0
    return wrapper
C = link.controller.controller.Controller
stamps = {}
orig_run = C.run
def run(self):
    stamps["ctl_start"] = t()
    try:
        return orig_run(self)
    finally:
        stamps["ctl_end"] = t()
C.run = run
C._start_nodes = timed("start the node processes until both are present", C._start_nodes)
C._handshake = timed("handshake: HELLO until both READY (modules built)", C._handshake)
C._follow = timed("exchange loop: START until both DONE, all rows in", C._follow)
N = link.controller.local_nodes.LocalNodes
N.reap = timed("stop the nodes, wait for them to exit", N.reap)
orig_open = link.controller.controller.open_session
link.controller.controller.open_session = timed("open the controller's session", orig_open)
R = console.rerun.recorder.RerunRecorder
R.on_samples = timed("recording: send samples (Zenoh callback thread)", R.on_samples)
R.on_finish = timed("recording: flush and close", R.on_finish)
link.runs.finish.trace_check = timed("WLTP trace check", link.runs.finish.trace_check)
orig_table = W.RunWriter.write_table
def write_table(self, name, frame):
    t0 = t()
    try:
        return orig_table(self, name, frame)
    finally:
        acc[f"write {name}.parquet"] = t() - t0
W.RunWriter.write_table = write_table
rc = console.cli.main(sys.argv[1:])
end = t()
print("BREAKDOWN " + json.dumps({
    "T0": T0, "imports": imported - start, "acc": acc, "T1": time.time(),
    "before": stamps["ctl_start"] - imported, "controller": stamps["ctl_end"] - stamps["ctl_start"],
    "after": end - stamps["ctl_end"]}), file=sys.stderr)
sys.exit(rc)
"""


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=None, help="simulated s (default: all)")
    args = ap.parse_args()
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    extra = ["--duration", str(args.duration)] if args.duration else []
    rows: list[dict[str, float]] = []
    walls: list[float] = []
    sim_s = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):
            t0 = time.time()
            out = subprocess.run(
                [sys.executable, "-c", CHILD, "run", "A2", "--quiet", "--runs-dir", tmp, *extra],
                check=True, capture_output=True, text=True, env=env, cwd=ROOT,
            )  # fmt: skip
            t1 = time.time()
            walls.append(t1 - t0)
            d = json.loads(
                next(x for x in out.stderr.splitlines() if x.startswith("BREAKDOWN "))[10:]
            )
            meta = json.loads((Path(out.stdout.strip().splitlines()[-1]) / "run.json").read_text())
            sim_s = float(meta["simulated_s"])
            acc = d["acc"]
            sites = {s["module"]: s for s in meta["sites"]}
            row = {
                "interpreter start": d["T0"] - t0,
                "imports (cli, recording, link)": d["imports"],
                "before the controller (config, preset, cycle, run.json)": d["before"],
            }
            inside = [k for k in acc if not k.startswith(("recording:", "WLTP", "write"))]
            for k in inside:
                row[k] = acc[k]
            row["controller: merge both nodes' tables"] = d["controller"] - sum(
                acc[k] for k in inside
            )
            after = [k for k in acc if k.startswith(("recording: f", "WLTP", "write"))]
            for k in after:
                row[k] = acc[k]
            row["rest after the controller (link table, run.json, commit)"] = d["after"] - sum(
                acc[k] for k in after
            )
            row["recording: send samples (Zenoh callback thread)"] = acc.get(
                "recording: send samples (Zenoh callback thread)", 0.0
            )
            row["interpreter exit"] = t1 - d["T1"]
            for m in ("I", "II"):
                row[f"  node {m}: exchange loop (its own clock)"] = float(sites[m]["wall_s"])
                row[f"  node {m}: of which waiting for node {'II' if m == 'I' else 'I'}"] = float(
                    sites[m]["wait_s"]
                )
            rows.append(row)
    wall = statistics.median(walls)
    print(f"`xilbench run A2`, {sim_s:g} s simulated, medians of {args.repeat}")
    print(f"  whole command: {wall:6.2f} s ({sim_s / wall:6.1f}x real time); runs "
          + " ".join(f"{w:.2f}" for w in walls))  # fmt: skip
    print(f"  {'phase (controlling process)':<62} {'s':>7} {'share':>7}")
    for k in rows[0]:
        v = statistics.median(r[k] for r in rows)
        share = "" if k.startswith("  ") or k.startswith("recording: send") else f"{v / wall:7.1%}"
        print(f"  {k:<62} {v:7.3f} {share:>7}")
    print("  (indented: inside the loop, from run.json; the recording sends run in a Zenoh")
    print("   callback thread of the controller, during the loop)")


if __name__ == "__main__":
    main()
