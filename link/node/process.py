"""A node: one module (Module I or Module II) in its own process, coupled over Zenoh.

Life of a node: open a session, show presence (liveliness ``xil/alive/node/<role>``), wait for
the controller's HELLO with the run plan, check the plan (a preset or cycle whose checksum does
not match is refused with one line, told to the controller as ABORT), run it
(``link.node.runner.NodeRun``) and wait for the next HELLO, ``runs`` times.

Whom a node trusts: a node the controller started has the run's secret from an inherited pipe
(``--secret-fd``): its session uses the run's Zenoh credential and it takes only a HELLO sealed
with the run's key. A node at another site has no secret: it listens with mutual TLS (only a
holder of a certificate of the sites' CA gets a session) and takes the run's key from the
HELLO; its session takes each participant's keys only from a certificate named for that
participant (``link.protocol.keys.site_acl``), and its own certificate must be named for its role
(``link.protocol.certs``). Without either it refuses to start unless told ``--insecure``. A file
path
or a bus is never taken from the wire: the plan's ``can_log`` is replaced by the node's own
``--can-log``, the link model comes as values (``link.emulation.delay_values``), and a plan that
names a
CAN bus or a link file is refused (one line, counted as ``malformed``); the bench's bus is
the node's own ``--can-*``.

Entry point: ``python -m link.node {I,II} --listen ... --connect ...`` (what the controller
starts and a remote site runs as ``xilbench node``); the options are defined in
``link.node.args``.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING

import zenoh

from link.node.args import add_node_arguments, session_options
from link.node.runner import NodeRun
from link.plan.runplan import RunPlan
from link.protocol import keys
from link.protocol import wire as w
from link.protocol.guard import Guard, safe_callback
from link.protocol.secrets import RunSecret, read_secret_fd
from link.protocol.sessions import SessionOptions, open_session
from link.protocol.trust import Participant, trusted_session
from sim.errors import ConfigError, LinkError, RunAbortedError, XilbenchError

if TYPE_CHECKING:
    from fmu.model import Binding
    from link.coupling.bench import BenchOptions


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
        key: w.WireKey | None = None,
        fmus: dict[str, Binding] | None = None,
    ) -> None:
        self.role = role
        self.fmus = fmus or {}
        """This site's own FMUs by role (``--fmu``), checked against each plan's."""
        self.key = key
        """The run's key (a node the controller started), or None: it comes in the HELLO
        (a node at another site, over its mutual-TLS session)."""
        self._hello_guard = Guard(key, None, self._count_bad) if key is not None else None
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
        self._plan_key: w.WireKey | None = None
        self._served: set[str] = set()
        """Run ids already taken: a HELLO of one of them again is a replay."""
        self._refused: dict[str, str] = {}
        """Run id -> why its plan was refused (each told once)."""
        self._session: zenoh.Session | None = None
        self.bad_hellos = 0
        self.bad: dict[str, int] = {}
        """Refused HELLOs by category (``link.protocol.guard.CATEGORIES``)."""

    def serve(self, hello_timeout_s: float = 60.0, runs: int = 1) -> int:
        """Wait for HELLOs and run them; 0 if every run completed, 3 if one was aborted."""
        # Hand the interpreter over quickly between the loop and the Zenoh callbacks (the
        # default 5 ms switch interval would show up in every roundtrip).
        sys.setswitchinterval(0.0005)
        session = self._session = open_session(self.opts)
        try:
            token = session.liveliness().declare_token(keys.node_alive(self.role.name))
            sub = session.declare_subscriber(
                keys.hello(self.role.name), safe_callback(self._on_hello, self._count_bad, self.log)
            )
            self.log(f"up on {self.opts.endpoints()}, waiting for a run")
            status = 0
            for _ in range(runs):
                plan, key = self._wait_hello(hello_timeout_s)
                try:
                    self.run(session, plan, key)
                except RunAbortedError as err:
                    self.log(f"run {plan.run_id} aborted: {err}")
                    status = 3
                with self._cond:
                    self._plan = self._plan_key = None
            sub.undeclare()
            token.undeclare()
            return status
        finally:
            session.close()

    def run(self, session: zenoh.Session, plan: RunPlan, key: w.WireKey) -> dict[str, object]:
        """Run one plan to its end; raises ``RunAbortedError`` after publishing what it has."""
        return NodeRun(
            session,
            self.role,
            plan,
            clock=self.clock,
            wall=self.wall,
            sleep=self.sleep,
            log=self.log,
            key=key,
            bench=self.bench,
        ).execute()

    def _count_bad(self, category: str) -> None:
        with self._cond:
            self.bad_hellos += 1
            self.bad[category] = self.bad.get(category, 0) + 1

    def _open_hello(self, payload: bytes) -> tuple[w.Message, w.WireKey] | None:
        """A HELLO this node may take, with the run's key (None: refused and counted)."""
        if self._hello_guard is not None:  # started by the controller: sealed with our key
            assert self.key is not None
            msg = self._hello_guard.open(payload, (w.Sender.CTL,))
            if msg is not None and isinstance(msg.body, dict):
                msg.body.pop("wire_key", None)
            return None if msg is None else (msg, self.key)
        try:  # at another site: the key comes with it, over the mutual-TLS session
            msg = w.decode(w.strip_tag(payload))
            if msg.header.kind != w.Kind.HELLO or msg.header.sender != w.Sender.CTL:
                raise w.DecodeError("not a HELLO of a controller")
            key = w.WireKey.from_hex(str(msg.body.pop("wire_key", "")))
            key.verify(payload)
        except w.DecodeError:
            self._count_bad("malformed")
            return None
        return msg, key

    def _on_hello(self, sample: zenoh.Sample) -> None:
        self.take_hello(sample.payload.to_bytes())

    def take_hello(self, payload: bytes) -> None:
        """A HELLO as it came from the wire: taken as the next run's plan, or refused."""
        opened = self._open_hello(payload)
        if opened is None:
            return
        msg, key = opened
        if msg.header.kind != w.Kind.HELLO:
            self._count_bad("unexpected")
            return
        run_id = msg.header.run_id
        with self._cond:
            if self._plan is not None and self._plan.run_id == run_id:
                return  # the controller repeats its HELLO until READY
            if run_id in self._served:
                self.bad_hellos += 1
                self.bad["replayed"] = self.bad.get("replayed", 0) + 1
                return
        try:
            plan = RunPlan.from_json(msg.body)
            if plan.run_id != run_id:
                raise w.DecodeError(f"run plan of {plan.run_id} in a HELLO of {run_id}")
        except XilbenchError as err:
            self._refuse(run_id, str(err), key)
            return
        from link.plan.fmus import site_mismatch

        if (why := site_mismatch(plan.fmus, self.fmus, self.role.name)) is not None:
            self._refuse(run_id, why, key)
            return
        # Never a file path from the wire: the CAN log is this node's own --can-log, the FMUs
        # its own --fmu.
        own = {role: str(b.mapping.path) for role, b in self.fmus.items()}
        plan = replace(plan, can_log=None, fmu_mappings=own)
        with self._cond:
            if self._plan is None:
                self._plan, self._plan_key = plan, key
                self._served.add(run_id)
                self._cond.notify_all()

    def _refuse(self, run_id: str, reason: str, key: w.WireKey) -> None:
        """Say once, here and to the controller, why a run's plan is not run."""
        with self._cond:
            self.bad_hellos += 1
            self.bad["malformed"] = self.bad.get("malformed", 0) + 1
            if run_id in self._refused:
                return
            if len(self._refused) >= MAX_REFUSED:  # forged HELLOs must not grow it forever
                self._refused.pop(next(iter(self._refused)))
            self._refused[run_id] = reason
        self.log(f"refused run {run_id}: {reason}")
        if self._session is not None:
            data = w.encode_text(w.Kind.ABORT, run_id, 0, 0, self.wall(), f"refused: {reason}")
            sealed = key.seal(data, w.Sender(int(self.role)), 1)
            self._session.put(keys.run_ctl(run_id, self.role.name), sealed)

    def _wait_hello(self, timeout_s: float) -> tuple[RunPlan, w.WireKey]:
        with self._cond:
            if not self._cond.wait_for(lambda: self._plan is not None, timeout_s):
                raise LinkError(
                    f"no run controller contacted node {self.role.name} on "
                    f"{self.opts.endpoints()} within {timeout_s:g} s"
                )
            assert self._plan is not None and self._plan_key is not None
            return self._plan, self._plan_key


def node_session(args: argparse.Namespace, secret: RunSecret | None) -> SessionOptions:
    """The node's session and whom it trusts (``link.protocol.trust``): the run's credential
    when the controller started it on its machine; between sites its certificate's name, or
    with ``--insecure`` no peer's puts on its own keys."""
    opts = session_options(args)
    return trusted_session(
        Participant(f"node {args.role}", args.role, [args.role]),
        opts,
        credential=secret.usrpwd(args.role) if secret is not None and secret.passwords else None,
        insecure=args.insecure,
        placement_checked=secret is not None,
        via_router=opts.mode == "client",
    )


def run_node(args: argparse.Namespace) -> int:
    """Serve ``args.runs`` runs; 0 if all completed, 3 if one was aborted."""
    if not args.listen and not args.connect:
        raise ConfigError("node: give --listen and/or --connect endpoints")
    fmus = node_fmus(args.role, args.fmu)  # read and checked before anything comes up
    secret = read_secret_fd(args.secret_fd) if args.secret_fd is not None else None
    opts = node_session(args, secret)
    if opts.tls is not None:
        from link.protocol.tls_probe import log_tls_refusals

        log_tls_refusals()  # a peer this node's TLS refuses is told in its log
    bench = None
    if args.can_interface or args.can_channel or args.can_bitrate or args.can_log:
        from hw.bus import spec_from_options
        from link.coupling.bench import BenchOptions

        if args.role != "II":
            raise ConfigError("node I: the --can-* options belong to node II (the bench)")
        bus = spec_from_options(
            args.can_interface, args.can_channel, args.can_bitrate, where="xilbench node II"
        )
        bench = BenchOptions(bus, args.can_log)
    node = Node(
        w.Role[args.role],
        opts,
        bench=bench,
        key=secret.key if secret is not None else None,
        fmus=fmus,
    )
    return node.serve(hello_timeout_s=args.wait, runs=args.runs)


def node_fmus(role: str, options: list[str]) -> dict[str, Binding]:
    """The node's own ``--fmu`` FMUs, read and bound before it comes up (one line if not)."""
    from link.plan.fmus import NODE_ROLES, bind_role, parse_fmu_options

    fmus = parse_fmu_options(options, f"xilbench node {role}")
    for fmu_role in fmus:
        if fmu_role not in NODE_ROLES[role]:
            raise ConfigError(f"xilbench node {role}: --fmu {fmu_role} belongs to another node")
    return {fmu_role: bind_role(fmu_role, path) for fmu_role, path in fmus.items()}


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
