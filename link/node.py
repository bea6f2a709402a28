"""The node runner: one module (Module I or Module II) in its own process, coupled over Zenoh.

Life of a node: open a session, show presence (liveliness ``xil/alive/node/<role>``), wait for
the controller's HELLO with the run setup, build the module, declare the run's subscribers and
a run token, wait for the peer's run token, say READY, wait for START (a common start time),
run the exchanges, publish DONE, and leave on the controller's STOP.

Two clocks:

* **accelerated** — virtual time. Exchange k is at t = k·10 ms. A coupling record of exchange s
  is sent at s·10 ms and arrives at s·10 ms + d(s), d drawn by the *receiver* from the seeded
  link model, so it becomes usable at exchange ``k_min(s) = s + ceil(d(s)/10 ms)``. At exchange
  k a module uses the newest record (by sequence) with ``k_min ≤ k`` — known in advance from the
  draw — and blocks until that record has been received. That is conservative synchronization:
  a node never uses a sample before it would have arrived and never misses one that would have;
  the result depends only on the seed, never on process timing. The lookahead the delay
  allows is used by batching: outgoing records are sent when the node must wait (or every 256).
  With zero delay this is a lock-step roundtrip per exchange.
* **realtime** — wall-clock pacing from an injected clock; the emulated delay (if any) is
  applied in wall time by the receiver, which holds each packet until it is due; every
  exchange's timing is kept as a health row.

Every demand record is echoed by Module II at the moment it is delivered, so Module I measures
the roundtrip of every packet (the paper's Table 9). Malformed or foreign messages are counted
and dropped; older-than-newest packets are counted as late, repeated ones as duplicates.
"""

from __future__ import annotations

import functools
import heapq
import itertools
import os
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import zenoh

from link import keys
from link import wire as w
from link.delay import LinkDraw, NoDelay, parse_link_spec
from link.session import SessionOptions, open_session
from link.setup import EXCHANGE_NS, RunSetup
from sim.errors import LinkError, RunAbortedError, XilbenchError

if TYPE_CHECKING:
    from link.bench import BenchOptions

DT_NS = EXCHANGE_NS
EXCHANGE_S = 0.01
"""Exchange period [s]; sample times are ``k * EXCHANGE_S`` exactly as in the direct run."""
LATE_NS = 1_000_000
"""A real-time exchange that starts more than one model step (1 ms) after its due time is late."""
FLUSH_RECORDS = 256


class Stepper(Protocol):
    """One module behind the node: ``step`` takes the peer's newest coupling values."""

    def initial_output(self) -> tuple[float, float] | None: ...

    def step(self, incoming: tuple[float, float]) -> tuple[float, float]: ...

    def signals(self) -> dict[str, float]: ...


class _SimI:
    def __init__(self, setup: RunSetup) -> None:
        from sim.coupling import VehicleFeedback
        from sim.cycles import load_cycle
        from sim.modules import ModuleI
        from sim.presets import load_preset

        self._fb = VehicleFeedback
        duration = (setup.n_exchanges - 1) * EXCHANGE_NS / 1e9
        self.m = ModuleI(load_preset(setup.preset), load_cycle(setup.cycle), duration)

    def initial_output(self) -> tuple[float, float] | None:
        return None

    def step(self, incoming: tuple[float, float]) -> tuple[float, float]:
        d = self.m.advance(self._fb(*incoming))
        return d.wheel_torque_nm, d.brake_force_n

    def signals(self) -> dict[str, float]:
        return dict(self.m.signals())


class _SimII:
    def __init__(self, setup: RunSetup) -> None:
        from sim.coupling import TorqueDemand
        from sim.modules import ModelDrivetrain, ModuleII
        from sim.presets import load_preset

        self._dem = TorqueDemand
        preset = load_preset(setup.preset)
        self.m = ModuleII(preset, drivetrain=ModelDrivetrain(preset))

    def initial_output(self) -> tuple[float, float] | None:
        fb = self.m.feedback()
        return fb.vehicle_speed_mps, fb.motor_power_w

    def step(self, incoming: tuple[float, float]) -> tuple[float, float]:
        fb = self.m.advance(self._dem(*incoming))
        return fb.vehicle_speed_mps, fb.motor_power_w

    def signals(self) -> dict[str, float]:
        return dict(self.m.signals())


def build_stepper(
    role: w.Role,
    setup: RunSetup,
    *,
    bench: BenchOptions | None = None,
    warmup: bool = False,
    log: Callable[[str], None] = lambda text: None,
) -> Stepper:
    """The module of ``role``; ``warmup``: a throwaway one (never the bench, only the models)."""
    if setup.model == "toy":
        from link.toy import ToyI, ToyII

        return ToyI() if role == w.Role.I else ToyII()
    if role == w.Role.I:
        return _SimI(setup)
    if setup.drivetrain == "bench" and not warmup:
        from link.bench import BenchII

        return BenchII(setup.preset, bench_options(setup, bench), log=log)
    return _SimII(setup)


def bench_options(setup: RunSetup, local: BenchOptions | None) -> BenchOptions:
    """The node's own CAN options (``xilbench node II --can-...``) beat the run setup's."""
    from pathlib import Path

    from link.bench import BenchOptions

    log = Path(setup.can_log) if setup.can_log else None
    if local is not None and local.can_interface is not None:
        return BenchOptions(
            local.can_interface, local.can_channel, local.can_bitrate, local.can_log or log
        )
    return BenchOptions(
        setup.can_interface,
        setup.can_channel,
        setup.can_bitrate,
        local.can_log if local is not None and local.can_log else log,
    )


# Until the peer's first packet arrives a module holds the peer's initial state: the vehicle
# at rest (Module I) and no torque demanded (Module II).
INITIAL_INCOMING = (0.0, 0.0)


def usable_from(delay_ns: np.ndarray) -> np.ndarray:
    """First exchange at which record s (sent at s·10 ms) has arrived: s + ceil(d/10 ms)."""
    s = np.arange(len(delay_ns), dtype=np.int64)
    return s + (delay_ns + DT_NS - 1) // DT_NS


def newest_usable(k_min: np.ndarray, lost: np.ndarray, n_steps: int) -> np.ndarray:
    """For each exchange k < n_steps: the newest record s with ``k_min[s] ≤ k`` (−1: none)."""
    best = np.full(n_steps, -1, dtype=np.int64)
    s = np.arange(len(k_min), dtype=np.int64)
    ok = ~lost & (k_min < n_steps)
    np.maximum.at(best, k_min[ok], s[ok])
    return np.maximum.accumulate(best)


@dataclass
class Counters:
    bad_messages: int = 0
    duplicates: int = 0
    late: int = 0
    lost_emulated: int = 0
    received: int = 0
    echoes: int = 0
    wait_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class _Rows:
    """Table rows of one kind, published in batches (columns of float64)."""

    table: w.Table
    names: list[str] = field(default_factory=list)
    rows: list[tuple[float, ...]] = field(default_factory=list)
    first_step: int = 0
    published: int = 0

    def add(self, step: int, row: dict[str, float]) -> None:
        if not self.names:
            self.names = list(row)
        if not self.rows:
            self.first_step = step
        self.rows.append(tuple(float(row.get(n, np.nan)) for n in self.names))

    def take(self) -> w.TableBatch | None:
        if not self.rows:
            return None
        arr = np.array(self.rows, dtype=np.float64).reshape(len(self.rows), len(self.names))
        cols = {n: arr[:, i] for i, n in enumerate(self.names)}
        batch = w.TableBatch(self.table, w.Role.I, self.first_step, cols)
        self.published += len(self.rows)
        self.rows = []
        return batch


class Node:
    """One module as a node. ``clock`` (monotonic ns) and ``wall`` (epoch ns) are injected."""

    def __init__(
        self,
        role: w.Role,
        opts: SessionOptions,
        *,
        clock: Callable[[], int] = time.monotonic_ns,
        wall: Callable[[], int] = time.time_ns,
        sleep: Callable[[float], None] = time.sleep,
        log: Callable[[str], None] | None = None,
        bench: BenchOptions | None = None,
    ) -> None:
        self.role = role
        self.bench = bench
        """Module II's own bench options (a site whose bench is here), or None."""
        self.peer = w.Role.II if role == w.Role.I else w.Role.I
        self.opts = opts
        self.clock = clock
        self.wall = wall
        self.sleep = sleep
        self.log = log or (
            lambda text: print(
                f"{time.strftime('%H:%M:%S')} node {role.name}: {text}", file=sys.stderr, flush=True
            )
        )
        self.counters = Counters()
        self._cond = threading.Condition()
        self._seq = 0
        self._hello: RunSetup | None = None
        self._hello_bad = 0

    # ---------------------------------------------------------------- lifecycle

    def serve(self, hello_timeout_s: float = 60.0, runs: int = 1) -> int:
        """Wait for HELLOs and run them; 0 if every run completed, 3 if one was aborted."""
        # Hand the interpreter over quickly between the loop and the Zenoh callbacks (the
        # default 5 ms switch interval would show up in every roundtrip).
        sys.setswitchinterval(0.0005)
        session = open_session(self.opts)
        try:
            token = session.liveliness().declare_token(keys.node_alive(self.role.name))
            sub = session.declare_subscriber(keys.hello(self.role.name), self._on_hello)
            self.log(f"up on {self.opts.endpoints()}, waiting for a run")
            status = 0
            for _ in range(runs):
                setup = self._wait_hello(hello_timeout_s)
                try:
                    self.run(session, setup)
                except RunAbortedError as err:
                    self.log(f"run {setup.run_id} aborted: {err}")
                    status = 3
                with self._cond:
                    self._hello = None
            sub.undeclare()
            token.undeclare()
            return status
        finally:
            session.close()

    def _on_hello(self, sample: zenoh.Sample) -> None:
        try:
            msg = w.decode(sample.payload.to_bytes())
            if msg.header.kind != w.Kind.HELLO:
                raise w.DecodeError("not a HELLO")
            setup = RunSetup.from_json(msg.body)
        except XilbenchError:
            with self._cond:
                self._hello_bad += 1
            return
        with self._cond:
            if self._hello is None:
                self._hello = setup
                self._cond.notify_all()

    def _wait_hello(self, timeout_s: float) -> RunSetup:
        with self._cond:
            if not self._cond.wait_for(lambda: self._hello is not None, timeout_s):
                raise LinkError(
                    f"no run controller contacted node {self.role.name} on "
                    f"{self.opts.endpoints()} within {timeout_s:g} s"
                )
            assert self._hello is not None
            return self._hello

    # ---------------------------------------------------------------- one run

    def run(self, session: zenoh.Session, setup: RunSetup) -> dict[str, Any]:
        """Run one setup to its end; raises ``RunAbortedError`` after publishing what it has."""
        return _Run(self, session, setup).execute()


class _Run:
    """The state of one run inside a node (threads: main loop, Zenoh callbacks, delivery)."""

    def __init__(self, node: Node, session: zenoh.Session, setup: RunSetup) -> None:
        self.node = node
        self.s = session
        self.setup = setup
        self.role = node.role
        self.peer = node.peer
        self.rid = setup.run_id
        self.n = setup.n_exchanges
        self.c = node.counters = Counters()
        self.cond = threading.Condition()
        self.abort_reason: str | None = None
        self.stop_requested = False
        self.start_wall_ns: int | None = None
        self.peer_seen = False
        self.last_rx_ns = node.clock()
        self._seqs = itertools.count(1)
        model = parse_link_spec(setup.link) if setup.emulate else NoDelay()
        self.draw: LinkDraw = model.draw(self.n + 1, setup.seed)
        if self.role == w.Role.I:
            self.in_delay, self.in_lost = self.draw.backward_ns, self.draw.lost_backward
        else:
            self.in_delay, self.in_lost = self.draw.forward_ns, self.draw.lost_forward
        n_in = self.n + 1 if self.role == w.Role.I else self.n
        self.in_a = np.zeros(n_in)
        self.in_b = np.zeros(n_in)
        self.in_got = np.zeros(n_in, dtype=bool)
        self.recv_max = -1
        # real time: newest delivered record; heap of (due_ns, order, callable)
        self.latest = -1
        self.latest_val = INITIAL_INCOMING
        self.heap: list[tuple[int, int, Callable[[], None]]] = []
        self.heap_order = 0
        self.start_mono = 0
        self.signals = _Rows(w.Table.SIGNALS)
        self.linkrows = _Rows(w.Table.LINK)
        self.health = _Rows(w.Table.HEALTH)
        self.link_lock = threading.Lock()
        self._pending_echo: list[w.EchoRecord] = []
        self._delivery_stop = False
        self.accel = setup.mode == "accelerated"
        if self.accel:
            k_min = usable_from(self.in_delay[:n_in])
            self.need = newest_usable(k_min, self.in_lost[:n_in], self.n)
            used = np.zeros(n_in, dtype=bool)
            used[self.need[self.need >= 0]] = True
            self.superseded = ~used & ~self.in_lost[:n_in] & (k_min < self.n)

    # ------------------------------------------------------------ plumbing

    def _next_seq(self) -> int:
        return next(self._seqs)  # called from several threads; next() on a count is atomic

    def _decode(self, sample: zenoh.Sample) -> w.Message | None:
        try:
            return w.decode(sample.payload.to_bytes(), self.rid)
        except w.DecodeError:
            with self.cond:
                self.c.bad_messages += 1
            return None

    def abort(self, reason: str) -> None:
        with self.cond:
            if self.abort_reason is None:
                self.abort_reason = reason
            self.cond.notify_all()

    def _on_ctl(self, sample: zenoh.Sample) -> None:
        msg = self._decode(sample)
        if msg is None:
            return
        k = msg.header.kind
        with self.cond:
            if k == w.Kind.START:
                self.start_wall_ns = int(msg.body)
            elif k == w.Kind.STOP:
                self.stop_requested = True
            elif k == w.Kind.ABORT:
                if self.abort_reason is None:
                    self.abort_reason = f"aborted by {sample.key_expr}: {msg.body}"
            elif k not in (w.Kind.READY, w.Kind.DONE):
                self.c.bad_messages += 1
            self.cond.notify_all()

    def _on_alive(self, sample: zenoh.Sample) -> None:
        who = str(sample.key_expr).rsplit("/", 1)[-1]
        with self.cond:
            if sample.kind == zenoh.SampleKind.PUT:
                if who == self.peer.name:
                    self.peer_seen = True
            elif who == self.peer.name:
                if self.abort_reason is None and not self.stop_requested:
                    self.abort_reason = f"lost node {who} (liveliness token dropped)"
            elif who == "ctl" and self.abort_reason is None:
                self.abort_reason = "lost the run controller (liveliness token dropped)"
            self.cond.notify_all()

    # ------------------------------------------------------------ incoming coupling

    def _on_coupling(self, sample: zenoh.Sample) -> None:
        msg = self._decode(sample)
        if msg is None:
            return
        expected = w.Kind.FEEDBACK if self.role == w.Role.I else w.Kind.DEMAND
        if msg.header.kind != expected:
            with self.cond:
                self.c.bad_messages += 1
            return
        now = self.node.clock()
        records: list[w.CouplingRecord] = msg.body
        n_in = len(self.in_got)
        echoes: list[w.EchoRecord] = []
        with self.cond:
            self.last_rx_ns = now
            for r in records:
                s = r.seq
                if not 0 <= s < n_in:
                    self.c.bad_messages += 1
                    continue
                if self.in_got[s]:
                    self.c.duplicates += 1
                    continue
                self.in_got[s] = True
                self.c.received += 1
                if self.setup.emulate and self.in_lost[s]:
                    self.c.lost_emulated += 1
                    continue
                if self.accel:
                    self.in_a[s], self.in_b[s] = r.a, r.b
                    self.recv_max = max(self.recv_max, s)
                    if self.role == w.Role.II:
                        flags = w.FLAG_LATE if self.superseded[s] else 0
                        echoes.append(
                            w.EchoRecord(s, r.sent_ns, r.sent_ns + int(self.in_delay[s]), flags)
                        )
                else:
                    d = int(self.in_delay[s]) if self.setup.emulate else 0
                    if d <= 0:  # no emulated delay: deliver (and echo) from this thread
                        self._deliver(r)
                    else:
                        self._schedule(now + d, functools.partial(self._deliver, r))
            if self._pending_echo:
                echoes, self._pending_echo = self._pending_echo, []
            self.cond.notify_all()
        if echoes:
            self._publish_echo(echoes)

    def _schedule(self, due: int, fn: Callable[[], None]) -> None:
        """Real time: run ``fn`` at ``due`` (monotonic ns); called with ``cond`` held."""
        self.heap_order += 1
        heapq.heappush(self.heap, (due, self.heap_order, fn))

    def _deliver(self, r: w.CouplingRecord) -> None:
        """Real time: record ``r`` is due; newest by sequence wins (called with ``cond`` held)."""
        flags = 0
        if r.seq > self.latest:
            self.latest = r.seq
            self.latest_val = (r.a, r.b)
        else:
            self.c.late += 1
            flags = w.FLAG_LATE
        if self.role == w.Role.II:
            self._pending_echo.append(w.EchoRecord(r.seq, r.sent_ns, self.node.clock(), flags))

    def _delivery_loop(self) -> None:
        """Real time: the receiver's hold queue (emulated delay in wall time)."""
        while True:
            with self.cond:
                while True:
                    if self._delivery_stop:
                        return
                    now = self.node.clock()
                    if self.heap and self.heap[0][0] <= now:
                        while self.heap and self.heap[0][0] <= now:
                            heapq.heappop(self.heap)[2]()
                        self.cond.notify_all()
                        break
                    timeout = (self.heap[0][0] - now) / 1e9 if self.heap else 0.05
                    self.cond.wait(min(timeout, 0.05))
                echoes, self._pending_echo = self._pending_echo, []
            if echoes:
                self._publish_echo(echoes)

    def _publish_echo(self, echoes: list[w.EchoRecord]) -> None:
        self.pub_echo.put(w.encode_echo(self.rid, self._next_seq(), 0, self.node.clock(), echoes))

    def _on_echo(self, sample: zenoh.Sample) -> None:
        msg = self._decode(sample)
        if msg is None:
            return
        if msg.header.kind != w.Kind.ECHO:
            with self.cond:
                self.c.bad_messages += 1
            return
        now = self.node.clock()
        with self.cond:
            self.last_rx_ns = now
            for e in msg.body:
                s = e.seq
                if not 0 <= s < self.n:
                    self.c.bad_messages += 1
                    continue
                if self.setup.emulate and self.draw.lost_backward[s]:
                    continue
                d = int(self.draw.backward_ns[s]) if self.setup.emulate else 0
                if self.accel:
                    self._echo_arrived(e, e.echo_sent_ns + d)
                elif d <= 0:
                    self._echo_arrived(e, now)
                else:
                    self._schedule(now + d, functools.partial(self._echo_arrived_now, e))
            self.cond.notify_all()

    def _echo_arrived_now(self, e: w.EchoRecord) -> None:
        self._echo_arrived(e, self.node.clock())

    def _echo_arrived(self, e: w.EchoRecord, arrival_ns: int) -> None:
        """Module I: echo of demand ``e.seq`` arrived at ``arrival_ns`` (its own clock)."""
        base = 0 if self.accel else self.start_mono
        self.c.echoes += 1
        with self.link_lock:
            self.linkrows.add(
                e.seq,
                {
                    "seq": float(e.seq),
                    "sent_s": (e.orig_sent_ns - base) / 1e9,
                    "received_s": (arrival_ns - base) / 1e9,
                    "rtt_s": (arrival_ns - e.orig_sent_ns) / 1e9,
                    "late": float(bool(e.flags & w.FLAG_LATE)),
                },
            )

    # ------------------------------------------------------------ outgoing

    def _publish_records(self, records: list[w.CouplingRecord]) -> None:
        if not records:
            return
        kind = w.Kind.DEMAND if self.role == w.Role.I else w.Kind.FEEDBACK
        step = records[-1].step
        for i in range(0, len(records), w.MAX_RECORDS):
            chunk = records[i : i + w.MAX_RECORDS]
            self.pub_out.put(
                w.encode_coupling(kind, self.rid, self._next_seq(), step, self.node.clock(), chunk)
            )

    def _publish_table(self, rows: _Rows, force: bool = False) -> None:
        if not force and len(rows.rows) < self.setup.rows_per_batch:
            return
        batch = rows.take()
        if batch is None:
            return
        batch = w.TableBatch(batch.table, self.role, batch.first_step, batch.columns)
        key = keys.data(self.rid, self.role.name, batch.table.name.lower())
        self.s.put(
            key,
            w.encode_table(self.rid, self._next_seq(), batch.first_step, self.node.clock(), batch),
            congestion_control=zenoh.CongestionControl.BLOCK,
        )

    def _publish_link(self, force: bool = False) -> None:
        with self.link_lock:
            if force or len(self.linkrows.rows) >= self.setup.rows_per_batch:
                self._publish_table(self.linkrows, force=True)

    def _ctl(self, kind: w.Kind, body: Any) -> None:
        key = keys.run_ctl(self.rid, self.role.name)
        now = self.node.wall()
        if kind in (w.Kind.READY, w.Kind.DONE):
            data = w.encode_json(kind, self.rid, self._next_seq(), now, body)
        else:
            data = w.encode_text(kind, self.rid, self._next_seq(), 0, now, str(body))
        self.s.put(key, data, congestion_control=zenoh.CongestionControl.BLOCK)

    # ------------------------------------------------------------ main

    def execute(self) -> dict[str, Any]:
        s, rid = self.s, self.rid
        log = self.node.log
        log(f"run {rid}: building the module ({self.setup.model})")
        # One throwaway step on a second instance loads the compiled kernels (about 1.5 s)
        # before READY, so the run's first exchange does not stall the peer.
        build_stepper(self.role, self.setup, warmup=True).step(INITIAL_INCOMING)
        self.stepper = build_stepper(self.role, self.setup, bench=self.node.bench, log=log)
        self.bench_health: dict[str, Any] | None = None
        log("module built")
        out_key = "demand" if self.role == w.Role.I else "feedback"
        in_key = "feedback" if self.role == w.Role.I else "demand"

        # BLOCK, not DROP: the accelerated loop is deterministic only if nothing is dropped.
        # Default priority, no express: REAL_TIME + express was no faster here (bench_link_rtt).
        def publisher(key: str) -> zenoh.Publisher:
            return s.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)

        self.pub_out = publisher(keys.coupling(rid, out_key))
        self.pub_echo = publisher(keys.coupling(rid, "echo"))
        subs = [
            s.declare_subscriber(keys.coupling(rid, in_key), self._on_coupling),
            s.declare_subscriber(keys.run_ctl(rid, "ctl"), self._on_ctl),
            s.declare_subscriber(keys.run_ctl(rid, self.peer.name), self._on_ctl),
            s.liveliness().declare_subscriber(
                keys.run_alive(rid, "*"), self._on_alive, history=True
            ),
        ]
        if self.role == w.Role.I:
            subs.append(s.declare_subscriber(keys.coupling(rid, "echo"), self._on_echo))
        token = s.liveliness().declare_token(keys.run_alive(rid, self.role.name))
        delivery: threading.Thread | None = None
        try:
            timeout = self.setup.peer_timeout_s
            with self.cond:
                if not self.cond.wait_for(lambda: self.peer_seen or self.abort_reason, timeout):
                    raise LinkError(f"node {self.peer.name} of run {rid} never appeared")
            self._ctl(w.Kind.READY, {"role": self.role.name, "pid": os.getpid()})
            log("ready")
            with self.cond:
                if not self.cond.wait_for(
                    lambda: self.start_wall_ns is not None or self.abort_reason, timeout
                ):
                    raise LinkError(f"no START for run {rid} within {timeout:g} s")
            self._check_abort()
            if not self.accel:
                delivery = threading.Thread(target=self._delivery_loop, daemon=True)
                delivery.start()
            t0 = time.perf_counter()
            log(f"started ({self.setup.mode})")
            steps = self._loop_accelerated() if self.accel else self._loop_realtime()
            # The bench goes to zero torque the moment the loop ends (end of run or stop).
            self._close_stepper()
            self._finish()
            summary = {
                "role": self.role.name,
                "steps": steps,
                "wall_s": time.perf_counter() - t0,
                "rows": {
                    "signals": self.signals.published,
                    "link": self.linkrows.published,
                    "health": self.health.published,
                },
                **self.c.as_dict(),
            }
            if self.bench_health is not None:
                summary["bench"] = self.bench_health
            self._ctl(w.Kind.DONE, summary)
            log(f"done: {steps} exchanges in {summary['wall_s']:.2f} s")
            # Stay until the controller has everything (its STOP) or is gone.
            with self.cond:
                self.cond.wait_for(lambda: self.stop_requested or self.abort_reason, 30.0)
            return summary
        except RunAbortedError as err:
            self._close_stepper()  # zero torque first, then tell
            self._flush_all()
            self._ctl(w.Kind.ABORT, str(err))
            if self.bench_health is not None:
                # After the ABORT (whose reason the controller keeps): the bench's health.
                self._ctl(
                    w.Kind.DONE,
                    {"role": self.role.name, "aborted": True, "bench": self.bench_health},
                )
            raise
        finally:
            self._close_stepper()
            with self.cond:
                self._delivery_stop = True
                self.cond.notify_all()
            if delivery is not None:
                delivery.join(2.0)
            token.undeclare()
            for sub in subs:
                sub.undeclare()
            self.pub_out.undeclare()
            self.pub_echo.undeclare()

    def _close_stepper(self) -> None:
        """Close a stepper that holds hardware (the bench); keep its final health."""
        close = getattr(self.stepper, "close", None)
        if close is None or self.bench_health is not None:
            return
        try:
            close()
        finally:
            health = getattr(self.stepper, "health", None)
            self.bench_health = health() if health is not None else {}
        self.node.log("bench closed: zero torque, disconnected")

    def _check_abort(self) -> None:
        if self.abort_reason is not None:
            raise RunAbortedError(self.abort_reason)

    def _record(self, k: int) -> None:
        row = {"time_s": k * EXCHANGE_S, **self.stepper.signals()}  # as A1: k * 0.01
        self.signals.add(k, row)
        self._publish_table(self.signals)

    def _loop_accelerated(self) -> int:
        outbox: list[w.CouplingRecord] = []
        first = self.stepper.initial_output()
        if first is not None:  # Module II's feedback at t = 0 is record 0
            outbox.append(w.CouplingRecord(0, 0, 0, *first))
        out_shift = 1 if self.role == w.Role.II else 0
        need = self.need
        got = self.in_got
        clock = self.node.clock
        progress_timeout_ns = int(self.setup.peer_timeout_s * 1e9)
        with self.cond:
            self.last_rx_ns = clock()  # the silence clock starts with the run, not the setup
        for k in range(self.n):
            s = int(need[k])
            if s >= 0 and not got[s]:
                self._publish_records(outbox)
                outbox = []
                self._publish_link()
                t_wait = clock()
                with self.cond:
                    while not got[s] and self.abort_reason is None and not self.stop_requested:
                        self.cond.wait(0.2)
                        if clock() - self.last_rx_ns > progress_timeout_ns:
                            self.abort_reason = (
                                f"no data from node {self.peer.name} for "
                                f"{self.setup.peer_timeout_s:g} s"
                            )
                self.c.wait_s += (clock() - t_wait) / 1e9
            if self.abort_reason is not None:
                self._check_abort()
            if self.stop_requested:
                return k
            inc = (float(self.in_a[s]), float(self.in_b[s])) if s >= 0 else INITIAL_INCOMING
            a, b = self.stepper.step(inc)
            seq = k + out_shift
            outbox.append(w.CouplingRecord(seq, k + out_shift, seq * DT_NS, a, b))
            if len(outbox) >= FLUSH_RECORDS:
                self._publish_records(outbox)
                outbox = []
            self._record(k)
        self._publish_records(outbox)
        return self.n

    def _loop_realtime(self) -> int:
        clock = self.node.clock
        assert self.start_wall_ns is not None
        self.start_mono = clock() + (self.start_wall_ns - self.node.wall())
        # Module II ticks half an exchange after Module I: demand k (sent at I's tick k) is
        # there for II's exchange k, and II's answer is there for I's tick k+1 — the same
        # order as the direct coupling and the zero-delay accelerated loop — and the two
        # nodes never compute at the same instant (no contention with the echo on the link).
        phase = DT_NS // 2 if self.role == w.Role.II else 0
        kind = w.Kind.DEMAND if self.role == w.Role.I else w.Kind.FEEDBACK
        first = self.stepper.initial_output()
        prev = None
        # A dead or hung peer is seen through its lease (1 s); this catches a live peer whose
        # loop is stuck, with margin for a loaded machine.
        silence_ns = int(max(2.0, self.setup.peer_timeout_s / 5) * 1e9)
        wait = self.start_mono - clock()
        if wait > 0:
            self.node.sleep(wait / 1e9)
        with self.cond:
            self.last_rx_ns = clock()
        if first is not None:
            self.pub_out.put(
                w.encode_coupling(
                    kind,
                    self.rid,
                    self._next_seq(),
                    0,
                    clock(),
                    [w.CouplingRecord(0, 0, clock(), *first)],
                )
            )
        out_shift = 1 if self.role == w.Role.II else 0
        # The bookkeeping of exchange k (health row, signals row, publishing) runs at the start
        # of tick k+1, before the module moves on: right after a put the node sleeps, so the
        # echo of that packet finds the interpreter free and its roundtrip is not inflated.
        pending: tuple[int, int, int, int, int | None] | None = None
        try:
            for k in range(self.n):
                target = self.start_mono + phase + k * DT_NS
                now = clock()
                if target > now:
                    self.node.sleep((target - now) / 1e9)
                    now = clock()
                if pending is not None:
                    self._book(*pending)
                    pending = None
                with self.cond:
                    if self.abort_reason is None and now - self.last_rx_ns > silence_ns:
                        self.abort_reason = (
                            f"no data from node {self.peer.name} for {silence_ns / 1e9:g} s"
                        )
                    self._check_abort()
                    if self.stop_requested:
                        return k
                    inc = self.latest_val
                a, b = self.stepper.step(inc)
                seq = k + out_shift
                sent = clock()
                self.pub_out.put(
                    w.encode_coupling(
                        kind,
                        self.rid,
                        self._next_seq(),
                        k,
                        sent,
                        [w.CouplingRecord(seq, k, sent, a, b)],
                    )
                )
                pending = (k, target, now, clock(), prev)
                prev = now
        finally:
            if pending is not None:
                self._book(*pending)
        return self.n

    def _book(self, k: int, target: int, now: int, done: int, prev: int | None) -> None:
        """Real time: record exchange k (its module state is still that of exchange k)."""
        lateness = now - target
        self.health.add(
            k,
            {
                "step": float(k),
                "lateness_s": lateness / 1e9,
                "period_s": (now - prev) / 1e9 if prev is not None else np.nan,
                "compute_s": (done - now) / 1e9,
                "late": float(lateness > LATE_NS),
                "overrun": float(done - target > DT_NS),
            },
        )
        self._publish_table(self.health)
        self._record(k)
        self._publish_link()

    def _finish(self) -> None:
        """After the last exchange: wait for the packets still in flight, publish the rest."""
        max_delay = int(self.in_delay.max(initial=0)) if self.setup.emulate else 0
        if self.role == w.Role.I:
            max_delay += int(self.draw.forward_ns.max(initial=0)) if self.setup.emulate else 0
        grace_ns = max_delay + 2_000_000_000
        deadline = self.node.clock() + grace_ns
        with self.cond:
            while self.node.clock() < deadline and self.abort_reason is None:
                if self._in_flight_done():
                    break
                self.cond.wait(0.05)
        self._flush_all()

    def _in_flight_done(self) -> bool:
        if self.heap:
            return False
        if self.role == w.Role.II:
            return bool(self.in_got.all())
        expected = self.n
        if self.setup.emulate:
            expected -= int(
                (self.draw.lost_forward[: self.n] | self.draw.lost_backward[: self.n]).sum()
            )
        return self.c.echoes >= expected

    def _flush_all(self) -> None:
        self._publish_table(self.signals, force=True)
        self._publish_table(self.health, force=True)
        self._publish_link(force=True)
