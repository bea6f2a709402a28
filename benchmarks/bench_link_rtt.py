"""The stack's own roundtrip on loopback, no emulated delay, against a bare zenoh ping-pong.

Both in the same run, both two processes over tcp/127.0.0.1, both paced at 100 Hz (a ping
every 10 ms, as the coupling messages): the bare one is a 64-byte put answered from the
subscriber callback, timed in the pinger's callback; the stack's is the echo of every demand
packet of a real-time networked run (toy modules), from its link.parquet. Goal: median ≤ 1.5×.

The message seal (goal: MAC ≤ 10 % of the stack roundtrip), measured where it is paid:
the stack's echo roundtrip with the real tag against the same stack whose tag is a constant
(every process of the run: the hash and its comparison removed, the sequence stamping and the
framing kept), runs alternating so both see the same load. Beside it, for reference, every
other ping of the bare ping-pong is a sealed demand, checked and answered sealed.

    uv run python benchmarks/bench_link_rtt.py [--packets 3000] [--pairs 3] [--scheduling normal]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

from link.protocol import wire as w
from link.protocol.sessions import SessionOptions, local_endpoint, open_session
from link.run import RunRequest, execute_run
from store import load_run

sys.path.insert(0, str(Path(__file__).parent))
from mac_cost import seal_and_check_s
from machine import Steal

PONG = """
import sys, time, zenoh
from link.protocol import wire as w
from link.protocol.sessions import SessionOptions, open_session
s = open_session(SessionOptions(connect=(sys.argv[1],)))
pub = s.declare_publisher("bench/pong")
key = w.WireKey(bytes(32))
seq = [0]
def echo(x):
    data = x.payload.to_bytes()
    if data[:2] != w.MAGIC:
        pub.put(data)
        return
    seq[0] += 1
    body = key.verify(data)
    pub.put(key.seal(body, w.Sender.II, seq[0]))
sub = s.declare_subscriber("bench/ping", echo)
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


def bare(packets: int, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Roundtrips of plain pings and of sealed ones, interleaved in one run (the same load
    on the machine for both): even pings plain 64 bytes, odd ones a sealed demand."""
    ep = local_endpoint()
    s = open_session(SessionOptions(listen=(ep,)))
    seen = threading.Event()
    s.liveliness().declare_subscriber("bench/ponger", lambda _: seen.set(), history=True)
    proc = subprocess.Popen([sys.executable, "-c", PONG, ep, str(2 * packets * period_s + 30)])
    key = w.WireKey(bytes(32))
    # One demand record as the real-time loop sends it (header, count, 32-byte record).
    record = [w.CouplingRecord(1, 1, 0, 1.0, 2.0)]
    demand = w.encode_coupling(w.Kind.DEMAND, "20261216-000000-A2-abcd", 0, 0, 0, record)
    try:
        assert seen.wait(30), "ponger did not appear"
        rtts: list[tuple[bool, int]] = []
        sent = [0]

        def on_pong(sample: zenoh.Sample) -> None:
            data = sample.payload.to_bytes()
            sealed = data[:2] == w.MAGIC
            if sealed:
                key.verify(data)
            rtts.append((sealed, time.perf_counter_ns() - sent[0]))

        sub = s.declare_subscriber("bench/pong", on_pong)
        pub = s.declare_publisher("bench/ping")
        time.sleep(0.5)
        payload = bytes(64)
        t_next = time.perf_counter()
        for i in range(2 * packets + 400):
            t_next += period_s
            time.sleep(max(0.0, t_next - time.perf_counter()))
            sent[0] = time.perf_counter_ns()
            pub.put(key.seal(demand, w.Sender.I, i + 1) if i % 2 else payload)
        time.sleep(0.2)
        sub.undeclare()
    finally:
        proc.terminate()
        proc.wait()
        s.close()
    kept = rtts[400:]
    plain = np.array([t for sealed, t in kept if not sealed]) / 1e9
    with_seal = np.array([t for sealed, t in kept if sealed]) / 1e9
    return plain, with_seal


# Put first on the nodes' PYTHONPATH: their tag becomes a constant (benchmark only).
NULL_TAG = """
import os as _os
from link.protocol import wire as _w
_mark = _os.path.join(_os.path.dirname(__file__), f"patched-{_os.getpid()}")
_os.close(_os.open(_mark, _os.O_CREAT))
_ZERO = bytes(_w.TAG_SIZE)
def _seal(self, data, sender, seq):
    buf = bytearray(data)
    buf[4] = sender
    _w._SEQ.pack_into(buf, _w._HEAD.size + buf[5], seq & 0xFFFFFFFF)
    return bytes(buf + _ZERO)
def _verify(self, buf):
    if buf[-_w.TAG_SIZE:] != _ZERO:
        raise _w.BadMacError("not the constant tag")
    return buf[: -_w.TAG_SIZE]
_w.WireKey.seal = _seal
_w.WireKey.verify = _verify
"""


def stack(packets: int, null_tag: bool = False, scheduling: str = "realtime") -> np.ndarray:
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "configs.toml"
        cfg.write_text(CONFIG)
        if null_tag:
            (Path(tmp) / "sitecustomize.py").write_text(NULL_TAG)
            os.environ["PYTHONPATH"] = tmp + os.pathsep + os.environ.get("PYTHONPATH", "")
            real = (w.WireKey.seal, w.WireKey.verify)
            exec(NULL_TAG, {"__file__": str(Path(tmp) / "here")})  # the controller too
        req = RunRequest(
            config="N0",
            duration_s=packets * 0.01,
            mode="realtime",
            runs_dir=Path(tmp),
            config_file=cfg,
            options={"model": "toy", "scheduling": scheduling},
        )
        try:
            link = load_run(execute_run(req)).link
            if null_tag:  # the controller and both nodes ran with the constant tag
                assert len(list(Path(tmp).glob("patched-*"))) >= 3, "nodes not patched"
        finally:
            if null_tag:
                os.environ["PYTHONPATH"] = os.environ["PYTHONPATH"].split(os.pathsep, 1)[1]
                w.WireKey.seal, w.WireKey.verify = real  # type: ignore[method-assign]
    rtt = link["rtt_s"].to_numpy()
    return rtt[np.isfinite(rtt)][200:]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--packets", type=int, default=3000)
    ap.add_argument("--pairs", type=int, default=3, help="stack runs with/without the tag")
    ap.add_argument("--scheduling", choices=("realtime", "normal"), default="realtime",
                    help="the nodes' paced loops (the run's scheduling option)")  # fmt: skip
    args = ap.parse_args()
    steal = Steal()
    b, bm = bare(args.packets, 0.01)
    sealed_runs, null_runs = [], []
    for _ in range(args.pairs):
        sealed_runs.append(stack(args.packets, scheduling=args.scheduling))
        null_runs.append(stack(args.packets, null_tag=True, scheduling=args.scheduling))
    st = np.concatenate(sealed_runs)
    for name, r in (
        ("bare zenoh ping-pong", b),
        ("bare + seal/check", bm),
        ("xilbench stack echo", st),
    ):
        print(
            f"{name:22s} n={len(r):5d} median {np.median(r) * 1e6:7.1f} us  "
            f"p99 {np.quantile(r, 0.99) * 1e6:7.1f} us  max {r.max() * 1e6:8.1f} us"
        )
    ratio = np.median(st) / np.median(b)
    verdict = "met" if ratio <= 1.5 else "NOT met"
    print(f"median ratio stack / bare: {ratio:.2f} (goal <= 1.5: {verdict})")
    q = (0.25, 0.5, 0.75)
    print(
        "quartiles plain / sealed [us]: "
        + ", ".join(
            f"{a * 1e6:.0f}/{c * 1e6:.0f}"
            for a, c in zip(np.quantile(b, q), np.quantile(bm, q), strict=True)
        )
        + f"; mean {b.mean() * 1e6:.0f}/{bm.mean() * 1e6:.0f}"
    )
    mac_s = 2 * seal_and_check_s(len(demand_size()))
    added = np.median(bm) - np.median(b)
    print(
        f"seal on/off, bare ping-pong: median {np.median(bm) * 1e6:.1f} / "
        f"{np.median(b) * 1e6:.1f} us = {np.median(bm) / np.median(b):.3f}; "
        f"added {added * 1e6:+.1f} us = {added / np.median(st) * 100:+.1f} % of the stack's "
        f"median (a bare ping-pong runs little else, so its code is colder)"
    )
    per_run = [np.median(a) / np.median(c) for a, c in zip(sealed_runs, null_runs, strict=True)]
    share = np.median(st) / np.median(np.concatenate(null_runs)) - 1
    print(
        "stack with the tag / with a constant tag, per pair of runs: "
        + ", ".join(f"{r:.3f}" for r in per_run)
        + f"; pooled medians {np.median(st) * 1e6:.1f} / "
        f"{np.median(np.concatenate(null_runs)) * 1e6:.1f} us: the MAC is {share * 100:+.1f} % "
        f"of the stack's roundtrip (goal <= 10 %: {'met' if share <= 0.10 else 'NOT met'})"
    )
    print(f"steal during the benchmark (the host running other guests): {steal.share():.1%}")
    print(
        f"seal + check CPU per roundtrip (2 messages, in process): {mac_s * 1e6:.2f} us = "
        f"{mac_s / np.median(st) * 100:.2f} % of the stack's median roundtrip"
    )


def demand_size() -> bytes:
    record = [w.CouplingRecord(1, 1, 0, 1.0, 2.0)]
    data = w.encode_coupling(w.Kind.DEMAND, "20261216-000000-A2-abcd", 0, 0, 0, record)
    return data + bytes(w.TAG_SIZE)


if __name__ == "__main__":
    main()
