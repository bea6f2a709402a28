"""What the machine itself did during a measurement: the hypervisor's steal time.

These development machines are guests on a shared host: while the host runs other guests, this
one's CPUs stand still (steal time, /proc/stat), and a real-time loop wakes late however it is
scheduled inside. A lateness figure means little without the steal beside it.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
from collections.abc import Iterator


def steal_s() -> float:
    """CPU seconds stolen from this guest since boot (all CPUs)."""
    with open("/proc/stat") as f:
        return int(f.readline().split()[8]) / os.sysconf("SC_CLK_TCK")


class Steal:
    """The share of this machine's CPU time the host took between ``start`` and ``share``."""

    def __init__(self) -> None:
        self.start()

    def start(self) -> None:
        self._t0, self._s0 = time.monotonic(), steal_s()

    def share(self) -> float:
        wall = time.monotonic() - self._t0
        return (steal_s() - self._s0) / (wall * (os.cpu_count() or 1)) if wall > 0 else 0.0


HOG = """
import os, random, sys, time
cpu, share, burst = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
os.sched_setaffinity(0, {cpu})
os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(90))
rng = random.Random(cpu)
gap = burst * (1 - share) / share
while True:
    end = time.monotonic() + rng.expovariate(1 / burst)
    while time.monotonic() < end:
        pass
    time.sleep(rng.expovariate(1 / gap))
"""


@contextlib.contextmanager
def emulated_steal(share: float, burst_s: float = 0.010) -> Iterator[None]:
    """Take ``share`` of every CPU from everything else, as a host running other guests does:
    per CPU, a process pinned to it in ``SCHED_FIFO`` 90 (above the loops, the bench and the
    kernel's IRQ threads) spins for bursts of mean ``burst_s`` at random times. Repeatable
    where the host's own steal is not; needs the permission the loops' real-time class needs."""
    if share <= 0:
        yield
        return
    hogs = [
        subprocess.Popen([sys.executable, "-c", HOG, str(cpu), str(share), str(burst_s)])
        for cpu in sorted(os.sched_getaffinity(0))
    ]
    try:
        time.sleep(0.2)
        if any(h.poll() is not None for h in hogs):
            raise SystemExit("emulated steal: SCHED_FIFO not permitted here")
        yield
    finally:
        for h in hogs:
            h.kill()
            h.wait()
