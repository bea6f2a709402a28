"""Benchmark: the MiniHiL CAN exchange in real time, bench emulator in another process.

Starts a python-can-remote server on 127.0.0.1 and the software bench as its own process,
then runs the bench client in a closed loop with a minimal vehicle for ``--seconds`` (default
60). Prints achieved frame rates against the DBC's nominal ones (as ratios), the jitter of the
inter-frame periods (p50/p99) and missed, rejected and late frames.

    uv run python benchmarks/bench_can.py --seconds 10
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from hw.client import BenchDrivetrain, ClientConfig
from hw.launch import embedded_bench
from hw.scaling import VehicleMotorRating, derive_scaling
from sim.coupling import DrivetrainCommand
from sim.errors import BenchError

MASS_KG, RADIUS_M = 1600.0, 0.3


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--timeout-ms", type=float, default=50.0, help="bench watchdog [ms]")
    parser.add_argument("--emulator-log", type=Path, default=None, help="emulator stderr file")
    args = parser.parse_args()
    scaling = derive_scaling(VehicleMotorRating())
    exchange_periods: list[float] = []
    trips: list[str] = []
    with embedded_bench(timeout_ms=args.timeout_ms, emulator_log=args.emulator_log) as bench:
        client = BenchDrivetrain.open(bench.spec, scaling, ClientConfig())
        try:
            v, t0 = 0.0, time.monotonic()
            last = t0
            k = 0
            while time.monotonic() - t0 < args.seconds:
                # A gentle drive cycle: accelerate, cruise, brake, so both motors do work.
                phase = (k // 1000) % 3
                torque = (250.0, 60.0, -200.0)[phase]
                road = (0.01 * MASS_KG * 9.81 + 0.5 * 1.2 * 0.35 * 2.8 * v * v) * RADIUS_M
                try:
                    state = client.exchange(DrivetrainCommand(torque, v / RADIUS_M, road, 0.01))
                except BenchError as err:
                    # A trip (on a loaded machine: the watchdog after a scheduling stall).
                    # Note it, reset the bench through a new client, and go on measuring.
                    trips.append(f"t={time.monotonic() - t0:.1f}s: {err}")
                    client.close()
                    client = BenchDrivetrain.open(bench.spec, scaling, ClientConfig())
                    last = time.monotonic()  # the reconnection is not an exchange period
                    continue
                v = max(0.0, v + (state.wheel_torque_nm - road) / RADIUS_M / MASS_KG * 0.01)
                now = time.monotonic()
                exchange_periods.append(now - last)
                last = now
                k += 1
            health = client.health()
        finally:
            client.close()
    elapsed = time.monotonic() - t0
    print(f"CAN exchange over python-can-remote, {elapsed:.1f} s, {k} exchanges, v_end={v:.1f} m/s")
    if trips:
        print(f"bench trips: {len(trips)} (figures below are from the client after the last)")
        for trip in trips:
            print(f"  {trip}")
    print(f"{'stream':<22}{'rate Hz':>9}{'nominal':>9}{'ratio':>7}{'p50 ms':>9}{'p99 ms':>9}")

    def row(name: str, rate: float, nominal: float, p50: float | None, p99: float | None) -> None:
        p50s = f"{p50 * 1e3:9.3f}" if p50 is not None else f"{'-':>9}"
        p99s = f"{p99 * 1e3:9.3f}" if p99 is not None else f"{'-':>9}"
        print(f"{name:<22}{rate:9.2f}{nominal:9.1f}{rate / nominal:7.3f}{p50s}{p99s}")

    cmd = health["command"]
    row("BENCH_CMD (sent)", cmd["rate_hz"], cmd["nominal_hz"], cmd["period_p50_s"],
        cmd["period_p99_s"])  # fmt: skip
    for name, s in health["status"].items():
        row(f"{name[6:]} (recv)", s["rate_hz"], s["nominal_hz"], s["period_p50_s"],
            s["period_p99_s"])  # fmt: skip
    p = np.array(exchange_periods[1:])
    row("exchange() loop", len(p) / float(p.sum()), 100.0, float(np.percentile(p, 50)),
        float(np.percentile(p, 99)))  # fmt: skip
    missed = {n[6:]: s["missed"] for n, s in health["status"].items()}
    print(f"missed status frames (counter gaps): {health['missed_frames']} {missed}")
    print(
        f"rejected frames: {health['rejected_frames']}  late command cycles: {cmd['late_cycles']}"
    )
    gaps = {n[6:]: round(s["max_gap_s"] * 1e3, 1) for n, s in health["status"].items()}
    print(
        f"max gap between status frames [ms]: {gaps}; max exchange period: {p.max() * 1e3:.1f} ms"
    )
    print(f"faults seen: {health['fault_events'] or 'none'}  safe stops: {health['safe_stops']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
