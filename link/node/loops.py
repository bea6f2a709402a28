"""The two exchange loops of a node: accelerated (virtual time) and real time (wall clock).

Both step the module once per exchange, send its coupling signal, and record a signals row
with ``time_s = k · 10 ms`` (as the direct run) and the age of the peer's data the module used
(``AGE_COLUMN``). They return the number of exchanges done; a STOP ends them early, an abort
raises ``RunAbortedError``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol

import numpy as np

from link.coupling.stepping import AGE_COLUMN, COUPLING_COLUMNS, from_values, to_values
from link.emulation.compensation import Compensation, SmithPredictor, parse_compensation
from link.emulation.schedule import data_age_s
from link.protocol import wire as w
from sim.units import EXCHANGE_DT, EXCHANGE_NS

if TYPE_CHECKING:
    from link.coupling.stepping import Stepper
    from link.node.channel import CouplingChannel
    from link.node.control import RunState
    from link.node.inbox import AcceleratedInbox, RealtimeInbox
    from link.node.tables import TablePublisher
    from link.plan.runplan import RunPlan


class NodeRun(Protocol):
    """What a loop needs of its run (``link.node.runner.NodeRun``)."""

    role: w.Role
    plan: RunPlan
    state: RunState
    stepper: Stepper
    tables: TablePublisher
    channel: CouplingChannel
    clock: Callable[[], int]
    wall: Callable[[], int]
    sleep: Callable[[float], None]


FLUSH_RECORDS = 256
"""Accelerated: outgoing records are sent when the node must wait, or every this many."""
LATE_NS = 1_000_000
"""A real-time exchange that starts more than one model step (1 ms) after its due time is late."""


def record(run: NodeRun, k: int, age_s: float, received: float, used: float) -> None:
    got, use = COUPLING_COLUMNS[run.role]
    # time_s as the direct run: k * 0.01
    row = {
        "time_s": k * EXCHANGE_DT,
        **run.stepper.signals(),
        AGE_COLUMN[run.role]: age_s,
        got: received,
        use: used,
    }
    run.tables.signals.add(k, row)
    run.tables.publish(run.tables.signals)


def run_accelerated(run: NodeRun, inbox: AcceleratedInbox) -> int:
    """Virtual time: at exchange k use the record the schedule names, waiting until it is here.

    That is conservative synchronization: a node never uses a sample before it would have
    arrived and never misses one that would have; the result depends only on the seed. The
    exchanges whose records are all here are stepped as one block (one compiled call for the
    models); the lookahead the delay allows is used by batching outgoing records.
    """
    return _AcceleratedLoop(run, inbox).run()


class _AcceleratedLoop:
    """One accelerated run: the schedule, the compensation, the outbox and the steps."""

    def __init__(self, run: NodeRun, inbox: AcceleratedInbox) -> None:
        self.node, self.inbox = run, inbox
        self.comp, self.smith = compensation(run)
        self.outbox = Outbox(run)
        self.out_shift = 1 if run.role == w.Role.II else 0
        self.needed = inbox.schedule.needed
        self.age = data_age_s(self.needed)
        self.got = inbox.got
        self.n = run.plan.n_exchanges
        self.names = [
            "time_s",
            *run.stepper.columns,
            AGE_COLUMN[run.role],
            *COUPLING_COLUMNS[run.role],
        ]
        self.progress_timeout_ns = int(run.plan.peer_timeout_s * 1e9)

    def run(self) -> int:
        """The exchanges 0 … n−1; returns how many were done (fewer after a STOP)."""
        state, outbox, needed, got, n = (
            self.node.state,
            self.outbox,
            self.needed,
            self.got,
            self.n,
        )
        first = self.node.stepper.initial_output()
        if first is not None:  # Module II's feedback at t = 0 is record 0
            outbox.add(np.zeros(1, dtype=np.int64), *(np.array([v]) for v in to_values(first)))
        with state.cond:
            state.last_rx_ns = self.node.clock()  # the silence clock starts with the run
        k = 0
        while k < n:
            s = int(needed[k])
            if s >= 0 and not got[s]:
                self._wait_for(s)
            state.check_abort()
            if state.stop_requested:
                return k
            after = int(needed[k + 1]) if k + 1 < n else 0
            if self.smith is not None or (after >= 0 and not got[after]):
                # Lock step: nothing to look ahead (arrays only cost), or a prediction that
                # needs this module's own output of every exchange before.
                step_count = self._step_one(k, s)
            else:
                step_count = self._step_block(k)
            if len(outbox) >= FLUSH_RECORDS:
                outbox.send()
            k += step_count
        outbox.send()
        return n

    def _wait_for(self, s: int) -> None:
        """Send what is collected, then wait until record s is here (or the run ends)."""
        run, state, got = self.node, self.node.state, self.got
        self.outbox.send()
        run.tables.publish_link()
        clock = run.clock
        t_wait = clock()
        with state.cond:
            while not got[s] and not state.ended():
                state.cond.wait(0.2)
                if clock() - state.last_rx_ns > self.progress_timeout_ns:
                    state.abort_reason = (
                        f"no data from node {state.peer.name} for {run.plan.peer_timeout_s:g} s"
                    )
        state.counters.wait_s += (clock() - t_wait) / 1e9

    def _step_one(self, k: int, s: int) -> int:
        """Exchange k alone, on record s (−1: none yet); returns 1."""
        run, inbox, comp, smith = self.node, self.inbox, self.comp, self.smith
        incoming = inbox.value(s)
        received = to_values(incoming)[0]
        if smith is not None and s >= 0 and k > s:
            v, p = to_values(incoming)
            incoming = from_values(run.role, smith.speed(k, s, v), p)
        elif comp.kind == "predictor":
            a1, b1 = inbox.predicted(comp, k, *inbox.block_values(self.needed[k : k + 1]))
            incoming = from_values(run.role, float(a1[0]), float(b1[0])) if s >= 0 else incoming
        used = to_values(incoming)[0]
        a, b = to_values(run.stepper.step(incoming))
        if smith is not None:
            smith.sent(k, a, b)
        self.outbox.add_one(k + self.out_shift, a, b)
        record(run, k, float(self.age[k]), received, used)
        return 1

    def _step_block(self, k: int) -> int:
        """Exchanges k … k+m−1 in one call, all of whose records are here; returns m."""
        run, inbox, names = self.node, self.inbox, self.names
        a_got, b_got = inbox.block_values(self.needed[k : min(self.n, k + FLUSH_RECORDS)])
        a_in, b_in = inbox.predicted(self.comp, k, a_got, b_got)
        a_out, b_out, rows = run.stepper.step_block(a_in, b_in)
        steps = np.arange(k, k + len(a_in), dtype=np.int64)
        self.outbox.add(steps + self.out_shift, a_out, b_out)
        block = np.empty((len(steps), len(names)))
        block[:, 0] = steps * EXCHANGE_DT  # as the direct run: k * 0.01
        block[:, 1:-3] = rows
        block[:, -3] = self.age[steps]
        block[:, -2] = a_got
        block[:, -1] = a_in
        run.tables.signals.add_block(k, names, block)
        run.tables.publish(run.tables.signals)
        return len(a_in)


class Outbox:
    """Accelerated: outgoing records collected as arrays, sent in one message each flush."""

    def __init__(self, run: NodeRun) -> None:
        self.run = run
        self.blocks: list[np.ndarray] = []
        self.ones: list[tuple[int, int, int, float, float]] = []
        """Single records (lock step), not yet in ``blocks``."""
        self.count = 0

    def add_one(self, seq: int, a: float, b: float) -> None:
        self.ones.append((seq, seq, seq * EXCHANGE_NS, a, b))
        self.count += 1

    def _ones_to_block(self) -> None:
        if self.ones:
            self.blocks.append(np.array(self.ones, dtype=w.COUPLING_DTYPE))
            self.ones = []

    def __len__(self) -> int:
        return self.count

    def add(self, seqs: np.ndarray, a: np.ndarray, b: np.ndarray) -> None:
        self._ones_to_block()
        block = np.empty(len(seqs), dtype=w.COUPLING_DTYPE)
        block["seq"] = block["step"] = seqs
        block["sent_ns"] = seqs * EXCHANGE_NS  # virtual send time of record s: s · 10 ms
        block["a"], block["b"] = a, b
        self.blocks.append(block)
        self.count += len(block)

    def send(self) -> None:
        if not self.count:
            return
        self._ones_to_block()
        records = self.blocks[0] if len(self.blocks) == 1 else np.concatenate(self.blocks)
        self.run.channel.send_block(records)
        self.blocks, self.count = [], 0


def run_realtime(run: NodeRun, inbox: RealtimeInbox) -> int:
    """Wall-clock pacing from the injected clock; every exchange's timing is a health row."""
    state, plan, stepper, clock = run.state, run.plan, run.stepper, run.clock
    comp, smith = compensation(run)
    # Module II ticks half an exchange after Module I: demand k (sent at I's tick k) is
    # there for II's exchange k, and II's answer is there for I's tick k+1 — the same
    # order as the direct coupling and the zero-delay accelerated loop — and the two
    # nodes never compute at the same instant (no contention with the echo on the link).
    phase = EXCHANGE_NS // 2 if run.role == w.Role.II else 0
    # A dead or hung peer is seen through its lease (1 s); this catches a live peer whose
    # loop is stuck, with margin for a loaded machine.
    silence_ns = int(max(2.0, plan.peer_timeout_s / 5) * 1e9)
    start_mono = _start_realtime(run)
    out_shift = 1 if run.role == w.Role.II else 0
    prev = None
    # The bookkeeping of exchange k (health row, signals row, publishing) runs at the start
    # of tick k+1, before the module moves on: right after a put the node sleeps, so the
    # echo of that packet finds the interpreter free and its roundtrip is not inflated.
    pending: tuple[int, int, int, int, int | None, float, float, float] | None = None
    try:
        # The exchange itself stays inline, not in helpers: every call or object here is paid
        # each 10 ms tick and delays the put the peer is waiting for.
        for k in range(plan.n_exchanges):
            target = start_mono + phase + k * EXCHANGE_NS
            now = clock()
            if target > now:
                run.sleep((target - now) / 1e9)
                now = clock()
            if pending is not None:
                _book(run, *pending)
                pending = None
            with state.cond:
                if state.abort_reason is None and now - state.last_rx_ns > silence_ns:
                    state.abort_reason = (
                        f"no data from node {state.peer.name} for {silence_ns / 1e9:g} s"
                    )
                state.check_abort()
                if state.stop_requested:
                    return k
                received = to_values(inbox.latest_value)[0]
                incoming, used = inbox.predicted_latest(comp, k), inbox.latest
            if smith is not None and 0 <= used <= k:
                v, p = to_values(incoming)
                incoming = from_values(run.role, smith.speed(k + 1, used, v), p)
            value_used = to_values(incoming)[0]
            a, b = to_values(stepper.step(incoming))
            if smith is not None:
                smith.sent(k, a, b)
            sent = clock()
            run.channel.send(k, [w.CouplingRecord(k + out_shift, k, sent, a, b)])
            # Record s left its sender at the sender's tick: Module I's tick s, Module II's s−1.
            age = (k - used + 0.5) * EXCHANGE_DT if used >= 0 else np.nan
            pending = (k, target, now, clock(), prev, age, received, value_used)
            prev = now
    finally:
        if pending is not None:
            _book(run, *pending)
    return plan.n_exchanges


def _start_realtime(run: NodeRun) -> int:
    """Sleep until the common start, send Module II's record 0; the start on ``run.clock``."""
    state, clock = run.state, run.clock
    assert state.start_wall_ns is not None
    start_mono = clock() + (state.start_wall_ns - run.wall())
    if run.channel.echo_log is not None:
        run.channel.echo_log.base_ns = start_mono
    first = run.stepper.initial_output()
    wait = start_mono - clock()
    if wait > 0:
        run.sleep(wait / 1e9)
    with state.cond:
        state.last_rx_ns = clock()
    if first is not None:
        run.channel.send(0, [w.CouplingRecord(0, 0, clock(), *to_values(first))])
    return start_mono


def compensation(run: NodeRun) -> tuple[Compensation, SmithPredictor | None]:
    """The run's ``--compensation``, and Module I's Smith predictor when it is ``model``."""
    comp = parse_compensation(run.plan.compensation)
    smith = smith_predictor(run.plan) if comp.kind == "model" and run.role == w.Role.I else None
    return comp, smith


def smith_predictor(plan: RunPlan) -> SmithPredictor:
    """Module I's ``model`` compensation, with the driver's nominal vehicle."""
    return SmithPredictor.for_preset(plan.n_exchanges, plan.preset)


def _book(
    run: NodeRun,
    k: int,
    target: int,
    now: int,
    done: int,
    prev: int | None,
    age_s: float,
    received: float,
    used: float,
) -> None:
    """Real time: record exchange k (its module state is still that of exchange k)."""
    lateness = now - target
    run.tables.health.add(
        k,
        {
            "step": float(k),
            "lateness_s": lateness / 1e9,
            "period_s": (now - prev) / 1e9 if prev is not None else np.nan,
            "compute_s": (done - now) / 1e9,
            "late": float(lateness > LATE_NS),
            "overrun": float(done - target > EXCHANGE_NS),
        },
    )
    run.tables.publish(run.tables.health)
    record(run, k, age_s, received, used)
    run.tables.publish_link()
