"""What a node receives (``link.node.inbox``): every coupling record counted once, lost ones never
stored, the accelerated inbox's virtual arrivals and schedule, the real-time inbox's hold queue
(newest by sequence wins; in order on an in-order link), the predictor hooks, and Module I's
echo log."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any, cast

import numpy as np
import pytest

from link.coupling.stepping import INITIAL_INCOMING, from_values
from link.emulation.compensation import Compensation
from link.emulation.delay import LinkDraw
from link.emulation.holdqueue import HoldQueue
from link.node.control import RunState
from link.node.inbox import AcceleratedInbox, EchoLog, FifoDue, RealtimeInbox
from link.node.tables import TablePublisher
from link.protocol import wire as w
from sim.units import EXCHANGE_NS

MS = 1_000_000
N = 6


def make_draw(
    fwd_ms: list[float] | None = None,
    back_ms: list[float] | None = None,
    lost_fwd: tuple[int, ...] = (),
    lost_back: tuple[int, ...] = (),
    in_order: bool = False,
) -> LinkDraw:
    """A node's draw: N + 1 entries per direction (feedback records 0 .. N)."""

    def ns(ms: list[float] | None) -> np.ndarray:
        out = np.zeros(N + 1, dtype=np.int64)
        if ms is not None:
            out[: len(ms)] = np.asarray(ms) * MS
        return out

    def mask(idx: tuple[int, ...]) -> np.ndarray:
        m = np.zeros(N + 1, dtype=bool)
        m[list(idx)] = True
        return m

    return LinkDraw(ns(fwd_ms), ns(back_ms), mask(lost_fwd), mask(lost_back), in_order=in_order)


def rec(s: int, a: float | None = None, b: float = 0.0) -> w.CouplingRecord:
    return w.CouplingRecord(s, s, s * EXCHANGE_NS, float(s) if a is None else a, b)


def state(role: w.Role, clock: Callable[[], int] = lambda: 0) -> RunState:
    return RunState("r-inbox", role, clock, w.WireKey.fresh())


def accel(role: w.Role = w.Role.II, emulate: bool = True, **draw: Any) -> AcceleratedInbox:
    return AcceleratedInbox(state(role), make_draw(**draw), N, emulate)


# ------------------------------------------------------------ accelerated


def test_each_record_is_counted_once_and_the_first_copy_kept():
    inbox = accel()
    inbox.accept([rec(0, 1.0), rec(1, 2.0)], 0)
    inbox.accept([rec(1, 99.0), rec(0, 99.0), rec(N), rec(N + 7)], 0)
    c = inbox.state.counters
    assert (c.received, c.duplicates, c.bad_messages) == (2, 2, 2)
    assert list(inbox.got) == [True, True] + [False] * (N - 2)
    assert inbox.value(1) == from_values(w.Role.II, 2.0, 0.0)  # not the duplicate's 99
    assert [e.seq for e in inbox.take_echoes()] == [0, 1]  # one echo per record
    assert inbox.take_echoes() == []
    assert inbox.value(-1) == INITIAL_INCOMING[w.Role.II]
    assert not inbox.in_flight()


def test_a_record_the_emulated_link_drops_is_counted_never_used():
    inbox = accel(lost_fwd=(2,))
    inbox.accept([rec(s, 10.0 + s) for s in range(4)], 0)
    c = inbox.state.counters
    assert (c.received, c.lost_emulated) == (4, 1)
    assert inbox.got[2] and inbox.a[2] == 0.0  # marked (no wait for it), value not stored
    assert [e.seq for e in inbox.take_echoes()] == [0, 1, 3]
    assert 2 not in inbox.schedule.needed
    # Without emulation (a real network is the link) the draw's losses do not apply.
    real = accel(emulate=False, lost_fwd=(2,))
    real.accept([rec(2, 12.0)], 0)
    assert real.a[2] == 12.0 and real.state.counters.lost_emulated == 0


def test_echoes_carry_the_virtual_arrival_and_an_overtaken_record_is_late():
    inbox = accel(fwd_ms=[35, 0, 5, 0, 0, 0])  # record 0 arrives after 1 and 2
    inbox.accept([rec(s) for s in range(N)], 0)
    echoes = {e.seq: e for e in inbox.take_echoes()}
    assert echoes[0].echo_sent_ns == 35 * MS
    assert echoes[2].echo_sent_ns == 2 * EXCHANGE_NS + 5 * MS
    assert [s for s, e in echoes.items() if e.flags & w.FLAG_LATE] == [0]
    needed = inbox.schedule.needed
    # Never an older record than one already used; record 0 never (a newer one came first).
    assert np.all(np.diff(needed) >= 0) and 0 not in needed
    assert list(needed) == [-1, 1, 1, 3, 4, 5]  # 2 is usable at 3 (ceil), with 3 itself


def test_block_values_stop_before_the_first_record_not_here():
    inbox = accel()
    inbox.accept([rec(0, 5.0, 1.0), rec(1, 6.0, 2.0), rec(3, 8.0, 4.0)], 0)
    a, b = inbox.block_values(np.array([-1, 0, 1, 2, 3]))
    assert list(a) == [0.0, 5.0, 6.0] and list(b) == [0.0, 1.0, 2.0]  # −1: initial state
    a, _ = inbox.block_values(np.array([3, 3]))
    assert list(a) == [8.0, 8.0]


def test_module_i_takes_feedback_records_0_to_n_on_the_backward_delays():
    inbox = accel(w.Role.I, fwd_ms=[90] * N, back_ms=[0, 25])
    assert len(inbox.got) == N + 1
    inbox.accept([rec(N, 3.0, 4.0)], 0)
    assert inbox.got[N] and inbox.state.counters.bad_messages == 0
    assert inbox.value(N) == from_values(w.Role.I, 3.0, 4.0)
    assert list(inbox.schedule.usable[:3]) == [0, 1 + 3, 2]  # 25 ms: three exchanges on
    assert inbox.take_echoes() == []  # only Module II echoes


def ramp_inbox(missing: tuple[int, ...] = ()) -> AcceleratedInbox:
    """Demands a = s, b = 10 − 3s, 20 ms late: exchange k uses record k − 2."""
    inbox = accel(fwd_ms=[20] * N)
    inbox.accept([rec(s, float(s), 10.0 - 3 * s) for s in range(N) if s not in missing], 0)
    return inbox


def test_the_predictor_extrapolates_causally_and_clips_at_the_floor():
    inbox = ramp_inbox()
    comp = Compensation("predictor", 0.02)  # slope over 2 exchanges
    a, b = inbox.block_values(inbox.schedule.needed)
    pa, pb = inbox.predicted(comp, 0, a, b)
    # k < 2: the initial state as given; k = 2, 3: no record 2 back yet, hold; then the ramp.
    assert list(pa) == pytest.approx([0, 0, 0, 1, 4, 5])
    assert list(pb) == pytest.approx([0, 0, 10, 7, 0, 0])  # brake force: clipped at 0, not < 0
    none = Compensation("none")
    assert inbox.predicted(none, 0, a, b) == (a, b)


def test_the_predictor_holds_where_the_slopes_base_never_arrived():
    inbox = ramp_inbox(missing=(1,))
    comp = Compensation("predictor", 0.02)
    needed = inbox.schedule.needed  # k = 5 uses record 3, whose base is record 1
    a, b = inbox.block_values(needed[4:])
    pa, _ = inbox.predicted(comp, 4, a, b)
    assert list(pa) == pytest.approx([4.0, 3.0])  # k = 4 extrapolates from 0; k = 5 holds


# ------------------------------------------------------------ real time


class Clock:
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


class Realtime:
    """Module II's real-time inbox and its started hold queue, on a manual clock."""

    def __init__(self, emulate: bool = True, **draw: Any) -> None:
        self.clock = Clock()
        self.state = state(w.Role.II, self.clock)
        self.queue = HoldQueue(self.state.cond, self.clock)
        self.inbox = RealtimeInbox(
            self.state, make_draw(**draw), N, emulate, self.queue, self.clock
        )
        self.queue.start()

    def accept(self, records: list[w.CouplingRecord]) -> None:
        with self.state.cond:
            self.inbox.accept(records, self.clock.now)

    def advance(self, ms: int, delivered: int) -> None:
        """Move the clock to ``ms`` and wait until ``delivered`` records are."""
        with self.state.cond:
            self.clock.now = ms * MS
            self.state.cond.notify_all()
        wait_until(lambda: int(self.inbox.delivered.sum()) == delivered)

    def echoes(self) -> list[tuple[int, int, int]]:
        with self.state.cond:
            return [(e.seq, e.echo_sent_ns // MS, e.flags) for e in self.inbox.take_echoes()]


@pytest.fixture
def rt_factory() -> Iterator[Callable[..., Realtime]]:
    made: list[Realtime] = []

    def make(**kw: Any) -> Realtime:
        made.append(Realtime(**kw))
        return made[-1]

    yield make
    for r in made:
        r.queue.stop()


def test_without_emulated_delay_a_record_is_delivered_at_once(rt_factory):
    rt = rt_factory(emulate=False, fwd_ms=[500] * N)
    rt.clock.now = 7 * MS
    rt.accept([rec(0, 1.0), rec(1, 2.0)])
    assert rt.inbox.latest == 1 and not rt.inbox.in_flight()
    assert rt.inbox.latest_value == from_values(w.Role.II, 2.0, 0.0)
    assert rt.echoes() == [(0, 7, 0), (1, 7, 0)]


def test_a_held_record_waits_its_delay_and_an_older_one_never_replaces_a_newer(rt_factory):
    rt = rt_factory(fwd_ms=[50, 10])
    rt.accept([rec(0, 1.0), rec(1, 2.0)])
    assert rt.inbox.latest == -1 and rt.inbox.in_flight()
    assert rt.inbox.latest_value == INITIAL_INCOMING[w.Role.II]
    rt.advance(9, delivered=0)
    time.sleep(0.06)
    assert rt.inbox.latest == -1  # not a tick early
    rt.advance(10, delivered=1)
    assert rt.inbox.latest == 1
    rt.advance(50, delivered=2)
    assert rt.inbox.latest == 1 and rt.inbox.latest_value == from_values(w.Role.II, 2.0, 0.0)
    assert rt.state.counters.late == 1 and not rt.inbox.in_flight()
    assert rt.echoes() == [(1, 10, 0), (0, 50, w.FLAG_LATE)]
    assert rt.inbox.a[0] == 1.0  # kept as the predictor's history


def test_on_an_in_order_link_a_record_is_not_due_before_the_one_before_it(rt_factory):
    rt = rt_factory(fwd_ms=[50, 10], in_order=True)
    rt.accept([rec(0), rec(1)])
    rt.advance(10, delivered=0)
    time.sleep(0.06)
    assert rt.inbox.latest == -1
    rt.advance(50, delivered=2)
    assert rt.inbox.latest == 1 and rt.state.counters.late == 0
    assert [seq for seq, _, _ in rt.echoes()] == [0, 1]


def test_fifo_due_never_goes_back_on_an_in_order_link():
    fifo, free = FifoDue(True), FifoDue(False)
    assert [fifo.due(t) for t in (50, 10, 70, 60)] == [50, 50, 70, 70]
    assert [free.due(t) for t in (50, 10, 70, 60)] == [50, 10, 70, 60]


def test_predicted_latest_extrapolates_the_newest_record_over_its_age(rt_factory):
    rt = rt_factory(emulate=False)
    comp = Compensation("predictor", 0.02)
    rt.accept([rec(s, float(s), 10.0 - 3 * s) for s in (0, 2, 3)])
    with rt.state.cond:
        # Newest 3; its base 1 never came: hold.
        assert rt.inbox.predicted_latest(comp, 5) == rt.inbox.latest_value
        rt.inbox.accept([rec(5, 5.0, -5.0)], 0)
        # Newest 5, base 3: (5 − 3 + ½)/2 = 1.25 spans on at k = 5 + 2 → a = 5 + 1.25·2.
        got = rt.inbox.predicted_latest(comp, 7)
        none = rt.inbox.predicted_latest(Compensation("none"), 7)
    assert got == from_values(w.Role.II, 7.5, 0.0)  # b = −5 − 1.25·6 clipped at 0
    assert none == rt.inbox.latest_value


# ------------------------------------------------------------ echo log (Module I)


def echo_log(queue: HoldQueue | None, clock: Callable[[], int], **draw: Any) -> EchoLog:
    st = state(w.Role.I, clock)
    tables = TablePublisher(
        cast(Any, None), "r-inbox", w.Role.I, 100, clock=clock, next_seq=lambda: 1
    )  # rows are only added here, never published: no session needed
    return EchoLog(st, make_draw(**draw), N, True, tables, queue=queue, clock=clock)


def link_rows(log: EchoLog) -> dict[str, list[float]]:
    batch = log.tables.link.take()
    assert batch is not None
    return {k: list(v) for k, v in batch.columns.items()}


def test_accelerated_echo_arrives_at_its_virtual_time():
    log = echo_log(None, lambda: 0, fwd_ms=[0, 0, 5], back_ms=[0, 0, 7], lost_back=(1,))
    sent = 2 * EXCHANGE_NS
    log.accept([w.EchoRecord(2, sent, sent + 5 * MS, w.FLAG_LATE)], 0)
    log.accept([w.EchoRecord(1, 0, 0, 0), w.EchoRecord(N, 0, 0, 0)], 0)
    rows = link_rows(log)
    assert rows["seq"] == [2.0] and rows["late"] == [1.0]
    assert rows["rtt_s"] == pytest.approx([0.012])  # 5 ms there, 7 ms back
    c = log.state.counters
    assert (c.echoes, c.bad_messages) == (1, 1)  # 1 dropped by the draw; N outside the run
    assert log.expected() == N - 1


def test_realtime_echo_is_held_for_its_delay_and_timed_at_delivery():
    clock = Clock()
    log = echo_log(None, clock, back_ms=[30])
    queue = HoldQueue(log.state.cond, clock)  # on the log's own condition, as a node has it
    log.queue = queue
    log.base_ns = 100 * MS
    queue.start()
    try:
        clock.now = 110 * MS
        with log.state.cond:
            log.accept([w.EchoRecord(0, 105 * MS, 108 * MS, 0)], clock.now)
        assert log.state.counters.echoes == 0 and len(queue) == 1
        with log.state.cond:
            clock.now = 140 * MS
            log.state.cond.notify_all()
        wait_until(lambda: log.state.counters.echoes == 1)
    finally:
        queue.stop()
    rows = link_rows(log)
    assert rows["sent_s"] == pytest.approx([0.005]) and rows["received_s"] == pytest.approx([0.04])
    assert rows["rtt_s"] == pytest.approx([0.035])
