"""The stack's own roundtrip on loopback, no emulated delay, against a bare zenoh ping-pong.

Both in the same run, both two processes over tcp/127.0.0.1, both paced at 100 Hz (a ping
every 10 ms, as the coupling messages): the bare one is a 64-byte put answered from the
subscriber callback, timed in the pinger's callback; the stack's is the echo of every demand
packet of a real-time networked run (toy modules), from its link.parquet. Goal: median ≤ 1.5×.

    uv run python benchmarks/bench_link_rtt.py [--packets 3000]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from link.run import RunRequest, execute_run
from link.session import SessionOptions, local_endpoint, open_session
from store import load_run

PONG = """
import sys, time, zenoh
from link.session import SessionOptions, open_session
s = open_session(SessionOptions(connect=(sys.argv[1],)))
pub = s.declare_publisher("bench/pong")
sub = s.declare_subscriber("bench/ping", lambda x: pub.put(x.payload))
tok = s.liveliness().declare_token("bench/ponger")
time.sleep(float(sys.argv[2]))
"""

CONFIG = """
[N0]
location = "same"
delay = "0"
environment = "two nodes, no delay"
coupling = "network"
link = "none"
drivetrain = "model"
criterion = "A1"
"""


def bare(packets: int, period_s: float) -> np.ndarray:
    ep = local_endpoint()
    s = open_session(SessionOptions(listen=(ep,)))
    seen = threading.Event()
    s.liveliness().declare_subscriber("bench/ponger", lambda _: seen.set(), history=True)
    proc = subprocess.Popen([sys.executable, "-c", PONG, ep, str(packets * period_s + 30)])
    try:
        assert seen.wait(30), "ponger did not appear"
        rtts: list[int] = []
        sent = [0]

        def on_pong(_s: object) -> None:
            rtts.append(time.perf_counter_ns() - sent[0])

        sub = s.declare_subscriber("bench/pong", on_pong)
        pub = s.declare_publisher("bench/ping")
        time.sleep(0.5)
        payload = bytes(64)
        t_next = time.perf_counter()
        for _ in range(packets + 200):
            t_next += period_s
            time.sleep(max(0.0, t_next - time.perf_counter()))
            sent[0] = time.perf_counter_ns()
            pub.put(payload)
        time.sleep(0.2)
        sub.undeclare()
    finally:
        proc.terminate()
        proc.wait()
        s.close()
    return np.array(rtts[200:]) / 1e9


def stack(packets: int) -> np.ndarray:
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "configs.toml"
        cfg.write_text(CONFIG)
        req = RunRequest(
            config="N0",
            duration_s=packets * 0.01,
            mode="realtime",
            runs_dir=Path(tmp),
            config_file=cfg,
            options={"model": "toy"},
        )
        link = load_run(execute_run(req)).link
    rtt = link["rtt_s"].to_numpy()
    return rtt[np.isfinite(rtt)][200:]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--packets", type=int, default=3000)
    args = ap.parse_args()
    b = bare(args.packets, 0.01)
    st = stack(args.packets)
    for name, r in (("bare zenoh ping-pong", b), ("xilbench stack echo", st)):
        print(
            f"{name:22s} n={len(r):5d} median {np.median(r) * 1e6:7.1f} us  "
            f"p99 {np.quantile(r, 0.99) * 1e6:7.1f} us  max {r.max() * 1e6:8.1f} us"
        )
    ratio = np.median(st) / np.median(b)
    verdict = "met" if ratio <= 1.5 else "NOT met"
    print(f"median ratio stack / bare: {ratio:.2f} (goal <= 1.5: {verdict})")


if __name__ == "__main__":
    main()
