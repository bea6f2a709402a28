"""B1 in real time: Module II on the embedded software bench, against the same loop on the model.

Runs ``B1`` (two nodes, no delay, the MiniHiL bench over python-can-remote with the emulator in
its own process) and, as the baseline in the same run, ``N0``: the same two nodes with the
in-wheel motor model. Prints each node's loop health from ``health.parquet`` (late exchanges =
started > 1 ms after due, p99 / worst lateness, overruns), the roundtrip, and the bench's
health from ``run.json`` (frame rates vs nominal, period p99, missed / rejected frames,
late command cycles). Ratios are B1 vs N0. ``--load N`` keeps N other processes computing flat
out for the whole benchmark (both cores of this machine loaded by another job, as when a second
run shares it); ``--scheduling normal`` runs the loops without the real-time class. A witness
process in the real-time class above the loops wakes every millisecond for the whole benchmark
and reports every wake-up more than 10 ms late, with the machine's steal time (the hypervisor
running another guest): a stall it sees too stalled the whole machine, not the loop.
``--steal SHARE`` emulates that host (``machine.emulated_steal``): per CPU, a process above
everything else takes the share in random bursts (of mean ``--steal-burst`` ms), so the loops
can be measured under steal at will.

    uv run python benchmarks/bench_b1_realtime.py [--seconds 60] [--cycle wltc-class1]
        [--load 2] [--scheduling realtime|normal] [--steal 0.15 [--steal-burst 10]]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

from machine import Steal, emulated_steal

from link.run import RunRequest, execute_run
from sim.errors import RunAbortedError
from store import StoredRun, load_run

N0 = """
[N0]
location = "same"
delay = "0"
environment = "two nodes, no delay, model drivetrain"
coupling = "network"
link = "none"
drivetrain = "model"
criterion = "A1"
"""


@contextlib.contextmanager
def cpu_load(n: int) -> Iterator[None]:
    """``n`` processes computing flat out (ordinary priority) until the block ends."""
    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        yield
    finally:
        for p in burners:
            p.kill()
            p.wait()


WITNESS = """
import json, os, signal, sys, time
from host.realtime import claim
claim(priority=30)
stalls = []
signal.signal(signal.SIGTERM, lambda *_: (print(json.dumps(stalls), flush=True), os._exit(0)))
def steal():
    with open("/proc/stat") as f:
        return int(f.readline().split()[8]) / os.sysconf("SC_CLK_TCK")
t0, s0 = time.monotonic(), steal()
while True:
    a = time.monotonic()
    time.sleep(0.001)
    late = time.monotonic() - a - 0.001
    if late > 0.010:
        stalls.append([round(a - t0, 3), round(late * 1e3, 1), round(steal() - s0, 2)])
"""


@contextlib.contextmanager
def stall_witness(out: list[list[float]]) -> Iterator[None]:
    """Machine stalls seen by an independent real-time process: [t_s, late_ms, steal_s]."""
    proc = subprocess.Popen([sys.executable, "-c", WITNESS], stdout=subprocess.PIPE, text=True)
    try:
        yield
    finally:
        proc.terminate()
        text, _ = proc.communicate(timeout=10)
        out.extend(json.loads(text or "[]"))


def run(config: str, seconds: float, cycle: str, tmp: Path, scheduling: str) -> StoredRun:
    cfg = tmp / "configs.toml"
    cfg.write_text(N0)
    req = RunRequest(
        config=config,
        cycle=cycle,
        duration_s=seconds,
        mode="realtime",
        runs_dir=tmp / "runs",
        config_file=cfg,
        options={"scheduling": scheduling},
    )
    return load_run(execute_run(req))


def loop_figures(r: StoredRun) -> dict[str, dict[str, float]]:
    out = {}
    for node, h in r.health.groupby("node"):
        lat = h["lateness_s"]
        out[str(node)] = {
            "late_pct": 100.0 * float(h["late"].mean()),
            "p99_ms": 1e3 * float(lat.quantile(0.99)),
            "max_ms": 1e3 * float(lat.max()),
            "overruns": float(h["overrun"].sum()),
            "compute_p99_ms": 1e3 * float(h["compute_s"].quantile(0.99)),
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--cycle", default="wltc-class1")
    ap.add_argument("--load", type=int, default=0, help="processes loading the CPU meanwhile")
    ap.add_argument("--scheduling", choices=("realtime", "normal"), default="realtime")
    ap.add_argument(
        "--steal", type=float, default=0.0, metavar="SHARE",
        help="emulate a host taking this share of each CPU (0.15: 15 %%) in random bursts",
    )  # fmt: skip
    ap.add_argument("--steal-burst", type=float, default=10.0, metavar="MS",
                    help="the emulated steal's mean burst")  # fmt: skip
    args = ap.parse_args()
    stalls: list[list[float]] = []
    with (
        tempfile.TemporaryDirectory() as tmp,
        cpu_load(args.load),
        emulated_steal(args.steal, args.steal_burst / 1e3),
        stall_witness(stalls),
    ):
        # Tables load lazily: everything is read before the folder goes.
        runs, steal = [], {}
        for name in ("N0", "B1"):
            meter = Steal()
            try:
                runs.append(run(name, args.seconds, args.cycle, Path(tmp), args.scheduling))
            except RunAbortedError as err:
                print(f"{name}: {err}")
                runs.append(load_run(Path(str(err.run_dir))))
            steal[name] = meter.share()
        report(runs[0], runs[1], args, steal)
    longest = max((s[1] for s in stalls), default=0.0)
    print(
        f"machine stalls > 10 ms seen by the witness: {len(stalls)}, longest {longest:.1f} ms"
        + "".join(
            f"\n  at {t:.1f} s: {ms:.1f} ms (steal so far {st:.2f} s)" for t, ms, st in stalls
        )
    )


def report(
    base: StoredRun, b1: StoredRun, args: argparse.Namespace, steal: dict[str, float]
) -> None:
    figs = {"N0": loop_figures(base), "B1": loop_figures(b1)}
    print(
        f"real time, {args.seconds:g} s of {args.cycle}, {b1.meta['samples']} exchanges, "
        f"{args.load} CPU-bound processes meanwhile, scheduling {args.scheduling}, "
        f"emulated steal {args.steal:.0%} (bursts of {args.steal_burst:g} ms)"
    )
    for name, r in (("N0", base), ("B1", b1)):
        rtt = r.link["rtt_s"].dropna()
        print(
            f"{name}: status {r.meta['status']}, roundtrip p50 {1e3 * rtt.median():.2f} ms "
            f"p99 {1e3 * rtt.quantile(0.99):.2f} ms; steal {steal[name]:.1%} of the CPUs "
            "(the host running other guests)"
        )
        for site in r.meta.get("sites", []):
            got = site.get("pacing", {})
            print(f"  node {site['module']}: {got.get('policy')} {got.get('note', '')}")
        for node, f in figs[name].items():
            print(
                f"  node {node}: late {f['late_pct']:.2f} %  lateness p99 {f['p99_ms']:.3f} ms "
                f"max {f['max_ms']:.2f} ms  overruns {f['overruns']:.0f}  "
                f"compute p99 {f['compute_p99_ms']:.3f} ms"
            )
    for node in ("I", "II"):
        a, b = figs["N0"][node], figs["B1"][node]
        ratio = b["p99_ms"] / a["p99_ms"] if a["p99_ms"] > 0 else float("nan")
        print(f"  node {node} lateness p99 B1/N0: {ratio:.2f}x")
    bench = b1.meta["bench"]
    cmd = bench["command"]
    print(
        f"bench command: {cmd['rate_hz']:.2f}/{cmd['nominal_hz']:.0f} Hz, period p50 "
        f"{1e3 * cmd['period_p50_s']:.2f} ms p99 {1e3 * cmd['period_p99_s']:.2f} ms, "
        f"late cycles {cmd['late_cycles']}, limited {cmd['limited']}"
    )
    for name, s in bench["status"].items():
        print(
            f"bench {name}: {s['rate_hz']:.2f}/{s['nominal_hz']:.0f} Hz, period p99 "
            f"{1e3 * (s['period_p99_s'] or 0):.2f} ms, missed {s['missed']}"
        )
    print(
        f"bench: missed {bench['missed_frames']}, rejected {bench['rejected_frames']}, "
        f"error frames {bench['error_frames']}, faults {bench['faults_seen'] or 'none'}, "
        f"safe stops {bench['safe_stops']}"
    )
    s = b1.signals
    print(
        f"B1 vehicle: max {s['vehicle_speed_mps'].max():.2f} m/s, shaft max "
        f"{s['bench_shaft_speed_rpm'].max():.0f} rpm, WLTP "
        f"{b1.meta.get('wltp', {}).get('violations', '?')} violations"
    )


if __name__ == "__main__":
    main()
