"""The run controller of a networked configuration (A2–A4, B1–B3).

It starts the local node processes (``python -m link.node ...``, the options of
``link.node_args``: what a remote site runs by hand as ``xilbench node``), waits for the nodes
to appear (liveliness), sends each the run plan (HELLO,
repeated until READY), gives a common start time (START), follows the run (liveliness and
ABORT for faults; TABLE batches under ``xil/<run_id>/data/**`` for the data) and stops the
nodes (STOP). It returns the collected tables; ``link.netrun`` writes them into the run folder.

Topology on one machine: the controller listens on E0; node II listens on E2 and connects to
E0; node I listens on E1 and connects to E0 and E2 — a full mesh of direct peer links, so the
coupling traffic never takes a detour through the controller. With a remote node, the remote
node's endpoint replaces E2 (both the controller and the local node connect to it).
"""

from __future__ import annotations

import functools
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
import zenoh

from link import keys
from link import wire as w
from link.collector import Collector, SignalsCallback, health_frame, merge_signals
from link.observer import Level
from link.options import NodePlacement
from link.plan import RunPlan
from link.session import SessionOptions, local_endpoint, open_session
from sim.errors import LinkError

EventCallback = Callable[[Level, str], None]
LOCAL_START_S = 30.0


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
        on_event: EventCallback | None = None,
        python: str = sys.executable,
    ) -> None:
        self.plan = plan
        self.placement = placement
        self.log_dir = Path(log_dir)
        self.stop_event = stop or threading.Event()
        self.on_event = on_event or (lambda level, text: None)
        self.python = python
        self.collector = Collector(on_signals)
        self.cond = threading.Condition()
        self.present: set[str] = set()
        self.ready: dict[str, dict[str, Any]] = {}
        self.done: dict[str, dict[str, Any]] = {}
        self.aborted: dict[str, str] = {}
        self.abort_reason: str | None = None
        self._lost_first: str | None = None
        self.bad_messages = 0
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.running = False
        self.seq = 0

    # ------------------------------------------------------------ callbacks

    def _decode(self, sample: zenoh.Sample) -> w.Message | None:
        try:
            return w.decode(sample.payload.to_bytes(), self.plan.run_id)
        except w.DecodeError:
            with self.cond:
                self.bad_messages += 1
            return None

    def _on_data(self, sample: zenoh.Sample) -> None:
        msg = self._decode(sample)
        if msg is None:
            return
        if msg.header.kind != w.Kind.TABLE:
            with self.cond:
                self.bad_messages += 1
            return
        with self.cond:
            self.collector.add(msg.body)
            self.cond.notify_all()

    def _on_ctl(self, sample: zenoh.Sample) -> None:
        who = str(sample.key_expr).rsplit("/", 1)[-1]
        if who == "ctl":
            return  # our own START/STOP/ABORT
        msg = self._decode(sample)
        if msg is None:
            return
        with self.cond:
            if who not in ("I", "II"):
                self.bad_messages += 1
            elif msg.header.kind == w.Kind.READY:
                self.ready[who] = msg.body
            elif msg.header.kind == w.Kind.DONE:
                self.done[who] = msg.body
            elif msg.header.kind == w.Kind.ABORT:
                self.aborted[who] = msg.body
                # A node that gives up says why, and then leaves: its reason is the better one
                # even if its liveliness token was seen to go first.
                if self.abort_reason is None or self._lost_first == who:
                    self.abort_reason = f"node {who}: {msg.body}"
                    self._lost_first = None
            else:
                self.bad_messages += 1
            self.cond.notify_all()

    def _on_alive(self, sample: zenoh.Sample) -> None:
        who = str(sample.key_expr).rsplit("/", 1)[-1]
        with self.cond:
            if sample.kind == zenoh.SampleKind.PUT:
                self.present.add(who)
            else:
                self.present.discard(who)
                if (
                    self.running
                    and who in ("I", "II")
                    and who not in self.done
                    and self.abort_reason is None
                    # After a STOP a node leaves right after its DONE, and the token's drop
                    # may overtake the DONE: that is the stop, not a loss.
                    and not self.stop_event.is_set()
                ):
                    self.abort_reason = f"lost node {who} (it stopped answering)"
                    self._lost_first = who
            self.cond.notify_all()

    # ------------------------------------------------------------ processes

    def _node_command(self, role: w.Role, listen: str | None, connect: list[str]) -> list[str]:
        cmd = [self.python, "-m", "link.node", role.name]
        if listen is None:
            cmd += ["--mode", "client"]
        else:
            cmd += ["--listen", listen]
        for ep in connect:
            cmd += ["--connect", ep]
        cmd += ["--wait", f"{self.placement.appear_timeout_s + 60:g}"]
        tls = self.placement.tls
        if tls is not None and tls.root_ca is not None:
            cmd += ["--tls-root-ca", str(tls.root_ca)]
        return cmd

    def _spawn(self, role: w.Role, listen: str | None, connect: list[str]) -> None:
        log = open(self.log_dir / f"node-{role.name}.log", "wb")
        proc = subprocess.Popen(
            self._node_command(role, listen, connect),
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            # Out of the terminal's process group: a Ctrl-C is the controller's to turn into
            # an orderly stop (STOP, data kept; the bench to zero torque by its node), not a
            # KeyboardInterrupt in every node. A controller that dies is seen by its lease.
            start_new_session=True,
        )
        log.close()
        self.procs[role.name] = proc
        where = listen or f"router {connect[0]}"
        self.on_event("info", f"started node {role.name} (pid {proc.pid}) on {where}")

    def _proc_failure(self) -> str | None:
        for name, proc in self.procs.items():
            code = proc.poll()
            if code is not None and name not in self.done:
                tail = (self.log_dir / f"node-{name}.log").read_bytes().decode(errors="replace")
                last = tail.strip().splitlines()[-1] if tail.strip() else "no output"
                return f"node {name} exited with status {code}: {last}"
        return None

    # ------------------------------------------------------------ run

    def _ctl(self, session: zenoh.Session, kind: w.Kind, body: Any = "") -> None:
        self.seq += 1
        rid = self.plan.run_id
        now = time.time_ns()
        if kind == w.Kind.START:
            data = w.encode_start(rid, self.seq, now, int(body))
        else:
            data = w.encode_text(kind, rid, self.seq, 0, now, str(body))
        session.put(
            keys.run_ctl(rid, "ctl"), data, congestion_control=zenoh.CongestionControl.BLOCK
        )

    def _wait(self, pred: Callable[[], bool], timeout_s: float) -> bool:
        """Wait for ``pred`` (under ``cond``); also stops on a fault or a dead process."""
        deadline = time.monotonic() + timeout_s
        with self.cond:
            while not pred():
                if self.abort_reason is not None:
                    return False
                failure = self._proc_failure()
                if failure is not None:
                    self.abort_reason = failure
                    return False
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self.cond.wait(min(left, 0.1))
        return True

    def run(self) -> ControllerResult:
        rid = self.plan.run_id
        pl = self.placement
        if pl.router:
            e0 = pl.router
            opts = SessionOptions(mode="client", connect=(pl.router,), tls=pl.tls)
        else:
            e0 = local_endpoint()
            connect = (pl.remote_endpoint,) if pl.remote_endpoint else ()
            opts = SessionOptions(listen=(e0,), connect=connect, tls=pl.tls)
        session = open_session(opts)
        t0 = time.perf_counter()
        status, reason = "complete", None
        try:
            token = session.liveliness().declare_token(keys.run_alive(rid, "ctl"))
            subs = [
                session.declare_subscriber(f"xil/{rid}/data/**", self._on_data),
                session.declare_subscriber(keys.run_ctl(rid, "*"), self._on_ctl),
                session.liveliness().declare_subscriber(
                    "xil/alive/node/*", self._on_alive, history=True
                ),
                session.liveliness().declare_subscriber(
                    keys.run_alive(rid, "*"), self._on_alive, history=True
                ),
            ]
            try:
                self._start_nodes(e0)
                self._handshake(session)
                self._ctl(session, w.Kind.START, time.time_ns() + self._start_margin_ns())
                with self.cond:
                    self.running = True
                self.on_event("info", f"run {rid} started ({self.plan.mode})")
                self._follow(session)
            finally:
                if self.abort_reason is not None:
                    status, reason = "aborted", self.abort_reason
                    self._ctl(session, w.Kind.ABORT, self.abort_reason)
                    # Let a surviving node publish what it has.
                    self._wait(
                        lambda: all(
                            r in self.done or r in self.aborted or r not in self.present
                            for r in ("I", "II")
                        ),
                        3.0,
                    )
                self._ctl(session, w.Kind.STOP, "end of run")
                self._reap()
                token.undeclare()
                for sub in subs:
                    sub.undeclare()
        finally:
            session.close()
        with self.cond:
            col = self.collector
            signals = merge_signals(
                col.frame(w.Table.SIGNALS, w.Role.I), col.frame(w.Table.SIGNALS, w.Role.II)
            )
            link = col.frame(w.Table.LINK, w.Role.I)
            health = health_frame(col)
            nodes = {r: {**self.ready.get(r, {}), **self.done.get(r, {})} for r in ("I", "II")}
            bad = self.bad_messages
        return ControllerResult(
            status, reason, signals, link, health, nodes, bad, time.perf_counter() - t0
        )

    def _start_margin_ns(self) -> int:
        return 500_000_000 if self.plan.mode == "realtime" else 0

    def _start_nodes(self, e0: str) -> None:
        pl = self.placement
        local = [r for r in (w.Role.II, w.Role.I) if r != pl.remote_role]
        listen: dict[w.Role, str | None] = {
            r: None if pl.router else local_endpoint() for r in local
        }
        for role in local:
            connect = [e0]
            if pl.router:
                self._spawn(role, None, connect)
                continue
            if role == w.Role.I:
                connect.append(pl.remote_endpoint or str(listen[w.Role.II]))
            elif pl.remote_role == w.Role.I and pl.remote_endpoint:
                connect.append(pl.remote_endpoint)
            self._spawn(role, listen[role], connect)
        for role in (w.Role.I, w.Role.II):
            where = (
                (pl.remote_endpoint or pl.router)
                if role == pl.remote_role
                else (listen.get(role) or pl.router)
            )
            # A local node only needs to start (a crash is seen at once); a remote one may be
            # waited for as long as the operator said.
            timeout = pl.appear_timeout_s if role == pl.remote_role else LOCAL_START_S
            if not self._wait(functools.partial(self._is_present, role.name), timeout):
                raise LinkError(
                    self.abort_reason
                    or f"node {role.name} did not appear at {where} within {timeout:g} s"
                )

    def _is_present(self, name: str) -> bool:
        return name in self.present

    def _any_ready(self, names: tuple[str, ...]) -> bool:
        return any(r in self.ready for r in names)

    def _handshake(self, session: zenoh.Session) -> None:
        hello = {
            r: w.encode_json(w.Kind.HELLO, self.plan.run_id, 0, time.time_ns(), self.plan.to_json())
            for r in ("I", "II")
        }
        deadline = time.monotonic() + self.placement.appear_timeout_s + 60.0
        while True:
            with self.cond:
                missing = [r for r in ("I", "II") if r not in self.ready]
            if not missing:
                return
            for r in missing:
                session.put(keys.hello(r), hello[r])
            if time.monotonic() > deadline:
                raise LinkError(f"node(s) {', '.join(missing)} never got ready")
            if not self._wait(functools.partial(self._any_ready, tuple(missing)), 0.25):
                if self.abort_reason is not None:
                    raise LinkError(self.abort_reason)

    def _follow(self, session: zenoh.Session) -> None:
        stop_sent = False
        while True:
            if self._wait(lambda: len(self.done) == 2, 0.2):
                break
            if self.abort_reason is not None:
                self.on_event("error", f"fault: {self.abort_reason}; stopping the run")
                return
            if self.stop_event.is_set() and not stop_sent:
                self._ctl(session, w.Kind.STOP, "stopped by the operator")
                self.on_event("warning", "stop requested: stopping the nodes")
                stop_sent = True

        # DONE says how many rows each node published; wait (briefly) until all are here.
        def complete() -> bool:
            for role, info in self.done.items():
                for table, n in info.get("rows", {}).items():
                    key = (w.Table[table.upper()], w.Role[role])
                    if self.collector.rows.get(key, 0) < n:
                        return False
            return True

        self._wait(complete, 5.0)
        if stop_sent:
            with self.cond:
                self.abort_reason = self.abort_reason or "stopped by the operator"

    def _reap(self) -> None:
        # A node that lost its peer exits at once; one that is hung never will.
        timeout = 5.0 if self.abort_reason is None else 1.5
        for name, proc in self.procs.items():
            if not self.running and proc.poll() is None:
                proc.terminate()  # still waiting for a HELLO that will never come
            try:
                proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5.0)
                self.on_event("warning", f"node {name} did not exit; killed")
