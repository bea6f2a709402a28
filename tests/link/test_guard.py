"""The wire's seal and the receiving checks (no run needed): forged, replayed, wrong sender,
out of range, a HELLO without the key, a file path in a plan, callback errors; the run's
secret through a pipe and the credential file's short life."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from link.node.process import Node
from link.plan.request import RunRequest
from link.plan.runplan import RunPlan, resolve
from link.protocol import wire as w
from link.protocol.guard import BadInput, Guard, safe_callback, suspect_reasons
from link.protocol.sessions import SessionOptions
from link.record.collector import Collector

RID = "20261216-000000-A2-abcd"


def _plan(**kw: Any) -> RunPlan:
    plan = resolve(RunRequest(config="A2", duration_s=1.0, **kw), lambda _: RID).plan
    return plan


def _abort(key: w.WireKey, seq: int, sender: w.Sender = w.Sender.CTL) -> bytes:
    return key.seal(w.encode_text(w.Kind.ABORT, RID, 0, 0, 0, "stop"), sender, seq)


def test_the_seal_covers_header_and_payload() -> None:
    key = w.WireKey.fresh()
    sealed = _abort(key, 7)
    msg = key.open(sealed, RID)
    assert msg.header.sender == w.Sender.CTL and msg.header.seq == 7 and msg.body == "stop"
    assert len(sealed) == len(w.encode_text(w.Kind.ABORT, RID, 0, 0, 0, "stop")) + 16
    for i in (0, 4, 10, len(sealed) - 20, len(sealed) - 1):  # header, payload and tag
        bad = bytearray(sealed)
        bad[i] ^= 1
        with pytest.raises(w.DecodeError):
            key.open(bytes(bad), RID)
    with pytest.raises(w.BadMacError):
        w.WireKey.fresh().open(sealed, RID)
    assert key.hex() not in repr(key)


def test_guard_drops_forged_replayed_and_misplaced_messages() -> None:
    key, bad = w.WireKey.fresh(), BadInput()
    guard = Guard(key, RID, bad.add)
    assert guard.open(_abort(key, 1), (w.Sender.CTL,)) is not None
    assert guard.open(_abort(key, 1), (w.Sender.CTL,)) is None  # the same message again
    assert guard.open(_abort(key, 2), (w.Sender.CTL,)) is not None
    assert guard.open(_abort(w.WireKey.fresh(), 3), (w.Sender.CTL,)) is None  # no key
    assert guard.open(_abort(key, 3, w.Sender.II), (w.Sender.CTL,)) is None  # II as ctl
    assert guard.open(b"XB\x02" + bytes(40), (w.Sender.CTL,)) is None  # garbage: no tag
    assert guard.open(b"XB\x02", (w.Sender.CTL,)) is None  # too short to hold one
    assert bad.as_dict() == {
        "forged": 3,
        "replayed": 1,
        "malformed": 1,
        "unexpected": 0,
        "out_of_range": 0,
        "callback_errors": 0,
    }
    assert suspect_reasons(bad.as_dict()) == ["3 forged message(s)", "1 replayed message(s)"]
    assert suspect_reasons({"malformed": 11}) == ["11 bad messages (more than 10)"]
    assert suspect_reasons({"malformed": 3}) == []


def _hello(key: w.WireKey, plan: RunPlan, seq: int, **extra: Any) -> bytes:
    body = {**plan.to_json(), **extra}
    return key.seal(w.encode_json(w.Kind.HELLO, plan.run_id, 0, 0, body), w.Sender.CTL, seq)


def test_a_started_node_takes_only_a_hello_sealed_with_its_key() -> None:
    key = w.WireKey.fresh()
    node = Node(w.Role.II, SessionOptions(), key=key, log=lambda _: None)
    plan = replace(_plan(), can_log="/tmp/outsider-chose-this.blf")
    node.take_hello(_hello(w.WireKey.fresh(), plan, 1))
    assert node._plan is None and node.bad == {"forged": 1}
    # The plan's own to_json() sends no CAN log path; a forged one is dropped, not taken.
    assert "can_log" not in plan.to_json()
    node.take_hello(_hello(key, plan, 2, can_log="/tmp/outsider-chose-this.blf"))
    assert node._plan is not None and node._plan.run_id == RID
    assert node._plan.can_log is None  # never a file path from the wire
    node._plan = None  # the run is over
    node.take_hello(_hello(key, plan, 2))  # recorded and replayed
    node.take_hello(_hello(key, plan, 3))  # a fresh HELLO of a run already served
    assert node._plan is None and node.bad == {"forged": 1, "replayed": 2}


def test_a_remote_node_takes_the_key_from_the_hello() -> None:
    node = Node(w.Role.II, SessionOptions(), log=lambda _: None)
    key, plan = w.WireKey.fresh(), _plan()
    node.take_hello(_hello(key, plan, 1))  # no key in it
    good = _hello(key, plan, 2, wire_key=key.hex())
    tampered = bytearray(good)
    tampered[30] ^= 1
    node.take_hello(bytes(tampered))
    assert node._plan is None and node.bad == {"malformed": 2}
    node.take_hello(good)
    assert node._plan is not None and node._plan_key is not None
    assert node._plan_key.hex() == key.hex()


def _batch(table: w.Table, first: int, rows: int, **cols: np.ndarray) -> w.TableBatch:
    columns = cols or {"time_s": (first + np.arange(rows)) * 0.01, "x": np.ones(rows)}
    return w.TableBatch(table, w.Role.I, first, columns)


def test_collector_refuses_batches_outside_the_run() -> None:
    seen: list[int] = []
    col = Collector(lambda t, c: seen.append(len(t)), n_exchanges=301)
    assert col.add(_batch(w.Table.SIGNALS, 0, 100)) is None
    assert "expected 100" in str(col.add(_batch(w.Table.SIGNALS, 0, 100)))  # again
    assert "beyond" in str(col.add(_batch(w.Table.SIGNALS, 100, 10_001)))
    other = _batch(w.Table.SIGNALS, 100, 5, time_s=np.zeros(5), y=np.zeros(5))
    assert "other columns" in str(col.add(other))
    link = _batch(w.Table.LINK, 0, 2, seq=np.array([0.0, 5000.0]), rtt_s=np.zeros(2))
    assert "outside the run" in str(col.add(link))
    assert col.rows == {(w.Table.SIGNALS, w.Role.I): 100}
    assert len(col.frame(w.Table.SIGNALS, w.Role.I)) == 100


def test_no_exception_escapes_a_callback() -> None:
    bad = BadInput()
    told: list[str] = []

    def broken(sample: Any) -> None:
        raise StopIteration

    class Sample:
        key_expr = "xil/r/data/I/signals"

    cb = safe_callback(broken, bad.add, told.append)
    cb(Sample())  # type: ignore[arg-type]
    cb(Sample())  # type: ignore[arg-type]
    assert bad.counts["callback_errors"] == 2 and len(told) == 1


def test_a_real_time_run_over_its_lateness_budget_says_so() -> None:
    from link.runs.finish import _check_lateness
    from tests.linkhelp import Recorder

    obs = Recorder()
    health = {"I": {"p99_lateness_s": 0.0004}, "II": {"p99_lateness_s": 0.385}}
    _check_lateness(health, obs)
    assert health["I"]["over_budget"] is False and health["II"]["over_budget"] is True
    assert obs.events == [
        ("warning", "node II: p99 loop lateness 385.00 ms exceeds its budget of 1 ms")
    ]


def test_the_secret_goes_through_a_pipe_never_a_command_line(tmp_path: Any) -> None:
    import os

    from link.controller.local_nodes import LocalNodes
    from link.plan.options import NodePlacement
    from link.protocol.secrets import RunSecret, read_secret_fd

    secret = RunSecret.fresh()
    nodes = LocalNodes(NodePlacement(), tmp_path, lambda *_: None, secret=secret)
    cmd = " ".join(nodes.command(w.Role.II, "tcp/127.0.0.1:1", [], 9))
    assert secret.key.hex() not in cmd and not any(p in cmd for p in secret.passwords.values())
    assert "--secret-fd 9" in cmd
    fd = secret.pipe()
    got = read_secret_fd(fd)  # what the node reads (and closes)
    assert got.key.hex() == secret.key.hex() and got.passwords == secret.passwords
    with pytest.raises(OSError):
        os.fstat(fd)


def test_the_credential_file_exists_only_while_a_session_opens() -> None:
    import tempfile
    from pathlib import Path

    from link.protocol.secrets import RunSecret
    from link.protocol.sessions import local_endpoint, open_session

    before = set(Path(tempfile.gettempdir()).glob("xil-usr-*"))
    session = open_session(
        SessionOptions(listen=(local_endpoint(),), auth=RunSecret.fresh().usrpwd("ctl"))
    )
    try:
        assert set(Path(tempfile.gettempdir()).glob("xil-usr-*")) == before
    finally:
        session.close()
