"""The controller's view of its nodes (``link.controller.watch.RunWatch``), driven by real Zenoh
samples: TABLE batches into the collector, READY / DONE / ABORT, liveliness, the reason a run
must stop, and every refusal counted."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import numpy as np
import pytest

from link.controller.watch import RunWatch
from link.protocol import keys
from link.protocol import wire as w
from link.record.collector import Collector
from tests.linkhelp import SampleTap

RID = "r-watch"
N = 10


@pytest.fixture(scope="module")
def tap() -> Iterator[SampleTap]:
    t = SampleTap()
    yield t
    t.close()


@pytest.fixture
def key() -> w.WireKey:
    return w.WireKey.fresh()


@pytest.fixture
def watch(key: w.WireKey) -> RunWatch:
    return RunWatch(RID, Collector(None, n_exchanges=N), threading.Event(), key)


def signals(role: w.Role, first: int, rows: int, table: w.Table = w.Table.SIGNALS) -> bytes:
    cols = {"step": np.arange(first, first + rows, dtype=float)}
    return w.encode_table(RID, 0, first, 0, w.TableBatch(table, role, first, cols))


def data(tap: SampleTap, rw: RunWatch, role: str, table: str, sealed: bytes) -> None:
    rw.on_data(tap.put(f"xil/{RID}/data/{role}/{table}", sealed))


def ctl(tap: SampleTap, rw: RunWatch, who: str, sealed: bytes) -> None:
    rw.on_ctl(tap.put(keys.run_ctl(RID, who), sealed))


def rows(rw: RunWatch, role: w.Role) -> int:
    return rw.collector.rows.get((w.Table.SIGNALS, role), 0)


def test_a_batch_from_the_node_its_key_names_is_collected(
    tap: SampleTap, watch: RunWatch, key: w.WireKey
):
    data(tap, watch, "II", "signals", key.seal(signals(w.Role.II, 0, 4), w.Sender.II, 1))
    data(tap, watch, "II", "signals", key.seal(signals(w.Role.II, 4, 3), w.Sender.II, 2))
    assert rows(watch, w.Role.II) == 7 and watch.bad_messages == 0
    assert watch.bad.total() == 0


def test_batches_that_do_not_fit_their_key_or_the_run_are_refused(
    tap: SampleTap, watch: RunWatch, key: w.WireKey
):
    ok = signals(w.Role.I, 0, 2)
    data(tap, watch, "I", "signals", key.seal(ok, w.Sender.I, 1))  # positive control
    assert rows(watch, w.Role.I) == 2
    data(tap, watch, "II", "signals", key.seal(ok, w.Sender.II, 1))  # I's rows on II's key
    data(tap, watch, "I", "link", key.seal(signals(w.Role.I, 2, 1), w.Sender.I, 2))  # table
    data(tap, watch, "I", "signals", key.seal(ok, w.Sender.II, 3))  # II's seal on I's key
    data(tap, watch, "I", "signals", key.seal(signals(w.Role.I, 2, N), w.Sender.I, 4))  # > N
    data(tap, watch, "I", "signals", key.seal(ok, w.Sender.I, 4))  # replayed number
    ctl_msg = key.seal(w.encode_text(w.Kind.STOP, RID, 0, 0, 0, "x"), w.Sender.I, 5)
    data(tap, watch, "I", "signals", ctl_msg)  # not a TABLE
    data(tap, watch, "X", "signals", key.seal(ok, w.Sender.I, 6))  # no such node
    assert rows(watch, w.Role.I) == 2 and rows(watch, w.Role.II) == 0
    assert watch.bad.as_dict() == {
        "forged": 1, "replayed": 1, "malformed": 0, "unexpected": 4,
        "out_of_range": 1, "callback_errors": 0,
    }  # fmt: skip
    assert watch.bad_messages == 7


def test_ready_done_and_what_each_node_said(tap: SampleTap, watch: RunWatch, key: w.WireKey):
    def say(who: str, kind: w.Kind, body: dict[str, int], seq: int) -> None:
        msg = w.encode_json(kind, RID, 0, 0, body)
        ctl(tap, watch, who, key.seal(msg, w.Sender[who], seq))

    say("I", w.Kind.READY, {"pid": 11}, 1)
    say("II", w.Kind.READY, {"pid": 22}, 1)
    assert set(watch.ready) == {"I", "II"} and not watch.done
    say("I", w.Kind.DONE, {"steps": 10}, 1)
    assert watch.node_info() == {"I": {"pid": 11, "steps": 10}, "II": {"pid": 22}}
    # Our own commands on the controller's key are not read back, whatever they hold.
    ctl(tap, watch, "ctl", b"anything")
    # A node may not send what only the controller sends.
    ctl(tap, watch, "II", key.seal(w.encode_text(w.Kind.STOP, RID, 0, 0, 0, "x"), w.Sender.II, 1))
    assert watch.bad.as_dict()["unexpected"] == 1 and watch.bad_messages == 1
    assert watch.abort_reason is None


def abort(tap: SampleTap, rw: RunWatch, key: w.WireKey, who: str, why: str, seq: int) -> None:
    msg = w.encode_text(w.Kind.ABORT, RID, 0, 0, 0, why)
    ctl(tap, rw, who, key.seal(msg, w.Sender[who], seq))


def test_the_first_fault_wins(tap: SampleTap, watch: RunWatch, key: w.WireKey):
    abort(tap, watch, key, "II", "bench tripped", 1)
    abort(tap, watch, key, "I", "peer went quiet", 1)
    assert watch.abort_reason == "node II: bench tripped"
    assert watch.aborted == {"II": "bench tripped", "I": "peer went quiet"}
    assert watch.settled() is True


def test_a_lost_token_then_the_nodes_own_abort_reason(
    tap: SampleTap, watch: RunWatch, key: w.WireKey
):
    watch.running = True
    for who in ("I", "II"):
        appeared, _ = tap.token(keys.run_alive(RID, who))
        watch.on_alive(appeared)
    assert watch.present == {"I", "II"} and not watch.settled()
    _, gone = tap.token(keys.run_alive(RID, "II"))
    watch.on_alive(gone)
    assert watch.abort_reason == "lost node II (it stopped answering)"
    assert watch.present == {"I"}
    # II said why before it left: that beats the loss of its token...
    abort(tap, watch, key, "II", "lost node I (liveliness token dropped)", 1)
    assert watch.abort_reason == "lost node I (liveliness token dropped)"  # taken as said
    # ...once: a later ABORT does not replace it.
    abort(tap, watch, key, "I", "something else", 1)
    assert watch.abort_reason == "lost node I (liveliness token dropped)"


def test_a_token_that_goes_is_a_loss_only_while_running_and_not_done(
    tap: SampleTap, key: w.WireKey
):
    def lose(running: bool, stopping: bool, done: bool) -> str | None:
        stop = threading.Event()
        rw = RunWatch(RID, Collector(None, n_exchanges=N), stop, key)
        rw.running = running
        if stopping:
            stop.set()
        if done:
            rw.done["I"] = {}
        appeared, gone = tap.token(keys.run_alive(RID, "I"))
        rw.on_alive(appeared)
        rw.on_alive(gone)
        assert rw.present == set() and rw.settled()
        return rw.abort_reason

    assert lose(running=True, stopping=False, done=False) == "lost node I (it stopped answering)"
    assert lose(running=False, stopping=False, done=False) is None  # before START
    assert lose(running=True, stopping=True, done=False) is None  # after STOP
    assert lose(running=True, stopping=False, done=True) is None  # after its DONE
