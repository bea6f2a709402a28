"""What the machine itself did during a measurement: the hypervisor's steal time.

These development machines are guests on a shared host: while the host runs other guests, this
one's CPUs stand still (steal time, /proc/stat), and a real-time loop wakes late however it is
scheduled inside. A lateness figure means little without the steal beside it.
"""

from __future__ import annotations

import os
import time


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
