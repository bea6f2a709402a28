"""A node's coupling channel: its inbox and, for Module I, its echo log; the publishers and
subscribers of the coupling key space ``xil/<run>/c/{demand,feedback,echo}``.

Outgoing: records (``send``), echoes of received demands (Module II). Incoming: the peer's
records into the inbox, echoes into the echo log (Module I), each message checked by the run's
guard (sealed by the peer, fresh) and each record by the run's exchange range first. Mode
differences live in the inbox and echo log classes (``link.node.inbox``), chosen once here.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import zenoh

from link.emulation.delay import LinkDraw
from link.emulation.holdqueue import HoldQueue
from link.node.control import RunState
from link.node.inbox import AcceleratedInbox, EchoLog, Inbox, RealtimeInbox
from link.node.tables import TablePublisher
from link.plan.runplan import RunPlan
from link.protocol import keys
from link.protocol import wire as w
from link.protocol.guard import SealedPublisher, SealedSession, safe_callback


class CouplingChannel:
    def __init__(
        self,
        session: SealedSession,
        plan: RunPlan,
        state: RunState,
        draw: LinkDraw,
        tables: TablePublisher,
        *,
        clock: Callable[[], int],
        next_seq: Callable[[], int],
    ) -> None:
        self.session = session
        self.plan = plan
        self.state = state
        self.role = state.role
        self.clock = clock
        self.next_seq = next_seq
        n, emulate = plan.n_exchanges, plan.emulate
        self.queue: HoldQueue | None = None
        self.inbox: Inbox
        if plan.mode == "accelerated":
            self.inbox = AcceleratedInbox(state, draw, n, emulate)
        else:
            self.queue = HoldQueue(state.cond, clock, self._publish_pending_echoes)
            self.inbox = RealtimeInbox(state, draw, n, emulate, self.queue, clock)
        self.echo_log = (
            EchoLog(state, draw, n, emulate, tables, queue=self.queue, clock=clock)
            if self.role == w.Role.I
            else None
        )
        self._kind_out = w.Kind.DEMAND if self.role == w.Role.I else w.Kind.FEEDBACK
        self._kind_in = w.Kind.FEEDBACK if self.role == w.Role.I else w.Kind.DEMAND
        self._peer = w.Sender.II if self.role == w.Role.I else w.Sender.I
        self._declared: list[zenoh.Subscriber | SealedPublisher] = []

    def open(self) -> None:
        """Declare the publishers and subscribers (before READY)."""
        rid, s = self.plan.run_id, self.session
        out_key, in_key = (
            ("demand", "feedback") if self.role == w.Role.I else ("feedback", "demand")
        )

        # BLOCK, not DROP: the accelerated loop is deterministic only if nothing is dropped.
        # Default priority, no express: REAL_TIME + express was no faster here (bench_link_rtt).
        def publisher(key: str) -> SealedPublisher:
            return s.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)

        self._out = publisher(keys.coupling(rid, out_key))
        self._echo = publisher(keys.coupling(rid, "echo"))
        bad = self.state.count_bad
        self._declared = [
            self._out,
            self._echo,
            s.declare_subscriber(keys.coupling(rid, in_key), safe_callback(self._on_coupling, bad)),
        ]
        if self.echo_log is not None:
            on_echo = safe_callback(self._on_echo, bad)
            self._declared.append(s.declare_subscriber(keys.coupling(rid, "echo"), on_echo))

    def close(self) -> None:
        if self.queue is not None:
            self.queue.stop()
        for item in self._declared:
            item.undeclare()
        self._declared = []

    # ------------------------------------------------------------ outgoing

    def send(self, step: int, records: list[w.CouplingRecord]) -> None:
        """Records in messages of at most ``MAX_RECORDS`` (accelerated batches many)."""
        for i in range(0, len(records), w.MAX_RECORDS):
            chunk = records[i : i + w.MAX_RECORDS]
            self._out.put(
                w.encode_coupling(
                    self._kind_out, self.plan.run_id, self.next_seq(), step, self.clock(), chunk
                )
            )

    def send_block(self, records: np.ndarray) -> None:
        """Records held as ``wire.COUPLING_DTYPE`` (accelerated), the same messages as ``send``."""
        for i in range(0, len(records), w.MAX_RECORDS):
            chunk = records[i : i + w.MAX_RECORDS]
            step = int(chunk["step"][-1])
            self._out.put(
                w.encode_coupling_block(
                    self._kind_out, self.plan.run_id, self.next_seq(), step, self.clock(), chunk
                )
            )

    def _publish_echo(self, echoes: list[w.EchoRecord]) -> None:
        self._echo.put(w.encode_echo(self.plan.run_id, self.next_seq(), 0, self.clock(), echoes))

    def _publish_pending_echoes(self) -> None:
        with self.state.cond:
            echoes = self.inbox.take_echoes()
        if echoes:
            self._publish_echo(echoes)

    # ------------------------------------------------------------ incoming (Zenoh's thread)

    def _on_coupling(self, sample: zenoh.Sample) -> None:
        msg = self.state.decode(sample, (self._peer,))
        if msg is None:
            return
        if msg.header.kind != self._kind_in:
            self.state.count_bad("unexpected")
            return
        records = self._in_range(msg.body, len(self.inbox.got))
        if not records:
            return
        now = self.clock()
        with self.state.cond:
            self.state.last_rx_ns = now
            self.inbox.accept(records, now)
            echoes = self.inbox.take_echoes()
            self.state.cond.notify_all()
        if echoes:
            self._publish_echo(echoes)

    def _on_echo(self, sample: zenoh.Sample) -> None:
        msg = self.state.decode(sample, (w.Sender.II,))
        if msg is None:
            return
        if msg.header.kind != w.Kind.ECHO or self.echo_log is None:
            self.state.count_bad("unexpected")
            return
        echoes = self._in_range(msg.body, self.plan.n_exchanges)
        if not echoes:
            return
        now = self.clock()
        with self.state.cond:
            self.state.last_rx_ns = now
            self.echo_log.accept(echoes, now)
            self.state.cond.notify_all()

    def _in_range(self, records: list[w.R], n: int) -> list[w.R]:
        """The records whose sequence number is one of the run's (0 .. n−1); the rest counted."""
        ok = [r for r in records if 0 <= r.seq < n]
        if len(ok) < len(records):
            self.state.count_bad("out_of_range", len(records) - len(ok))
        return ok

    # ------------------------------------------------------------ the end

    def in_flight_done(self) -> bool:
        """Everything the peer sent that will arrive has (called with ``cond`` held)."""
        if self.inbox.in_flight():
            return False
        if self.echo_log is None:  # Module II: every demand is here
            return bool(self.inbox.got.all())
        return self.state.counters.echoes >= self.echo_log.expected()

    def max_delay_ns(self, draw: LinkDraw) -> int:
        """The longest a packet still in flight may take (its echo too, for Module I)."""
        if not self.plan.emulate:
            return 0
        out = int(self.inbox.delay_ns.max(initial=0))
        if self.role == w.Role.I:
            n = len(draw.forward_ns)
            out = max(out, int((draw.forward_ns + draw.echo_back_ns[:n]).max(initial=0)))
        return out
