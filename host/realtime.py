"""A paced loop's claim on the CPU: a real-time scheduling class where the OS allows it.

A real-time loop sleeps to each 10 ms deadline. Under the default time-sharing class a busy
machine (another run on the other core, a compile) delays its wake-up by whole scheduler
slices; a ``SCHED_FIFO`` thread preempts every time-sharing thread the moment its sleep ends.
The claim is for every thread of the process at that moment (Linux schedules threads): the
loop shares the interpreter's lock with Zenoh's callback threads, and Zenoh's own locks with
its I/O threads, and a time-sharing thread preempted while it holds one stalls the real-time
thread behind it. The priority is low: above every ordinary thread, below the kernel's
interrupt threads (50). The threads sleep most of each period, and the kernel's real-time
throttling (``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default) keeps a runaway one
from owning a core.

Where it is not permitted (no ``CAP_SYS_NICE`` and an ``RLIMIT_RTPRIO`` of 0, or not Linux),
the threads stay as they were and ``Pacing`` says why, for run.json.

With the claim, the interpreter's switch interval is shortened (a thread woken for its
deadline waits at most this long for the GIL that another Python thread holds, instead of
5 ms), and objects made before the loop are frozen out of the cyclic collector (a collection
during the run walks only what the run made).
"""

from __future__ import annotations

import gc
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass

LOOP_PRIORITY = 20
"""``SCHED_FIFO`` priority of a node's paced loop (1–99; the kernel's IRQ threads run at 50):
its deadline is 1 ms."""
BENCH_PRIORITY = 10
"""The software bench's processes: below the loops, whose deadline is tighter (the bench's
watchdog allows 50 ms), above every time-sharing thread."""
SWITCH_INTERVAL_S = 0.0005
"""The interpreter's GIL switch interval while a paced loop runs (default 0.005 s)."""


@dataclass(frozen=True)
class Pacing:
    """What a paced thread got: its scheduling class and, if not real time, why."""

    policy: str
    """``SCHED_FIFO``, or ``SCHED_OTHER`` (time sharing) when not permitted or not asked."""
    priority: int
    switch_interval_s: float
    note: str = ""
    """Why the thread is not real time (empty when it is)."""

    @property
    def realtime(self) -> bool:
        return self.policy == "SCHED_FIFO"

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def claim(want: bool = True, priority: int = BENCH_PRIORITY) -> Pacing:
    """Put this process's threads in ``SCHED_FIFO`` at ``priority`` if ``want`` and permitted."""
    if not want:
        return Pacing("SCHED_OTHER", 0, sys.getswitchinterval(), "not asked (scheduling=normal)")
    if not hasattr(os, "sched_setscheduler"):
        return Pacing("SCHED_OTHER", 0, sys.getswitchinterval(), f"not on {sys.platform}")
    try:
        for tid in _threads():
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            except ProcessLookupError:
                pass  # a thread that ended meanwhile
    except OSError as err:
        return Pacing(
            "SCHED_OTHER",
            0,
            sys.getswitchinterval(),
            f"SCHED_FIFO not permitted ({err.strerror}: needs CAP_SYS_NICE or RLIMIT_RTPRIO)",
        )
    return Pacing("SCHED_FIFO", priority, sys.getswitchinterval())


@contextmanager
def paced(want: bool = True, priority: int = LOOP_PRIORITY) -> Iterator[Pacing]:
    """The calling thread real time (where permitted) for the block, then as it was."""
    old_interval = sys.getswitchinterval()
    old = _current()
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    gc.freeze()
    got = claim(want, priority)
    try:
        yield got
    finally:
        _restore(old)  # also after a refusal part-way through the threads
        sys.setswitchinterval(old_interval)
        gc.unfreeze()


def _threads() -> list[int]:
    """This process's thread ids (Linux: ``/proc/self/task``; elsewhere only the caller)."""
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


def _current() -> dict[int, tuple[int, int]]:
    out = {}
    if hasattr(os, "sched_getscheduler"):
        for tid in _threads():
            try:
                out[tid] = (os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority)
            except OSError:
                pass
    return out


def _restore(old: dict[int, tuple[int, int]]) -> None:
    for tid, (policy, priority) in old.items():
        try:
            os.sched_setscheduler(tid, policy, os.sched_param(priority))
        except OSError:
            pass  # a thread that ended, or one the OS does not let us lower: nothing to undo
