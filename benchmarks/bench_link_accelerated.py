"""Accelerated A2 over the full WLTC class 3b with the two nodes in separate processes.

Goal: at least 150× real time (the whole command: ``bench_a2_breakdown.py``). Baseline in
the same run: A1 (both modules in one process, no link). Also measures the zero-delay lock
step (one roundtrip per exchange) on a shorter stretch with ``--lockstep-duration``.

    uv run python benchmarks/bench_link_accelerated.py [--duration S] [--lockstep-duration 120]

The message seal (goal: ≤ 5 % of A2's real-time factor): the CPU time of sealing and
checking every message A2's nodes sent (their DONE's ``sealed`` counts and bytes, each kind at
its mean size), against A2's wall time — the factor it would have without the seal.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from link.run import RunRequest, execute_run
from store import load_run

sys.path.insert(0, str(Path(__file__).parent))
from mac_cost import run_mac_seconds

NO_DELAY = """
[N0]
location = "same"
delay = "0"
environment = "two nodes, no delay"
coupling = "network"
link = "none"
drivetrain = "model"
criterion = "A1"
"""


def timed(req: RunRequest) -> tuple[float, dict]:
    t0 = time.perf_counter()
    path = execute_run(req)
    return time.perf_counter() - t0, load_run(path).meta


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=None, help="simulated s (default: all)")
    ap.add_argument("--lockstep-duration", type=float, default=120.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        runs = Path(tmp)
        cfg = runs / "configs.toml"
        cfg.write_text(NO_DELAY)
        wall1, m1 = timed(RunRequest(config="A1", duration_s=args.duration, runs_dir=runs))
        wall2, m2 = timed(RunRequest(config="A2", duration_s=args.duration, runs_dir=runs))
        _, m0 = timed(
            RunRequest(
                config="N0", duration_s=args.lockstep_duration, runs_dir=runs, config_file=cfg
            )
        )
    sim = m2["simulated_s"]
    loop2 = max(s["wall_s"] for s in m2["sites"])
    link = m2["link"]
    print(f"A2: {link['packets']} packets, roundtrip {link['min_s']:.4f}..{link['max_s']:.4f} s")
    print(
        f"A1 (one process):         {m1['simulated_s']:7.1f} s simulated in {wall1:6.2f} s "
        f"-> {m1['simulated_s'] / wall1:7.1f}x real time"
    )
    print(
        f"A2 (two processes), run:  {sim:7.1f} s simulated in {wall2:6.2f} s "
        f"-> {sim / wall2:7.1f}x real time (whole command: start, handshake, collect, write)"
    )
    print(
        f"A2 exchange loop only:    {sim:7.1f} s simulated in {loop2:6.2f} s "
        f"-> {sim / loop2:7.1f}x real time"
    )
    loop0 = max(s["wall_s"] for s in m0["sites"])
    print(
        f"no delay (lock step):     {m0['simulated_s']:7.1f} s simulated in {loop0:6.2f} s "
        f"-> {m0['simulated_s'] / loop0:7.1f}x real time, "
        f"{loop0 / m0['samples'] * 1e6:.0f} us per exchange"
    )
    print(
        f"ratio A2 run / A1 run wall: {wall2 / wall1:.2f}; goal >= 150x: "
        f"{'met' if sim / wall2 >= 150 else 'NOT met'}"
    )
    mac_s, messages = run_mac_seconds(m2["sites"])
    share = mac_s / wall2
    print(
        f"seal: {messages} messages, {mac_s * 1e3:.1f} ms of seal + check CPU; A2 real-time "
        f"factor with / without it {sim / wall2:.1f} / {sim / (wall2 - mac_s):.1f}x "
        f"= {share * 100:.2f} % (goal <= 5 %: {'met' if share <= 0.05 else 'NOT met'})"
    )


if __name__ == "__main__":
    main()
