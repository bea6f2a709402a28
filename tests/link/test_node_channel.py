"""A node's coupling channel (``link.node.channel.CouplingChannel``) between two real Zenoh sessions
on 127.0.0.1 in this process: Module I's demands reach Module II's inbox, II's echoes and
feedback come back, and what is not sealed by the peer, not fresh, of the wrong kind or
outside the run is refused and counted, the inbox untouched."""

from __future__ import annotations

import dataclasses
import itertools
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any, cast

import pytest
import zenoh

from link.emulation.delay_spec import parse_link_spec
from link.node.channel import CouplingChannel
from link.node.control import RunState
from link.node.tables import TablePublisher
from link.plan.runplan import RunPlan
from link.protocol import keys
from link.protocol import wire as w
from link.protocol.guard import SealedSession, Sealer
from link.protocol.sessions import SessionOptions, local_endpoint, open_session
from sim.cycles import load_cycle
from sim.presets import load_preset

N = 20
MS = 1_000_000


def wait_until(done: Callable[[], bool], what: str, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout_s} s")
        time.sleep(0.005)


@dataclasses.dataclass
class Side:
    raw: zenoh.Session
    channel: CouplingChannel

    @property
    def state(self) -> RunState:
        return self.channel.state


def node_side(raw: zenoh.Session, plan: RunPlan, role: w.Role, key: w.WireKey) -> Side:
    clock = time.monotonic_ns
    seqs = itertools.count(1)
    session = SealedSession(raw, Sealer(key, w.Sender(int(role))))
    state = RunState(plan.run_id, role, clock, key)
    tables = TablePublisher(
        cast(zenoh.Session, session), plan.run_id, role, 1000, clock=clock, next_seq=lambda: 0
    )
    draw = parse_link_spec(plan.link).draw(plan.n_exchanges + 1, plan.seed)
    channel = CouplingChannel(
        session, plan, state, draw, tables, clock=clock, next_seq=lambda: next(seqs)
    )
    return Side(raw, channel)


def connected(a: zenoh.Session, b: zenoh.Session, rid: str) -> None:
    """Until each session's subscriptions are known to the other: a probe subscriber declared
    after the channel's, pinged until it answers (declarations travel in order)."""
    for src, dst in ((a, b), (b, a)):
        got = threading.Event()
        sub = dst.declare_subscriber(f"xil/{rid}/probe", lambda _s, got=got: got.set())
        deadline = time.monotonic() + 10.0
        while not got.is_set():
            assert time.monotonic() < deadline, "the two sessions never met"
            src.put(f"xil/{rid}/probe", b"")
            time.sleep(0.01)
        sub.undeclare()


@pytest.fixture(scope="module")
def sessions() -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    ep = local_endpoint()
    a = open_session(SessionOptions(listen=(ep,)))
    b = open_session(SessionOptions(connect=(ep,)))
    yield a, b
    b.close()
    a.close()


BASE_PLAN = RunPlan(
    run_id="placeholder",
    mode="accelerated",
    n_exchanges=N,
    preset=load_preset("default"),
    cycle=load_cycle("wltc-class1"),
)
_runs = itertools.count(1)


@pytest.fixture
def pair(sessions, request) -> Iterator[tuple[Side, Side, w.WireKey]]:
    """Module I on one session, Module II on the other, in a fresh run (own keys)."""
    params: dict[str, Any] = getattr(request, "param", {})
    plan = dataclasses.replace(BASE_PLAN, run_id=f"r-chan-{next(_runs)}", **params)
    key = w.WireKey.fresh()
    one, two = (
        node_side(sessions[0], plan, w.Role.I, key),
        node_side(sessions[1], plan, w.Role.II, key),
    )
    for side in (one, two):
        side.channel.open()
        if side.channel.queue is not None:
            side.channel.queue.start()
    connected(one.raw, two.raw, plan.run_id)
    yield one, two, key
    for side in (one, two):
        side.channel.close()


def rec(s: int, a: float = 0.0, b: float = 0.0) -> w.CouplingRecord:
    return w.CouplingRecord(s, s, time.monotonic_ns(), a, b)


def test_demands_reach_the_peer_and_echoes_and_feedback_come_back(pair):
    one, two, _ = pair
    one.channel.send(4, [rec(s, 10.0 + s, 1.0) for s in range(5)])
    wait_until(lambda: one.state.counters.echoes == 5, "the echoes of 5 demands")
    inbox = two.channel.inbox
    assert list(inbox.got[:5]) == [True] * 5 and not inbox.got[5:].any()
    assert list(inbox.a[:5]) == [10.0, 11.0, 12.0, 13.0, 14.0]
    assert two.state.counters.received == 5 and two.state.counters.bad_messages == 0
    batch = one.channel.echo_log.tables.link.take()
    assert batch is not None and list(batch.columns["seq"]) == [0, 1, 2, 3, 4]
    assert (batch.columns["rtt_s"] >= 0).all()
    # Module I's feedback records run 0 .. N.
    two.channel.send(N, [rec(N, 3.0, 4.0)])
    wait_until(lambda: bool(one.channel.inbox.got[N]), "feedback record N")
    assert one.state.counters.bad_messages == 0 and two.state.counters.bad_messages == 0


def put_demand(side: Side, sealed: bytes) -> None:
    side.raw.put(keys.coupling(side.channel.plan.run_id, "demand"), sealed)


def demand(side: Side, records: list[w.CouplingRecord], kind: w.Kind = w.Kind.DEMAND) -> bytes:
    return w.encode_coupling(kind, side.channel.plan.run_id, 0, 0, 0, records)


def test_records_not_sealed_by_the_peer_or_not_fresh_are_refused_and_counted(pair):
    one, two, key = pair
    # Positive controls: the channel's own demand, and one sealed as Module I put straight on
    # the key as the attempts below are.
    one.channel.send(0, [rec(0, 1.0)])
    wait_until(lambda: bool(two.channel.inbox.got[0]), "the channel's demand")
    good = key.seal(demand(one, [rec(6, 6.0)]), w.Sender.I, 1000)
    put_demand(one, good)
    wait_until(lambda: bool(two.channel.inbox.got[6]), "a demand put on the key")
    bad = two.state.counters.bad
    attempts = [
        (w.WireKey.fresh().seal(demand(one, [rec(1, 66.0)]), w.Sender.I, 1001), "forged"),
        (key.seal(demand(one, [rec(2, 66.0)]), w.Sender.II, 1002), "forged"),  # II's own seal
        (good, "replayed"),
        (key.seal(demand(one, [rec(3, 66.0)]), w.Sender.I, 999), "replayed"),  # older number
        (key.seal(demand(one, [rec(4, 66.0)], w.Kind.FEEDBACK), w.Sender.I, 1003), "unexpected"),
        (key.seal(demand(one, [rec(N, 66.0), rec(N + 5, 66.0)]), w.Sender.I, 1004), "out_of_range"),
        (b"\x00" * 40, "forged"),
    ]
    for sealed, category in attempts:
        before = bad[category]
        put_demand(one, sealed)
        wait_until(lambda c=category, n=before: bad[c] > n, f"refused as {category}")
    assert bad["forged"] == 3 and bad["replayed"] == 2
    assert bad["unexpected"] == 1 and bad["out_of_range"] == 2
    assert two.state.counters.bad_messages == 8
    inbox = two.channel.inbox
    assert list(inbox.got[:7]) == [True, False, False, False, False, False, True]
    assert 66.0 not in inbox.a and two.state.counters.received == 2


def test_an_echo_not_sealed_by_module_ii_is_refused(pair):
    one, two, key = pair
    rid = one.channel.plan.run_id
    echo = w.encode_echo(rid, 0, 0, 0, [w.EchoRecord(0, 0, 1, 0)])
    one.channel.send(0, [rec(0)])  # positive control: the real echo of demand 0
    wait_until(lambda: one.state.counters.echoes == 1, "the echo of demand 0")
    for sealed in (key.seal(echo, w.Sender.I, 10**6), w.WireKey.fresh().seal(echo, w.Sender.II, 1)):
        before = one.state.counters.bad["forged"]
        two.raw.put(keys.coupling(rid, "echo"), sealed)
        wait_until(lambda n=before: one.state.counters.bad["forged"] > n, "a forged echo")
    assert one.state.counters.echoes == 1


@pytest.mark.parametrize("pair", [{"mode": "realtime", "link": "fixed:0.05"}], indirect=True)
def test_real_time_holds_each_record_and_echo_for_the_drawn_delay(pair):
    one, two, _ = pair
    t0 = time.monotonic_ns()
    one.channel.send(0, [rec(0, 7.0)])
    wait_until(lambda: two.channel.inbox.got[0], "demand 0 received")
    with two.state.cond:  # received, but held back for its 50 ms (unless they have passed)
        held = two.channel.inbox.latest == -1
        early = time.monotonic_ns() - t0 < 45 * MS
    assert held or not early
    wait_until(lambda: two.channel.inbox.latest == 0, "demand 0 delivered")
    assert time.monotonic_ns() - t0 >= 50 * MS
    wait_until(lambda: one.state.counters.echoes == 1, "its echo")
    batch = one.channel.echo_log.tables.link.take()
    assert batch is not None and batch.columns["rtt_s"][0] >= 0.1  # 50 ms there, 50 back
    assert two.channel.in_flight_done() is False  # demands 1 .. N−1 never came
