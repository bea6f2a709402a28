"""B1–B3 accelerated: the whole command against the path before, and where an exchange goes.

Part 1, whole command (``xilbench run B1 --mode accelerated``, the whole WLTC 3b unless
``--duration``), ``--repeat`` times, interleaved, each in a fresh interpreter:

* ``compiled`` — as shipped: compiled bench physics, the layout codec, ``LockstepBus``;
* ``reference`` — the path before, kept selectable: ``bench_physics.step`` one step at a time,
  cantools' generic encode/decode, python-can's ``virtual`` bus (the baseline);
* ``A1`` — the same models without the bench, for scale (the goal's reference point).

``--configs B1,B2,B3`` adds B2/B3 (today over two node processes: their time is the coupling's
as much as the bench's). Prints wall seconds, × real time, medians, compiled/reference.

Part 2, one exchange of lock-step B1 in this process (``--exchanges``, default 6,000 = 60 s
of WLTC), each path: exclusive time per exchange of the models and loop, the bench client
(setpoint law, link, telemetry), the bench's state machine, its physics, its measurement
noise, encoding, decoding and the plausibility check. The bench's share is what an exchange
of B2/B3 would add to an in-process A2–A4 coupling.

    uv run python benchmarks/bench_b1_accelerated.py [--repeat 3] [--duration S]
        [--configs B1] [--exchanges 6000] [--no-command]
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
GOAL = 300.0
CYCLE_S = 1800.0

REFERENCE = """
import hw.emulator, hw.launch, hw.protocol
hw.protocol.USE_CANTOOLS = True
hw.emulator.USE_REFERENCE_PHYSICS = True
hw.launch.LOCKSTEP_OVER_VIRTUAL_BUS = True
"""
CHILD = """
import sys
{setup}
import console.cli
sys.exit(console.cli.main(sys.argv[1:]))
"""


def set_reference(on: bool) -> None:
    import hw.emulator
    import hw.launch
    import hw.protocol

    hw.protocol.USE_CANTOOLS = on
    hw.emulator.USE_REFERENCE_PHYSICS = on
    hw.launch.LOCKSTEP_OVER_VIRTUAL_BUS = on


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def command(
    config: str, path: str, runs: Path, duration: float | None
) -> tuple[float, float, float]:
    """(wall s, CPU s, simulated s) of one whole command in a fresh interpreter (its node
    processes' CPU included: they are its children's children, reaped by it)."""
    args = ["run", config, "--mode", "accelerated", "--quiet", "--runs-dir", str(runs)]
    if duration is not None:
        args += ["--duration", str(duration)]
    code = CHILD.format(setup=REFERENCE if path == "reference" else "")
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    cpu0, t0 = _children_cpu_s(), time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                         env=env, cwd=ROOT, check=False)  # fmt: skip
    wall, cpu = time.perf_counter() - t0, _children_cpu_s() - cpu0
    if out.returncode != 0:
        raise SystemExit(f"{config} ({path}): exit {out.returncode}: {out.stderr[-400:]}")
    newest = max(runs.glob("*/run.json"), key=lambda p: p.stat().st_mtime)
    meta = json.loads(newest.read_text())
    if meta["status"] != "complete":
        raise SystemExit(f"{config} ({path}): {meta['status']}: {meta.get('reason')}")
    return wall, cpu, float(meta["simulated_s"])


def part1(args: argparse.Namespace) -> None:
    configs = [c.strip() for c in args.configs.split(",") if c.strip()]
    runs_of: dict[str, list[tuple[float, float, float]]] = collections.defaultdict(list)
    with tempfile.TemporaryDirectory() as tmp:
        runs = Path(tmp)
        for config in ("A1", *configs):  # numba's cache filled, bytecode compiled: not timed
            command(config, "compiled", runs, 2.0)
        for _ in range(args.repeat):
            for key in ("A1", *(f"{c} {p}" for c in configs for p in ("compiled", "reference"))):
                config, _, path = key.partition(" ")
                runs_of[key].append(command(config, path or "compiled", runs, args.duration))
    print(f"whole command, accelerated, {args.duration or CYCLE_S:g} s of WLTC 3b, "
          f"medians of {args.repeat} (interleaved)")  # fmt: skip
    med: dict[str, float] = {}
    cpu: dict[str, float] = {}
    for key, runs3 in runs_of.items():
        walls = [w for w, _, _ in runs3]
        med[key] = statistics.median(walls)
        cpu[key] = statistics.median(c for _, c, _ in runs3)
        sim = runs3[0][2]
        print(f"  {key:<14} {med[key]:7.2f} s = {sim / med[key]:7.1f}x real time; "
              f"CPU {cpu[key]:6.2f} s = {sim / cpu[key]:7.1f}x per CPU s  "
              f"(runs {' '.join(f'{w:.2f}' for w in walls)})")  # fmt: skip
    for c in configs:
        fast, ref = med[f"{c} compiled"], med[f"{c} reference"]
        sim = runs_of[f"{c} compiled"][0][2]
        verdict = "met" if sim / fast >= GOAL else "NOT met"
        print(f"  {c}: compiled/reference {ref / fast:.2f}x faster wall, "
              f"{cpu[f'{c} reference'] / cpu[f'{c} compiled']:.2f}x per CPU s; goal >= {GOAL:g}x "
              f"real time: {verdict} ({sim / fast:.1f}x); A1 {sim / med['A1']:.1f}x")  # fmt: skip
    print(f"  load average now {os.getloadavg()[0]:.1f}")


class Timers:
    """Exclusive time per name: a wrapped call's time less that of wrapped calls inside it."""

    def __init__(self) -> None:
        self.excl: dict[str, float] = collections.defaultdict(float)
        self._stack: list[float] = []

    def wrap(self, owner: Any, attr: str, name: str) -> Callable[[], None]:
        original = getattr(owner, attr)
        now = time.perf_counter

        def timed(*a: Any, **k: Any) -> Any:
            self._stack.append(0.0)
            t0 = now()
            try:
                return original(*a, **k)
            finally:
                elapsed = now() - t0
                inner = self._stack.pop()
                self.excl[name] += elapsed - inner
                if self._stack:
                    self._stack[-1] += elapsed

        setattr(owner, attr, timed)
        return lambda: setattr(owner, attr, original)


def breakdown(
    exchanges: int, reference: bool, *, instrument: bool = True
) -> tuple[float, dict[str, float]]:
    """(wall s of the loop, exclusive s by part) of ``exchanges`` lock-step B1 exchanges;
    not ``instrument``: no timers, and the parts are only the loop's CPU s (``cpu``)."""
    set_reference(reference)
    import hw.bench_kernels
    import hw.bench_physics
    import hw.client
    import hw.decoder
    import hw.emulator
    import hw.plausibility
    import hw.protocol
    from hw.bench_columns import BENCH_COLUMNS
    from hw.session import BenchSession
    from link.runs.direct import run_direct
    from sim.cycles import load_cycle
    from sim.presets import load_preset

    timers = Timers()
    undo = (
        []
        if not instrument
        else [
            timers.wrap(
                hw.client.BenchDrivetrain, "exchange", "bench client (law, link, telemetry)"
            ),
            timers.wrap(hw.emulator.BenchEmulator, "exchange_step", "bench state machine"),
            timers.wrap(hw.emulator.kernels, "advance", "bench physics"),
            timers.wrap(hw.emulator.phys, "step", "bench physics"),
            timers.wrap(hw.emulator.phys, "measure", "bench measurement noise"),
            timers.wrap(hw.protocol.FrameEncoder, "encode_raw", "codec: encode + CRC"),
            timers.wrap(hw.decoder.FrameDecoder, "decode", "codec: decode + CRC + counter"),
            timers.wrap(hw.plausibility.StatusCheck, "check", "plausibility check"),
            timers.wrap(hw.client.BenchDrivetrain, "latest_signals", "bench columns of the row"),
        ]
    )
    preset = load_preset("default")
    seconds = exchanges / 100.0
    try:
        session = BenchSession.open(preset, lockstep=True, seed=0)
        timers.excl.clear()
        c0, t0 = time.process_time(), time.perf_counter()
        run_direct(preset, load_cycle("wltc-class3b"), seconds, batch=200,
                   on_batch=lambda *_: True, drivetrain=session.drivetrain,
                   extra=session.signals, extra_columns=BENCH_COLUMNS)  # fmt: skip
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        session.close()
    finally:
        for u in undo:
            u()
        set_reference(False)
    if not instrument:
        return wall, {"cpu": cpu}
    parts = dict(timers.excl)
    parts["models and loop (the rest)"] = wall - sum(parts.values())
    return wall, parts


def part2(args: argparse.Namespace) -> None:
    n = args.exchanges
    breakdown(200, False)  # compile / load the kernels, warm the caches
    results = {path: [breakdown(n, path == "reference") for _ in range(args.repeat)]
               for path in ("compiled", "reference")}  # fmt: skip
    print(f"\none lock-step B1 exchange in this process (instrumented), {n} exchanges, "
          f"medians of {args.repeat}, µs per exchange")  # fmt: skip
    names = list(results["compiled"][0][1])
    names += [k for k in results["reference"][0][1] if k not in names]
    med = {p: {k: statistics.median(r[1].get(k, 0.0) for r in rs) * 1e6 / n for k in names}
           for p, rs in results.items()}  # fmt: skip
    print(f"  {'part':<40} {'compiled':>9} {'reference':>10}")
    for k in names:
        print(f"  {k:<40} {med['compiled'][k]:9.1f} {med['reference'][k]:10.1f}")
    for p in ("compiled", "reference"):
        total = statistics.median(r[0] for r in results[p]) * 1e6 / n
        bench = total - med[p]["models and loop (the rest)"]
        print(f"  {p}: {total:.1f} µs per exchange = {1e4 / total:.0f}x real time for the loop; "
              f"the bench's share {bench:.1f} µs")  # fmt: skip
    for p in ("compiled", "reference"):
        plain = [breakdown(n, p == "reference", instrument=False) for _ in range(args.repeat)]
        wall = statistics.median(w for w, _ in plain) * 1e6 / n
        cpu = statistics.median(c["cpu"] for _, c in plain) * 1e6 / n
        print(f"  {p}, no timers: {wall:.1f} µs wall, {cpu:.1f} µs CPU per exchange "
              f"({1e4 / wall:.0f}x real time, {1e4 / cpu:.0f}x per CPU s)")  # fmt: skip
    budget = (CYCLE_S / GOAL - 2.0) / (CYCLE_S * 100) * 1e6
    print(f"  budget for {GOAL:g}x whole command (1800 s in {CYCLE_S / GOAL:g} s, ~2 s start-up "
          f"and files): {budget:.0f} µs per exchange, models included")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=None, help="simulated s (default: all)")
    ap.add_argument("--configs", default="B1", help="comma-separated: B1,B2,B3")
    ap.add_argument("--exchanges", type=int, default=6000)
    ap.add_argument("--no-command", action="store_true", help="only the per-exchange part")
    args = ap.parse_args()
    if not args.no_command:
        part1(args)
    part2(args)


if __name__ == "__main__":
    main()
