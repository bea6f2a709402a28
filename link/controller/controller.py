"""The run controller of a networked configuration (A2–A4, B1–B3).

It starts the local node processes (``python -m link.node ...``, the options of
``link.node.args``: what a remote site runs by hand as ``xilbench node``), waits for the nodes
to appear (liveliness), sends each the run plan (HELLO,
repeated until READY), gives a common start time (START), follows the run (liveliness and
ABORT for faults; TABLE batches under ``xil/<run_id>/data/**`` for the data) and stops the
nodes (STOP). It returns the collected tables; ``link.runs.networked_run`` writes them into the run
folder.

Trust: the controller makes the run's secret (``link.protocol.secrets``): a message key that seals
every message of the run, and on one machine a Zenoh user-password credential per participant;
the local nodes get both through an inherited pipe. Between sites every session uses mutual
TLS; a remote node gets the message key inside its HELLO over that session. Who listens and
connects where: ``link.controller.topology``.
"""

from __future__ import annotations

import functools
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
import zenoh

from link.controller.local_nodes import LocalNodes
from link.controller.topology import controller_session, node_links, tls_hint
from link.controller.watch import RunWatch
from link.plan.options import NodePlacement
from link.plan.runplan import RunPlan
from link.protocol import keys
from link.protocol import wire as w
from link.protocol.guard import SealedSession, Sealer, merge_counts, safe_callback
from link.protocol.secrets import RunSecret
from link.protocol.sessions import open_session
from link.record.collector import (
    Collector,
    SignalsCallback,
    TableCallback,
    health_frame,
    merge_signals,
)
from link.record.observer import KERNELS_WARM, Level
from sim.errors import LinkError

EventCallback = Callable[[Level, str], None]
LOCAL_START_S = 30.0
EXIT_WAIT_S = 0.5
"""A killed node's connections close before the kernel reaps its process: how long to wait for
its exit status once its token went (a hung one is not waited for longer)."""
LOST_REASON_GRACE_S = 1.0
"""After a node's token went: how long its ABORT (the reason it gave up) may still arrive."""


@dataclass
class ControllerResult:
    status: str
    """``complete`` or ``aborted``."""
    reason: str | None
    signals: pd.DataFrame
    link: pd.DataFrame
    health: pd.DataFrame
    nodes: dict[str, dict[str, Any]] = field(default_factory=dict)
    bad_messages: int = 0
    wall_s: float = 0.0
    bad_input: dict[str, int] = field(default_factory=dict)
    """Refused messages by category over the controller and both nodes (``link.protocol.guard``)."""


class Controller:
    """One networked run from the controlling site's side."""

    def __init__(
        self,
        plan: RunPlan,
        placement: NodePlacement,
        log_dir: Path,
        *,
        stop: threading.Event | None = None,
        on_signals: SignalsCallback | None = None,
        on_link: SignalsCallback | None = None,
        on_table: TableCallback | None = None,
        on_event: EventCallback | None = None,
        python: str = sys.executable,
    ) -> None:
        self.plan = plan
        self.placement = placement
        self.log_dir = Path(log_dir)
        self.stop_event = stop or threading.Event()
        self.on_event = on_event or (lambda level, text: None)
        self.two_sites = placement.remote_role is not None or placement.router is not None
        # On one machine: a Zenoh credential per participant; between sites: mutual TLS.
        fresh = RunSecret.fresh()
        self.secret = fresh if not self.two_sites else RunSecret(fresh.key, {})
        self.watch = RunWatch(
            plan.run_id,
            Collector(on_signals, on_link, on_table=on_table, n_exchanges=plan.n_exchanges),
            self.stop_event,
            self.secret.key,
        )
        self.nodes = LocalNodes(
            placement,
            self.log_dir,
            self.on_event,
            python,
            secret=self.secret,
            can_log=plan.can_log,
            bus=plan.can,
            fmus=plan.fmu_mappings,
        )
        self.sealer = Sealer(self.secret.key, w.Sender.CTL)

    # ------------------------------------------------------------ run

    def _ctl(self, session: SealedSession, kind: w.Kind, body: Any = "") -> None:
        rid = self.plan.run_id
        now = time.time_ns()
        if kind == w.Kind.START:
            data = w.encode_start(rid, 0, now, int(body))
        else:
            data = w.encode_text(kind, rid, 0, 0, now, str(body))
        session.put(
            keys.run_ctl(rid, "ctl"), data, congestion_control=zenoh.CongestionControl.BLOCK
        )

    def _wait(self, pred: Callable[[], bool], timeout_s: float) -> bool:
        """Wait for ``pred`` (under ``cond``); also stops on a fault or a dead process."""
        deadline = time.monotonic() + timeout_s
        with self.watch.cond:
            while not pred():
                if self.watch.abort_reason is not None:
                    return False
                failure = self.nodes.failure(self.watch.done)
                if failure is not None:
                    self.watch.abort_reason = failure
                    return False
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self.watch.cond.wait(min(left, 0.1))
        return True

    def run(self) -> ControllerResult:
        e0, opts = controller_session(self.placement, self.two_sites, self.secret)
        try:
            raw = open_session(opts)
        except LinkError as err:  # a router that refuses our TLS, or this side its
            raise LinkError(f"{err}{tls_hint(self.placement, self.placement.router)}") from err
        session = SealedSession(raw, self.sealer)
        t0 = time.perf_counter()
        try:
            status, reason = self._run_on(session, e0)
        finally:
            raw.close()
        return _result(self.watch, status, reason, time.perf_counter() - t0)

    def _run_on(self, session: SealedSession, e0: str) -> tuple[str, str | None]:
        """The run on an open session: start, follow, stop; its status and reason."""
        rid = self.plan.run_id
        token = session.liveliness().declare_token(keys.run_alive(rid, "ctl"))
        subs = self._subscribe(session)
        try:
            self._start_nodes(e0)
            self._handshake(session)
            self._ctl(session, w.Kind.START, time.time_ns() + self._start_margin_ns())
            with self.watch.cond:
                self.watch.running = True
            self.on_event("info", f"run {rid} started ({self.plan.mode})")
            self._follow(session)
        finally:
            status, reason = self._wind_down(session)
            token.undeclare()
            for sub in subs:
                sub.undeclare()
        return status, reason

    def _subscribe(self, session: SealedSession) -> list[Any]:
        rid = self.plan.run_id

        def safe(fn: Callable[[zenoh.Sample], None]) -> Callable[[zenoh.Sample], None]:
            return safe_callback(fn, self.watch.count_bad, self._log_once)

        return [
            session.declare_subscriber(keys.run_data(rid), safe(self.watch.on_data)),
            session.declare_subscriber(keys.run_ctl(rid, "*"), safe(self.watch.on_ctl)),
            session.liveliness().declare_subscriber(
                keys.any_node_alive(), safe(self.watch.on_alive), history=True
            ),
            session.liveliness().declare_subscriber(
                keys.run_alive(rid, "*"), safe(self.watch.on_alive), history=True
            ),
        ]

    def _wind_down(self, session: SealedSession) -> tuple[str, str | None]:
        """After the run or its fault: ABORT if it failed, STOP, reap the nodes we started."""
        status, reason = "complete", None
        if self.watch.abort_reason is not None:
            status = "aborted"
            self._ctl(session, w.Kind.ABORT, self.watch.abort_reason)
            # Let a surviving node publish what it has.
            self._wait(self.watch.settled, 3.0)
            # A node that gave up says why and leaves; its token's drop can overtake its ABORT
            # (a loaded machine): give the reason a moment to arrive.
            lost = self.watch.lost_first
            if lost is not None:
                self._wait(lambda: lost in self.watch.aborted, LOST_REASON_GRACE_S)
            reason = self.watch.abort_reason
        self._ctl(session, w.Kind.STOP, "end of run")
        self.nodes.reap(started=self.watch.running, aborted=self.watch.abort_reason is not None)
        return status, reason

    def _explain_loss(self) -> None:
        """A lost node this controller started: say how its process ended (``signal 9``)
        rather than that its token went, if it did end."""
        with self.watch.cond:
            who = self.watch.lost_node
        if who is None:
            return
        ended = self.nodes.exit_description(who, wait_s=EXIT_WAIT_S)
        if ended is not None:
            with self.watch.cond:
                self.watch.abort_reason = f"lost node {who} ({ended})"

    def _log_once(self, text: str) -> None:
        self.on_event("warning", f"controller: {text}")

    def _start_margin_ns(self) -> int:
        return 500_000_000 if self.plan.mode == "realtime" else 0

    def _start_nodes(self, e0: str) -> None:
        links = node_links(self.placement, e0, self.two_sites)
        for role, listen, connect in links.spawn:
            self.nodes.spawn(role, listen, connect)
        for role in (w.Role.I, w.Role.II):
            self._await_node(role, links.where[role], e0)

    def _await_node(self, role: w.Role, where: str | None, e0: str) -> None:
        """Wait for ``role`` to appear. A local node only needs to start (a crash is seen at
        once; 30 s for a slow start); a remote one as long as the operator said. A TLS
        refusal (``link.protocol.tls_probe``) is told after ``appear_timeout_s`` in either case."""
        pl = self.placement
        present = functools.partial(self._is_present, role.name)
        timeout = pl.appear_timeout_s if role == pl.remote_role else LOCAL_START_S
        waited = min(timeout, pl.appear_timeout_s)
        ok = self._wait(present, waited)
        if not ok and waited < timeout and self.watch.abort_reason is None:
            # A local node shows this site's certificate and connects to ``e0`` (up since
            # before it started): a handshake there says what the node's would.
            hint = tls_hint(self.placement, e0, connect_errors=False)
            if hint:
                raise LinkError(
                    f"node {role.name} did not appear at {where} within {waited:g} s{hint}"
                )
            ok, waited = self._wait(present, timeout - waited), timeout
        if not ok:
            raise LinkError(
                self.watch.abort_reason
                or f"node {role.name} did not appear at {where} within {waited:g} s"
                + tls_hint(self.placement, where)
            )

    def _is_present(self, name: str) -> bool:
        return name in self.watch.present

    def _any_ready(self, names: tuple[str, ...]) -> bool:
        return any(r in self.watch.ready for r in names)

    def _handshake(self, session: SealedSession) -> None:
        hello = _hellos(self.plan, self.placement.remote_role, self.secret.key)
        deadline = time.monotonic() + self.placement.appear_timeout_s + 60.0
        announced: set[str] = set()
        while True:
            with self.watch.cond:
                missing = [r for r in ("I", "II") if r not in self.watch.ready]
            for r in sorted({"I", "II"} - set(missing) - announced):
                # A node says READY once its throwaway module has loaded the kernels and
                # its peer is up: the start-up stage the console shows next.
                self.on_event("info", f"node {r} ready: {KERNELS_WARM}")
                announced.add(r)
            if not missing:
                return
            for r in missing:
                session.put(keys.hello(r), hello[r])
            if time.monotonic() > deadline:
                raise LinkError(f"node(s) {', '.join(missing)} never got ready")
            if not self._wait(functools.partial(self._any_ready, tuple(missing)), 0.25):
                if self.watch.abort_reason is not None:
                    raise LinkError(self.watch.abort_reason)

    def _follow(self, session: SealedSession) -> None:
        stop_sent = False
        while True:
            if self._wait(lambda: len(self.watch.done) == 2, 0.2):
                break
            if self.watch.abort_reason is not None:
                self._explain_loss()
                self.on_event("error", f"fault: {self.watch.abort_reason}; stopping the run")
                return
            if self.stop_event.is_set() and not stop_sent:
                self._ctl(session, w.Kind.STOP, "stopped by the operator")
                self.on_event("warning", "stop requested: stopping the nodes")
                stop_sent = True

        # DONE says how many rows each node published; wait (briefly) until all are here.
        self._wait(self.watch.all_rows_in, 5.0)
        if stop_sent:
            with self.watch.cond:
                self.watch.abort_reason = self.watch.abort_reason or "stopped by the operator"


def _hellos(plan: RunPlan, remote: w.Role | None, key: w.WireKey) -> dict[str, bytes]:
    """Each node's HELLO. A remote node has no secret yet: it gets the run's key in its HELLO,
    over its mutual-TLS session (a local node has it from its pipe)."""
    obj = plan.to_json()
    return {
        r: w.encode_json(
            w.Kind.HELLO,
            plan.run_id,
            0,
            time.time_ns(),
            {**obj, "wire_key": key.hex()} if remote is not None and remote.name == r else obj,
        )
        for r in ("I", "II")
    }


def _result(watch: RunWatch, status: str, reason: str | None, wall_s: float) -> ControllerResult:
    """The run's tables and what the nodes said, as the watch collected them."""
    with watch.cond:
        col = watch.collector
        signals = merge_signals(
            col.frame(w.Table.SIGNALS, w.Role.I), col.frame(w.Table.SIGNALS, w.Role.II)
        )
        link = col.frame(w.Table.LINK, w.Role.I)
        health = health_frame(col)
        nodes = watch.node_info()
        bad = watch.bad_messages
        counts = merge_counts(watch.bad.as_dict(), *(n.get("bad") for n in watch.done.values()))
    return ControllerResult(status, reason, signals, link, health, nodes, bad, wall_s, counts)
