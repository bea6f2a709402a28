"""A node: one module (Module I or Module II) in its own process, coupled over Zenoh.

Life of a node: open a session, show presence (liveliness ``xil/alive/node/<role>``), wait for
the controller's HELLO with the run plan, check the plan (a preset or cycle whose checksum does
not match is refused with one line, told to the controller as ABORT), run it
(``link.noderun.NodeRun``) and wait for the next HELLO, ``runs`` times.

Entry point: ``python -m link.node {I,II} --listen ... --connect ...`` (what the controller
starts and a remote site runs as ``xilbench node``); the options are defined in
``link.node_args``.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import zenoh

from link import keys
from link import wire as w
from link.node_args import add_node_arguments, session_options
from link.noderun import NodeRun
from link.plan import RunPlan
from link.session import SessionOptions, open_session
from sim.errors import ConfigError, LinkError, RunAbortedError, XilbenchError

if TYPE_CHECKING:
    from link.bench import BenchOptions


MAX_REFUSED = 64
"""Refused run ids remembered (so that a repeated HELLO is told once)."""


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
        self.opts = opts
        self.clock = clock
        self.wall = wall
        self.sleep = sleep
        self.log = log or (
            lambda text: print(
                f"{time.strftime('%H:%M:%S')} node {role.name}: {text}", file=sys.stderr, flush=True
            )
        )
        self._cond = threading.Condition()
        self._plan: RunPlan | None = None
        self._refused: dict[str, str] = {}
        """Run id -> why its plan was refused (each told once)."""
        self._session: zenoh.Session | None = None
        self.bad_hellos = 0

    def serve(self, hello_timeout_s: float = 60.0, runs: int = 1) -> int:
        """Wait for HELLOs and run them; 0 if every run completed, 3 if one was aborted."""
        # Hand the interpreter over quickly between the loop and the Zenoh callbacks (the
        # default 5 ms switch interval would show up in every roundtrip).
        sys.setswitchinterval(0.0005)
        session = self._session = open_session(self.opts)
        try:
            token = session.liveliness().declare_token(keys.node_alive(self.role.name))
            sub = session.declare_subscriber(keys.hello(self.role.name), self._on_hello)
            self.log(f"up on {self.opts.endpoints()}, waiting for a run")
            status = 0
            for _ in range(runs):
                plan = self._wait_hello(hello_timeout_s)
                try:
                    self.run(session, plan)
                except RunAbortedError as err:
                    self.log(f"run {plan.run_id} aborted: {err}")
                    status = 3
                with self._cond:
                    self._plan = None
            sub.undeclare()
            token.undeclare()
            return status
        finally:
            session.close()

    def run(self, session: zenoh.Session, plan: RunPlan) -> dict[str, object]:
        """Run one plan to its end; raises ``RunAbortedError`` after publishing what it has."""
        return NodeRun(
            session,
            self.role,
            plan,
            clock=self.clock,
            wall=self.wall,
            sleep=self.sleep,
            log=self.log,
            bench=self.bench,
        ).execute()

    def _on_hello(self, sample: zenoh.Sample) -> None:
        try:
            msg = w.decode(sample.payload.to_bytes())
            if msg.header.kind != w.Kind.HELLO:
                raise w.DecodeError("not a HELLO")
        except XilbenchError:
            with self._cond:
                self.bad_hellos += 1
            return
        run_id = msg.header.run_id
        try:
            plan = RunPlan.from_json(msg.body)
            if plan.run_id != run_id:
                raise w.DecodeError(f"run plan of {plan.run_id} in a HELLO of {run_id}")
        except XilbenchError as err:
            self._refuse(run_id, str(err))
            return
        with self._cond:
            if self._plan is None:
                self._plan = plan
                self._cond.notify_all()

    def _refuse(self, run_id: str, reason: str) -> None:
        """Say once, here and to the controller, why a run's plan is not run."""
        with self._cond:
            self.bad_hellos += 1
            if run_id in self._refused:
                return
            if len(self._refused) >= MAX_REFUSED:  # forged HELLOs must not grow it forever
                self._refused.pop(next(iter(self._refused)))
            self._refused[run_id] = reason
        self.log(f"refused run {run_id}: {reason}")
        if self._session is not None:
            data = w.encode_text(w.Kind.ABORT, run_id, 0, 0, self.wall(), f"refused: {reason}")
            self._session.put(keys.run_ctl(run_id, self.role.name), data)

    def _wait_hello(self, timeout_s: float) -> RunPlan:
        with self._cond:
            if not self._cond.wait_for(lambda: self._plan is not None, timeout_s):
                raise LinkError(
                    f"no run controller contacted node {self.role.name} on "
                    f"{self.opts.endpoints()} within {timeout_s:g} s"
                )
            assert self._plan is not None
            return self._plan


def run_node(args: argparse.Namespace) -> int:
    """Serve ``args.runs`` runs; 0 if all completed, 3 if one was aborted."""
    if not args.listen and not args.connect:
        raise ConfigError("node: give --listen and/or --connect endpoints")
    bench = None
    if args.can_interface or args.can_channel or args.can_bitrate or args.can_log:
        from hw.bus import spec_from_options
        from link.bench import BenchOptions

        if args.role != "II":
            raise ConfigError("node I: the --can-* options belong to node II (the bench)")
        bus = spec_from_options(
            args.can_interface, args.can_channel, args.can_bitrate, where="xilbench node II"
        )
        bench = BenchOptions(bus, args.can_log)
    node = Node(w.Role[args.role], session_options(args), bench=bench)
    return node.serve(hello_timeout_s=args.wait, runs=args.runs)


def main(argv: list[str] | None = None) -> None:
    """``python -m link.node ...``: errors are one line and exit status 2."""
    parser = argparse.ArgumentParser(prog="python -m link.node")
    add_node_arguments(parser)
    args = parser.parse_args(argv)
    try:
        sys.exit(run_node(args))
    except XilbenchError as err:
        print(f"xilbench: error: {err}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        sys.exit(130)


if __name__ == "__main__":
    main()
