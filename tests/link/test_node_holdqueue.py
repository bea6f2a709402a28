"""The receiver's hold queue (``link.emulation.holdqueue.HoldQueue``): each packet is delivered by
the
queue's thread once its due time has come, never before, in order of due time (ties in the
order scheduled), with the run's condition held; ``after_deliveries`` runs without it."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator

import pytest

from link.emulation.holdqueue import HoldQueue

MS = 1_000_000


class ManualClock:
    """The queue's monotonic clock, moved by the test (ns)."""

    def __init__(self) -> None:
        self.now = 0

    def __call__(self) -> int:
        return self.now


def wait_until(done: Callable[[], bool], timeout_s: float = 2.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout_s} s")
        time.sleep(0.002)


class Bench:
    """A started queue on a manual clock, with what it delivered and when."""

    def __init__(self) -> None:
        self.lock = threading.Lock()  # not re-entrant: "is it held?" can be asked
        self.cond = threading.Condition(self.lock)
        self.clock = ManualClock()
        self.delivered: list[tuple[str, int, bool]] = []
        """(name, clock at delivery, condition held)."""
        self.after: list[tuple[int, bool]] = []
        """(deliveries so far, condition held) per ``after_deliveries``."""
        self.queue = HoldQueue(self.cond, self.clock, self._after)

    def _after(self) -> None:
        free = self.lock.acquire(blocking=False)
        if free:
            self.lock.release()
        self.after.append((len(self.delivered), not free))

    def schedule(self, due_ns: int, name: str) -> None:
        def deliver() -> None:
            held = not self.lock.acquire(blocking=False)
            if not held:
                self.lock.release()
            self.delivered.append((name, self.clock.now, held))

        with self.cond:
            self.queue.schedule(due_ns, deliver)
            self.cond.notify_all()

    def advance_to(self, now_ns: int) -> None:
        with self.cond:
            self.clock.now = now_ns
            self.cond.notify_all()

    def names(self) -> list[str]:
        return [d[0] for d in self.delivered]


@pytest.fixture
def bench() -> Iterator[Bench]:
    b = Bench()
    b.queue.start()
    yield b
    b.queue.stop()


def test_nothing_is_released_before_its_due_time(bench: Bench):
    bench.schedule(30 * MS, "a")
    bench.schedule(10 * MS, "b")
    bench.advance_to(10 * MS - 1)
    time.sleep(0.12)  # more than two of the queue's 50 ms rechecks: it had every chance
    assert bench.delivered == [] and len(bench.queue) == 2
    bench.advance_to(10 * MS)
    wait_until(lambda: len(bench.delivered) == 1)
    assert bench.delivered[0][:2] == ("b", 10 * MS)
    time.sleep(0.06)
    assert bench.names() == ["b"] and len(bench.queue) == 1  # "a" still held
    bench.advance_to(31 * MS)
    wait_until(lambda: len(bench.delivered) == 2)
    assert bench.names() == ["b", "a"] and len(bench.queue) == 0


def test_release_is_in_due_order_and_ties_keep_the_scheduled_order(bench: Bench):
    for due, name in [(50, "e"), (20, "b1"), (40, "d"), (20, "b2"), (10, "a"), (20, "b3")]:
        bench.schedule(due * MS, name)
    bench.advance_to(100 * MS)  # all due at once: one batch
    wait_until(lambda: len(bench.delivered) == 6)
    assert bench.names() == ["a", "b1", "b2", "b3", "d", "e"]
    assert all(at >= 50 * MS for _, at, _ in bench.delivered)


def test_deliveries_hold_the_condition_and_after_deliveries_does_not(bench: Bench):
    bench.schedule(5 * MS, "a")
    bench.schedule(5 * MS, "b")
    bench.advance_to(5 * MS)
    wait_until(lambda: len(bench.after) >= 1)
    assert [held for _, _, held in bench.delivered] == [True, True]
    # Called once per batch, after the batch, without the condition.
    assert bench.after[0] == (2, False)
    bench.schedule(6 * MS, "c")
    bench.advance_to(6 * MS)
    wait_until(lambda: len(bench.after) >= 2)
    assert bench.after[1] == (3, False)


def test_a_stopped_queue_delivers_nothing_more():
    b = Bench()
    b.queue.start()
    b.schedule(10 * MS, "a")
    b.queue.stop()
    assert b.queue._thread is not None and not b.queue._thread.is_alive()
    b.advance_to(20 * MS)
    time.sleep(0.06)
    assert b.delivered == [] and len(b.queue) == 1


def test_wall_clock_delays_are_applied_and_never_cut_short():
    """The monotonic clock a node gives it: due times 20–60 ms ahead are met, not early, and
    not much late (bounded loosely: the machine is shared)."""
    cond = threading.Condition()
    out: list[tuple[int, int]] = []  # (due, delivered at)
    q = HoldQueue(cond, time.monotonic_ns)
    q.start()
    try:
        t0 = time.monotonic_ns()
        with cond:
            for ms in (60, 20, 40):
                due = t0 + ms * MS
                q.schedule(due, lambda due=due: out.append((due, time.monotonic_ns())))
            cond.notify_all()
        wait_until(lambda: len(out) == 3)
    finally:
        q.stop()
    assert [due for due, _ in out] == sorted(due for due, _ in out)
    for due, at in out:
        assert due <= at < due + 500 * MS
