"""A node's view of its run's control (``link.node.control.RunState``), driven by real Zenoh
samples: START / STOP / ABORT from the controller, READY / DONE / ABORT from the peer, the
run's liveliness tokens, and every refusal counted by category."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from link.node.control import RunState
from link.protocol import keys
from link.protocol import wire as w
from sim.errors import RunAbortedError
from tests.linkhelp import SampleTap

RID = "r-state"


@pytest.fixture(scope="module")
def tap() -> Iterator[SampleTap]:
    t = SampleTap()
    yield t
    t.close()


@pytest.fixture
def key() -> w.WireKey:
    return w.WireKey.fresh()


@pytest.fixture
def state(key: w.WireKey) -> RunState:
    """Module I's state: its peer is II."""
    return RunState(RID, w.Role.I, lambda: 0, key)


def start(at_ns: int, rid: str = RID) -> bytes:
    return w.encode_start(rid, 0, 0, at_ns)


def text(kind: w.Kind, body: str, rid: str = RID) -> bytes:
    return w.encode_text(kind, rid, 0, 0, 0, body)


def ctl(tap: SampleTap, st: RunState, who: str, sealed: bytes) -> None:
    st.on_ctl(tap.put(keys.run_ctl(RID, who), sealed))


def bad(st: RunState) -> dict[str, int]:
    return {k: v for k, v in st.counters.bad.items() if v}


def test_start_and_stop_from_the_controller(tap: SampleTap, state: RunState, key: w.WireKey):
    assert not state.ended() and state.start_wall_ns is None
    ctl(tap, state, "ctl", key.seal(start(123_456), w.Sender.CTL, 1))
    assert state.start_wall_ns == 123_456
    assert not state.ended()
    ctl(tap, state, "ctl", key.seal(text(w.Kind.STOP, "operator"), w.Sender.CTL, 1))
    assert state.stop_requested and state.ended()
    state.check_abort()  # a stop is not an abort
    assert state.counters.bad_messages == 0


def test_a_repeated_or_older_command_is_refused_as_replayed(
    tap: SampleTap, state: RunState, key: w.WireKey
):
    first = key.seal(start(1_000), w.Sender.CTL, 5)
    ctl(tap, state, "ctl", first)
    ctl(tap, state, "ctl", first)  # the same bytes again
    ctl(tap, state, "ctl", key.seal(start(2_000), w.Sender.CTL, 4))  # older number
    assert state.start_wall_ns == 1_000
    assert bad(state) == {"replayed": 2} and state.counters.bad_messages == 2
    # A newer START is a new command (the sequence is per sender and kind).
    ctl(tap, state, "ctl", key.seal(start(3_000), w.Sender.CTL, 6))
    assert state.start_wall_ns == 3_000
    # STOP's numbers are its own: number 1 is fresh although START's reached 6.
    ctl(tap, state, "ctl", key.seal(text(w.Kind.STOP, "x"), w.Sender.CTL, 1))
    assert state.stop_requested and state.counters.bad_messages == 2


def test_only_the_controller_starts_or_stops(tap: SampleTap, state: RunState, key: w.WireKey):
    ctl(tap, state, "II", key.seal(start(9), w.Sender.II, 1))
    ctl(tap, state, "II", key.seal(text(w.Kind.STOP, "peer"), w.Sender.II, 1))
    assert state.start_wall_ns is None and not state.stop_requested
    assert bad(state) == {"unexpected": 2}
    # The peer's READY and DONE are expected and change nothing; the controller's are not.
    ready = w.encode_json(w.Kind.READY, RID, 0, 0, {"pid": 1})
    ctl(tap, state, "II", key.seal(ready, w.Sender.II, 1))
    assert state.counters.bad_messages == 2
    ctl(tap, state, "ctl", key.seal(ready, w.Sender.CTL, 1))
    assert bad(state) == {"unexpected": 3}


def test_a_command_sealed_by_someone_else_is_forged(
    tap: SampleTap, state: RunState, key: w.WireKey
):
    # Positive control: the same START, sealed by the controller, is taken.
    ctl(tap, state, "ctl", key.seal(start(7), w.Sender.CTL, 1))
    assert state.start_wall_ns == 7
    ctl(tap, state, "ctl", key.seal(start(8), w.Sender.II, 2))  # the peer posing as ctl
    ctl(tap, state, "ctl", w.WireKey.fresh().seal(start(9), w.Sender.CTL, 3))  # other key
    ctl(tap, state, "ctl", key.seal(start(10, rid="other"), w.Sender.CTL, 4))  # other run
    ctl(tap, state, "ctl", b"not a message")
    ctl(tap, state, "x", key.seal(start(11), w.Sender.CTL, 5))  # no such participant
    assert state.start_wall_ns == 7
    assert bad(state) == {"forged": 2, "malformed": 2, "unexpected": 1}
    assert state.counters.bad_messages == 5


def test_abort_keeps_the_first_reason(tap: SampleTap, state: RunState, key: w.WireKey):
    ctl(tap, state, "II", key.seal(text(w.Kind.ABORT, "bench tripped"), w.Sender.II, 1))
    expected = f"aborted by {keys.run_ctl(RID, 'II')}: bench tripped"
    assert state.abort_reason == expected and state.ended()
    ctl(tap, state, "ctl", key.seal(text(w.Kind.ABORT, "operator"), w.Sender.CTL, 1))
    state.abort("a later consequence")
    with pytest.raises(RunAbortedError, match="bench tripped"):
        state.check_abort()
    assert state.abort_reason == expected


def test_the_peers_token_arriving_and_leaving(tap: SampleTap, state: RunState):
    appeared, gone = tap.token(keys.run_alive(RID, "II"))
    state.on_alive(appeared)
    assert state.peer_seen and state.abort_reason is None
    state.on_alive(gone)
    assert state.abort_reason == "lost node II (liveliness token dropped)"


def test_a_token_that_leaves_after_a_stop_is_no_loss(
    tap: SampleTap, state: RunState, key: w.WireKey
):
    ctl(tap, state, "ctl", key.seal(text(w.Kind.STOP, "done"), w.Sender.CTL, 1))
    appeared, gone = tap.token(keys.run_alive(RID, "II"))
    state.on_alive(appeared)
    state.on_alive(gone)
    assert state.stop_requested and state.abort_reason is None


def test_own_token_is_ignored_the_controllers_loss_aborts(tap: SampleTap, state: RunState):
    own_up, own_gone = tap.token(keys.run_alive(RID, "I"))
    state.on_alive(own_up)
    state.on_alive(own_gone)
    assert not state.peer_seen and state.abort_reason is None
    _, ctl_gone = tap.token(keys.run_alive(RID, "ctl"))
    state.on_alive(ctl_gone)
    assert state.abort_reason == "lost the run controller (liveliness token dropped)"
    _, peer_gone = tap.token(keys.run_alive(RID, "II"))
    state.on_alive(peer_gone)  # a consequence: the first reason stays
    assert state.abort_reason.startswith("lost the run controller")


def test_counters_report_every_category(state: RunState):
    state.count_bad("out_of_range", 3)
    state.count_bad()
    d = state.counters.as_dict()
    assert d["bad_messages"] == 4
    assert d["bad"]["out_of_range"] == 3 and d["bad"]["malformed"] == 1
    assert set(d["bad"]) == {
        "forged", "replayed", "malformed", "unexpected", "out_of_range", "callback_errors"
    }  # fmt: skip
