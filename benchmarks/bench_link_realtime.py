"""Real time: the paper's modules (1 ms model steps, 100 Hz exchanges) in two node processes,
paced by the wall clock, with A2's 0.4 s roundtrip emulated in wall time.

Prints each node's loop health — fraction of late exchanges (started > 1 ms after due), p99
and worst lateness, overruns, mean loop period, and the scheduling class its loop got — and the
roundtrip statistics. Baseline in the same run: the pacing alone (sleep to each 10 ms deadline,
no module, no link) in this process, with the same scheduling claim (``host.realtime``). Beside
both, the hypervisor's steal time (``machine.Steal``): on a shared host it, not the loop, is
often what is late.
``--scheduling normal`` runs the loops (and the baseline) without the real-time class.

    uv run python benchmarks/bench_link_realtime.py [--seconds 300] [--config A2|B1]
        [--scheduling realtime|normal]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from machine import Steal

from host.realtime import paced
from link.run import RunRequest, execute_run
from store import load_run


def bare_pacing(seconds: float, want_rt: bool) -> np.ndarray:
    with paced(want_rt):
        return _pace(seconds)


def _pace(seconds: float) -> np.ndarray:
    n = int(seconds / 0.01)
    t0 = time.monotonic_ns()
    late = np.empty(n)
    for k in range(n):
        target = t0 + k * 10_000_000
        now = time.monotonic_ns()
        if target > now:
            time.sleep((target - now) / 1e9)
            now = time.monotonic_ns()
        late[k] = (now - target) / 1e9
    return late


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=300.0)
    ap.add_argument("--config", default="A2")
    ap.add_argument("--scheduling", choices=("realtime", "normal"), default="realtime")
    args = ap.parse_args()
    steal = Steal()
    base = bare_pacing(min(args.seconds, 30.0), args.scheduling == "realtime")
    base_steal = steal.share()
    with tempfile.TemporaryDirectory() as tmp:
        req = RunRequest(
            config=args.config,
            duration_s=args.seconds,
            mode="realtime",
            runs_dir=Path(tmp),
            options={"scheduling": args.scheduling},
        )
        steal.start()
        run = load_run(execute_run(req))
        run_steal = steal.share()
        health, meta = run.health, run.meta
    print(f"{args.config} real time, {meta['simulated_s']:.0f} s, {meta['samples']} exchanges")
    print(
        f"pacing alone: late {np.mean(base > 1e-3):.4%}, "
        f"p99 {np.quantile(base, 0.99) * 1e3:.3f} ms, worst {base.max() * 1e3:.3f} ms "
        f"(steal {base_steal:.1%})"
    )
    print(f"steal during the run (the host running other guests): {run_steal:.1%} of the CPUs")
    pacing = {site["module"]: site.get("pacing", {}) for site in meta.get("sites", [])}
    for node, h in meta["health"].items():
        got = pacing.get(node, {})
        print(f"node {node}: {got.get('policy')} {got.get('priority')} {got.get('note', '')}")
        print(
            f"node {node}: late {h['late_fraction']:.4%} ({h['late_steps']}), "
            f"p99 lateness {h['p99_lateness_s'] * 1e3:.3f} ms, "
            f"worst {h['worst_lateness_s'] * 1e3:.3f} ms, overruns {h['overruns']}, "
            f"mean period {h['mean_period_s'] * 1e3:.4f} ms"
        )
        lat = health[health["node"] == node]["lateness_s"].to_numpy()
        p99_ratio = np.quantile(lat, 0.99) / max(np.quantile(base, 0.99), 1e-9)
        print(f"        p99 lateness / pacing-alone p99: {p99_ratio:.2f}")
    if meta.get("bench"):  # None without a bench
        cmd = meta["bench"].get("command", {})
        print(
            f"bench commands: {cmd.get('rate_hz', 0):.2f} Hz, period p99 "
            f"{(cmd.get('period_p99_s') or 0) * 1e3:.2f} ms, late cycles {cmd.get('late_cycles')}; "
            f"faults {meta['bench'].get('faults_seen')}"
        )
    link = meta["link"]
    print(
        f"roundtrip: {link['received']}/{link['packets']} packets, mean {link['mean_s']:.4f} s, "
        f"sd {link['std_s']:.4f} s, min {link['min_s']:.4f}, max {link['max_s']:.4f} s"
    )


if __name__ == "__main__":
    main()
