"""What a node receives from its peer: coupling records (both nodes) and echoes (Module I).

Every record is checked (sequence in range, not seen before) and counted; the emulated link
drops the packets its draw marks lost. Then the two time modes differ in when a record counts
as arrived:

* ``AcceleratedInbox`` — virtual time: a record is stored at once; the loop's ``Schedule``
  says at which exchange it is usable. Module II echoes each demand with its virtual arrival
  time (sent + drawn delay).
* ``RealtimeInbox`` — wall time: a record is held in the ``HoldQueue`` for its drawn delay and
  then delivered; the newest by sequence wins. Module II echoes it at delivery. On an in-order
  link model a record is never delivered before the one received before it (FIFO).

Module I measures each demand's roundtrip from its echo (``EchoLog``), the paper's Table 9.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np

from link.coupling.stepping import FLOORS, INITIAL_INCOMING, Coupling, from_values, to_values
from link.emulation.compensation import Compensation, predict_block
from link.emulation.delay import LinkDraw
from link.emulation.holdqueue import HoldQueue
from link.emulation.schedule import Schedule
from link.node.control import RunState
from link.node.tables import TablePublisher
from link.protocol import wire as w


class Inbox:
    """Coupling records from the peer; ``accept`` runs in Zenoh's thread with ``cond`` held."""

    def __init__(self, state: RunState, draw: LinkDraw, n_exchanges: int, emulate: bool) -> None:
        self.state = state
        self.role = state.role
        if self.role == w.Role.I:  # feedback records 0 .. n (record 0: Module II at t = 0)
            self.delay_ns, self.lost = draw.backward_ns, draw.lost_backward
            n_in = n_exchanges + 1
        else:
            self.delay_ns, self.lost = draw.forward_ns, draw.lost_forward
            n_in = n_exchanges
        self.emulate = emulate
        self.got = np.zeros(n_in, dtype=bool)
        self.pending_echoes: list[w.EchoRecord] = []
        """Module II: echoes to publish (outside the lock)."""

    def accept(self, records: list[w.CouplingRecord], now_ns: int) -> None:
        counters = self.state.counters
        for r in records:
            s = r.seq
            if not 0 <= s < len(self.got):
                counters.bad_messages += 1
                continue
            if self.got[s]:
                counters.duplicates += 1
                continue
            counters.received += 1
            if not (self.emulate and self.lost[s]):
                self._arrived(r, now_ns)
            else:
                counters.lost_emulated += 1
            # Marked last: the loop reads a record's values once it sees it marked, unlocked.
            self.got[s] = True

    def take_echoes(self) -> list[w.EchoRecord]:
        echoes, self.pending_echoes = self.pending_echoes, []
        return echoes

    def _arrived(self, r: w.CouplingRecord, now_ns: int) -> None:
        raise NotImplementedError

    def in_flight(self) -> bool:
        """Records still held back (only a real-time inbox holds any)."""
        return False


class AcceleratedInbox(Inbox):
    def __init__(self, state: RunState, draw: LinkDraw, n_exchanges: int, emulate: bool) -> None:
        super().__init__(state, draw, n_exchanges, emulate)
        self.a = np.zeros(len(self.got))
        self.b = np.zeros(len(self.got))
        self.schedule = Schedule.build(
            self.delay_ns[: len(self.got)], self.lost[: len(self.got)], n_exchanges
        )

    def _arrived(self, r: w.CouplingRecord, now_ns: int) -> None:
        self.a[r.seq], self.b[r.seq] = r.a, r.b
        if self.role == w.Role.II:
            flags = w.FLAG_LATE if self.schedule.late[r.seq] else 0
            arrival = r.sent_ns + int(self.delay_ns[r.seq])
            self.pending_echoes.append(w.EchoRecord(r.seq, r.sent_ns, arrival, flags))

    def block_values(self, needed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The incoming values of the leading exchanges of ``needed`` whose records are here
        (at least the first, which the caller waited for); −1: the peer's initial state."""
        first_missing = np.flatnonzero((needed >= 0) & ~self.got[np.maximum(needed, 0)])
        m = int(first_missing[0]) if len(first_missing) else len(needed)
        idx = needed[: max(m, 1)]
        a0, b0 = to_values(INITIAL_INCOMING[self.role])
        with self.state.cond:  # a record's values are stored after it is marked received
            a = np.where(idx >= 0, self.a[np.maximum(idx, 0)], a0)
            b = np.where(idx >= 0, self.b[np.maximum(idx, 0)], b0)
        return a, b

    def value(self, s: int) -> Coupling:
        """Record ``s`` as the receiver's coupling signal (−1: the peer's initial state)."""
        if s < 0:
            return INITIAL_INCOMING[self.role]
        return from_values(self.role, float(self.a[s]), float(self.b[s]))

    def predicted(
        self, comp: Compensation, k0: int, a: np.ndarray, b: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The block's incoming values (``block_values`` from exchange ``k0``) through the
        predictor (``link.emulation.compensation``); unchanged for any other compensation."""
        if comp.kind != "predictor":
            return a, b
        ks = np.arange(k0, k0 + len(a), dtype=np.int64)
        need = self.schedule.needed[k0 : k0 + len(a)]
        usable, got = self.schedule.usable, self.got
        floor_a, floor_b = FLOORS[self.role]
        with self.state.cond:
            pa = predict_block(comp, ks, need, self.a, usable, got, floor=floor_a)
            pb = predict_block(comp, ks, need, self.b, usable, got, floor=floor_b)
        first = need >= 0  # before the first record: the peer's initial state, as given
        return np.where(first, pa, a), np.where(first, pb, b)


class RealtimeInbox(Inbox):
    def __init__(
        self,
        state: RunState,
        draw: LinkDraw,
        n_exchanges: int,
        emulate: bool,
        queue: HoldQueue,
        clock: Callable[[], int],
    ) -> None:
        super().__init__(state, draw, n_exchanges, emulate)
        self.queue = queue
        self.clock = clock
        self.latest = -1
        self.latest_value: Coupling = INITIAL_INCOMING[self.role]
        """The newest delivered record's signal: what the loop uses at its next tick."""
        self.a = np.zeros(len(self.got))
        self.b = np.zeros(len(self.got))
        self.delivered = np.zeros(len(self.got), dtype=bool)
        """Records delivered so far, with their values (the predictor's history)."""
        self.fifo = FifoDue(draw.in_order)

    def _arrived(self, r: w.CouplingRecord, now_ns: int) -> None:
        d = int(self.delay_ns[r.seq]) if self.emulate else 0
        if d <= 0:  # no emulated delay: deliver (and echo) from this thread
            self._deliver(r)
        else:
            self.queue.schedule(self.fifo.due(now_ns + d), functools.partial(self._deliver, r))

    def _deliver(self, r: w.CouplingRecord) -> None:
        """Record ``r`` is due; newest by sequence wins (called with ``cond`` held)."""
        flags = 0
        self.a[r.seq], self.b[r.seq] = r.a, r.b
        self.delivered[r.seq] = True
        if r.seq > self.latest:
            self.latest = r.seq
            self.latest_value = from_values(self.role, r.a, r.b)
        else:
            self.state.counters.late += 1
            flags = w.FLAG_LATE
        if self.role == w.Role.II:
            self.pending_echoes.append(w.EchoRecord(r.seq, r.sent_ns, self.clock(), flags))

    def in_flight(self) -> bool:
        return len(self.queue) > 0

    def predicted_latest(self, comp: Compensation, k: int) -> Coupling:
        """The newest delivered record through the predictor at tick k (call with ``cond``):
        extrapolated over its age, (k − s + ½)·10 ms (``link.node.loops.AGE_COLUMN``), along the
        slope to the record ``window`` before it, if that one was delivered (else: hold)."""
        s = self.latest
        j = s - comp.window
        if comp.kind != "predictor" or j < 0 or not self.delivered[j]:
            return self.latest_value
        gain = (k - s + 0.5) / (s - j)  # age / span
        a = self.a[s] + gain * (self.a[s] - self.a[j])
        b = self.b[s] + gain * (self.b[s] - self.b[j])
        floor_a, floor_b = FLOORS[self.role]
        a = max(a, floor_a) if floor_a is not None else a
        b = max(b, floor_b) if floor_b is not None else b
        return from_values(self.role, float(a), float(b))


class FifoDue:
    """Real time, in-order link model: a packet is due no earlier than the one before it."""

    def __init__(self, in_order: bool) -> None:
        self.in_order = in_order
        self.last_ns = 0

    def due(self, due_ns: int) -> int:
        if self.in_order:
            due_ns = max(due_ns, self.last_ns)
            self.last_ns = due_ns
        return due_ns


class EchoLog:
    """Module I: the echo of each demand, as a link row (seq, sent, received, roundtrip, late).

    Accelerated: the echo arrives at its virtual send time + the drawn echo delay. Real time: it
    is held for the drawn delay (``queue``) and arrives when delivered.
    """

    def __init__(
        self,
        state: RunState,
        draw: LinkDraw,
        n_exchanges: int,
        emulate: bool,
        tables: TablePublisher,
        *,
        queue: HoldQueue | None,
        clock: Callable[[], int],
    ) -> None:
        self.state = state
        self.draw = draw
        self.n = n_exchanges
        self.emulate = emulate
        self.tables = tables
        self.queue = queue
        self.clock = clock
        self.base_ns = 0
        """Subtracted from the times in the link table (real time: the run's start)."""
        self.fifo = FifoDue(draw.in_order)

    def accept(self, echoes: list[w.EchoRecord], now_ns: int) -> None:
        """Called in Zenoh's thread with ``cond`` held."""
        for e in echoes:
            s = e.seq
            if not 0 <= s < self.n:
                self.state.counters.bad_messages += 1
                continue
            if self.emulate and self.draw.lost_backward[s]:
                continue
            d = int(self.draw.echo_back_ns[s]) if self.emulate else 0
            if self.queue is None:
                self._arrived(e, e.echo_sent_ns + d)
            elif d <= 0:
                self._arrived(e, now_ns)
            else:
                due = self.fifo.due(now_ns + d)
                self.queue.schedule(due, functools.partial(self._arrived_now, e))

    def expected(self) -> int:
        """Echoes that will come back: every demand but those the emulated link drops."""
        if not self.emulate:
            return self.n
        lost = self.draw.lost_forward[: self.n] | self.draw.lost_backward[: self.n]
        return self.n - int(lost.sum())

    def _arrived_now(self, e: w.EchoRecord) -> None:
        self._arrived(e, self.clock())

    def _arrived(self, e: w.EchoRecord, arrival_ns: int) -> None:
        self.state.counters.echoes += 1
        base = self.base_ns
        self.tables.add_link_row(
            e.seq,
            {
                "seq": float(e.seq),
                "sent_s": (e.orig_sent_ns - base) / 1e9,
                "received_s": (arrival_ns - base) / 1e9,
                "rtt_s": (arrival_ns - e.orig_sent_ns) / 1e9,
                "late": float(bool(e.flags & w.FLAG_LATE)),
            },
        )
