"""An outsider on the same machine against a running networked run (real Zenoh sessions on
loopback): without the run's credential it gets no session at all; with the credential but
without the message key, its forged ABORT, STOP, demand records and table batch are refused,
counted and mark the run suspect; replayed genuine messages are dropped as replays. (The
access control between sites: ``test_attacks_acl.py``.)

Every "gets nothing" is preceded by a positive control: the same client code with the right
credential, certificate or key hears the run (or gets its messages through) on the same
endpoints at the same time; the window the outsider is given is measured from that control,
and the wait ends at once if the outsider does get something."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh

from link.protocol import keys
from link.protocol import wire as w
from link.protocol.secrets import RunSecret
from link.protocol.sessions import SessionOptions, UsrPwd, open_session
from link.run import RunRequest, execute_run
from store import load_run
from tests.linkhelp import Recorder, configs_file, wait_until

pytestmark = pytest.mark.slow


@pytest.fixture
def secrets(monkeypatch: pytest.MonkeyPatch) -> list[RunSecret]:
    """The run's secret as the controller makes it (the test plays an insider's thief)."""
    made: list[RunSecret] = []
    fresh = RunSecret.fresh

    def spy() -> RunSecret:
        made.append(fresh())
        return made[-1]

    monkeypatch.setattr("link.controller.controller.RunSecret.fresh", spy)
    return made


class LiveRun:
    """A 3 s real-time A2 (toy model) in a thread, and the endpoints of its nodes."""

    def __init__(self, tmp: Path) -> None:
        self.obs = Recorder()
        self.result: list[Path] = []
        req = RunRequest(
            config="A2",
            duration_s=3.0,
            mode="realtime",
            runs_dir=tmp / "runs",
            options={"model": "toy"},
            config_file=configs_file(tmp),
        )
        self.thread = threading.Thread(
            target=lambda: self.result.append(execute_run(req, self.obs))
        )
        self.thread.start()
        assert self.obs.started.wait(30), self.obs.events

    @property
    def rid(self) -> str:
        assert self.obs.run_id is not None
        return self.obs.run_id

    def outsider(self, auth: UsrPwd | None) -> zenoh.Session:
        return open_session(SessionOptions(connect=tuple(self.obs.endpoints()), auth=auth))

    def finish(self) -> Any:
        self.thread.join(30)
        assert self.result, self.obs.events
        return load_run(self.result[0])


class Heard:
    """What a session hears on the key space, as (key, payload), in order."""

    def __init__(self, session: zenoh.Session) -> None:
        self.lock = threading.Lock()
        self.got: list[tuple[str, bytes]] = []
        self.sub = session.declare_subscriber("xil/**", self._add)

    def _add(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.got.append((str(sample.key_expr), sample.payload.to_bytes()))

    def of_run(self, rid: str) -> list[tuple[str, bytes]]:
        with self.lock:
            return [(k, v) for k, v in self.got if k.startswith(f"xil/{rid}/")]

    def payloads(self) -> set[bytes]:
        with self.lock:
            return {v for _, v in self.got}


@pytest.fixture
def live(tmp_path: Path, secrets: list[RunSecret]) -> Iterator[LiveRun]:
    run = LiveRun(tmp_path)
    yield run
    run.thread.join(30)


def test_a_session_without_the_credential_gets_nothing(
    live: LiveRun, secrets: list[RunSecret]
) -> None:
    """The control: the same client code with node I's credential, on the same endpoints at
    the same time, hears the run; the outsider is given until it has heard 100 more of the
    run's messages after the outsider's puts."""
    rid = live.rid
    insider = live.outsider(UsrPwd("I", secrets[0].passwords["I"]))
    outsider = live.outsider(None)
    try:
        ins, out = Heard(insider), Heard(outsider)
        assert wait_until(lambda: ins.of_run(rid), 10.0), "the credential's session heard nothing"
        for _ in range(50):
            outsider.put(f"xil/{rid}/ctl/ctl", b"XB garbage")
            outsider.put(keys.hello("II"), b"XB garbage")
        mark = len(ins.of_run(rid)) + 100

        def breached() -> bool:
            return bool(list(outsider.info.peers_zid()) or out.payloads() - {b"XB garbage"})

        # Ends at once on a breach, else when the control has heard its 100 more.
        wait_until(lambda: breached() or len(ins.of_run(rid)) >= mark, 10.0)
        peers, seen = list(outsider.info.peers_zid()), out.payloads()
        quiet = len(ins.of_run(rid)) < mark and not breached()
        assert not quiet, "the run went quiet before the window closed: nothing was tested"
    finally:
        outsider.close()
        insider.close()
    stored = live.finish()
    assert peers == [] and seen == {b"XB garbage"}  # only its own puts, nothing of the run
    assert stored.status == "complete" and len(stored.signals) == 301
    assert sum(stored.meta["bad_input"].values()) == 0 and stored.meta["suspect"] is None


def test_forged_abort_stop_demand_and_table_are_refused(
    live: LiveRun, secrets: list[RunSecret]
) -> None:
    """The control: the forger's session hears the run before it forges (its puts have a
    route to the nodes), and every forgery arrives, counted as forged (``bad_input``)."""
    secret, rid = secrets[0], live.rid
    forger = w.WireKey.fresh()  # the credential, but not the run's message key

    def seal(data: bytes, sender: w.Sender, seq: int) -> bytes:
        return forger.seal(data, sender, seq)

    outsider = live.outsider(UsrPwd("I", secret.passwords["I"]))
    try:
        heard = Heard(outsider)
        assert wait_until(lambda: heard.of_run(rid), 10.0), "the forger's session heard nothing"
        for seq in range(1, 4):
            abort = w.encode_text(w.Kind.ABORT, rid, 0, 0, 0, "outsider: abort")
            stop = w.encode_text(w.Kind.STOP, rid, 0, 0, 0, "outsider: stop")
            outsider.put(keys.run_ctl(rid, "ctl"), seal(abort, w.Sender.CTL, 1000 + seq))
            outsider.put(keys.run_ctl(rid, "ctl"), seal(stop, w.Sender.CTL, 1000 + seq))
            outsider.put(keys.run_ctl(rid, "I"), seal(abort, w.Sender.I, 1000 + seq))
        records = [w.CouplingRecord(s, s, 0, 2500.0, 0.0) for s in range(100, 500)]
        demand = w.encode_coupling(w.Kind.DEMAND, rid, 0, 0, 0, records)
        outsider.put(keys.coupling(rid, "demand"), seal(demand, w.Sender.I, 10_000))
        rows = 10_001
        batch = w.TableBatch(
            w.Table.SIGNALS,
            w.Role.I,
            0,
            {"time_s": np.arange(rows) * 0.01, "motor_torque_nm": np.full(rows, 2500.0)},
        )
        table = w.encode_table(rid, 0, 0, 0, batch)
        outsider.put(keys.data(rid, "I", "signals"), seal(table, w.Sender.I, 10_000))
        stored = live.finish()  # the session stays open until then: nothing is cut off
    finally:
        outsider.close()
    assert stored.status == "complete", stored.meta.get("reason")
    assert len(stored.signals) == 301
    assert not (stored.signals.select_dtypes("number") == 2500.0).any().any()
    bad = stored.meta["bad_input"]
    # Node I and II each refuse the controller's forged ABORTs/STOPs, the controller node
    # I's ABORT, node II the demand, the controller the table batch.
    assert bad["forged"] >= 6 + 3 + 1 + 1, bad
    assert stored.meta["suspect"]["counts"] == bad
    assert "forged message(s)" in stored.meta["suspect"]["reasons"][0]
    assert any("SUSPECT" in text for _, text in live.obs.events)
    # What the operator sees: `runs list` / the TUI's Runs tab, and `compare`'s weaknesses.
    from analysis.inputs import run_weaknesses
    from console.run_summary import list_runs

    assert [r.status for r in list_runs(stored.path.parent)] == ["complete SUSPECT"]
    assert any("is SUSPECT: " in line for line in run_weaknesses(stored))


def test_replayed_tables_and_echoes_are_dropped(live: LiveRun, secrets: list[RunSecret]) -> None:
    """The control: what is replayed was heard first (echoes and a table batch), and every
    replay arrives, counted as replayed."""
    secret, rid = secrets[0], live.rid
    outsider = live.outsider(UsrPwd("II", secret.passwords["II"]))
    try:
        heard = Heard(outsider)

        def both() -> bool:
            got = heard.of_run(rid)
            return any("/c/echo" in k for k, _ in got) and any("/data/" in k for k, _ in got)

        assert wait_until(both, 10.0), heard.of_run(rid)[:5]
        heard.sub.undeclare()
        recorded = heard.of_run(rid)
        for key, payload in recorded * 2:
            outsider.put(key, payload)
        stored = live.finish()  # the session stays open until then: nothing is cut off
    finally:
        outsider.close()
    assert any("/c/echo" in k for k, _ in recorded) and any("/data/" in k for k, _ in recorded)
    assert stored.status == "complete", stored.meta.get("reason")
    assert len(stored.signals) == 301 and len(stored.link) == 301
    sites = {s["module"]: s for s in stored.meta["sites"]}
    assert sites["I"]["echoes"] <= 301 and stored.meta["link"]["received"] <= 301
    bad = stored.meta["bad_input"]
    assert bad["replayed"] >= len(recorded) and bad["callback_errors"] == 0, bad
    assert stored.meta["suspect"] is not None
