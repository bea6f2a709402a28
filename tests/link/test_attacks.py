"""An outsider on the same machine against a running networked run (real Zenoh sessions on
loopback): without the run's credential it gets no session at all; with the credential but
without the message key, its forged ABORT, STOP, demand records and table batch are refused,
counted and mark the run suspect; replayed genuine messages are dropped as replays. Between
sites (mutual TLS with a test CA): a valid certificate speaks only for the participants its
common name names, and one of any other name gets nothing through, directly or by a router."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh

from link.protocol import keys
from link.protocol import wire as w
from link.protocol.secrets import RunSecret
from link.protocol.sessions import SessionOptions, UsrPwd, free_port, open_session
from link.run import RunRequest, execute_run
from store import load_run
from tests.linkhelp import Recorder, SiteCA, configs_file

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


@pytest.fixture
def live(tmp_path: Path, secrets: list[RunSecret]) -> Iterator[LiveRun]:
    run = LiveRun(tmp_path)
    yield run
    run.thread.join(30)


def test_a_session_without_the_credential_gets_nothing(live: LiveRun) -> None:
    seen: list[bytes] = []
    outsider = live.outsider(None)
    try:
        sub = outsider.declare_subscriber("xil/**", lambda s: seen.append(s.payload.to_bytes()))
        time.sleep(0.5)
        for _ in range(50):
            outsider.put(f"xil/{live.rid}/ctl/ctl", b"XB garbage")
            outsider.put(keys.hello("II"), b"XB garbage")
        time.sleep(0.3)
        peers = list(outsider.info.peers_zid())
        sub.undeclare()
    finally:
        outsider.close()
    stored = live.finish()
    assert peers == [] and set(seen) == {b"XB garbage"}  # only its own puts, nothing of the run
    assert stored.status == "complete" and len(stored.signals) == 301
    assert sum(stored.meta["bad_input"].values()) == 0 and stored.meta["suspect"] is None


def test_forged_abort_stop_demand_and_table_are_refused(
    live: LiveRun, secrets: list[RunSecret]
) -> None:
    secret, rid = secrets[0], live.rid
    forger = w.WireKey.fresh()  # the credential, but not the run's message key

    def seal(data: bytes, sender: w.Sender, seq: int) -> bytes:
        return forger.seal(data, sender, seq)

    outsider = live.outsider(UsrPwd("I", secret.passwords["I"]))
    try:
        time.sleep(0.5)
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
        time.sleep(0.3)
    finally:
        outsider.close()
    stored = live.finish()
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
    secret, rid = secrets[0], live.rid
    captured: list[tuple[str, bytes]] = []
    lock = threading.Lock()

    def keep(sample: zenoh.Sample) -> None:
        with lock:
            captured.append((str(sample.key_expr), sample.payload.to_bytes()))

    outsider = live.outsider(UsrPwd("II", secret.passwords["II"]))
    try:
        sub = outsider.declare_subscriber(f"xil/{rid}/**", keep)
        time.sleep(1.0)
        sub.undeclare()
        with lock:
            recorded = list(captured)
        for key, payload in recorded * 2:
            outsider.put(key, payload)
        time.sleep(0.3)
    finally:
        outsider.close()
    stored = live.finish()
    assert any("/c/echo" in k for k, _ in recorded) and any("/data/" in k for k, _ in recorded)
    assert stored.status == "complete", stored.meta.get("reason")
    assert len(stored.signals) == 301 and len(stored.link) == 301
    sites = {s["module"]: s for s in stored.meta["sites"]}
    assert sites["I"]["echoes"] <= 301 and stored.meta["link"]["received"] <= 301
    bad = stored.meta["bad_input"]
    assert bad["replayed"] >= len(recorded) and bad["callback_errors"] == 0, bad
    assert stored.meta["suspect"] is not None


def test_between_sites_no_peer_may_publish_on_a_sessions_own_keys() -> None:
    """The access control of a site's session without mutual TLS (``--insecure``,
    ``keys.ingress_acl``): node II's session drops another peer's feedback, echoes and
    liveliness as II, takes its demands."""
    from link.protocol.sessions import local_endpoint

    ep = local_endpoint()
    got: list[str] = []
    alive: list[str] = []
    node = open_session(SessionOptions(listen=(ep,), acl=keys.ingress_acl("II")))
    other = open_session(SessionOptions(connect=(ep,)))
    try:
        node.declare_subscriber("xil/**", lambda s: got.append(str(s.key_expr)))
        node.liveliness().declare_subscriber(
            "xil/**", lambda s: alive.append(str(s.key_expr)), history=True
        )
        time.sleep(0.5)
        for name in ("feedback", "echo", "demand"):
            other.put(keys.coupling("r1", name), b"x")
        other.put(keys.data("r1", "II", "signals"), b"x")
        other.put(keys.run_ctl("r1", "II"), b"x")
        other.put(keys.run_ctl("r1", "ctl"), b"x")
        tokens = [
            other.liveliness().declare_token(keys.run_alive("r1", who)) for who in ("I", "II")
        ]
        time.sleep(0.5)
        for t in tokens:
            t.undeclare()
    finally:
        other.close()
        node.close()
    assert sorted(got) == ["xil/r1/c/demand", "xil/r1/ctl/ctl"]
    assert set(alive) == {"xil/r1/alive/I"}  # its appearance and its leaving


KEYS = {
    "ctl": lambda r: [keys.hello("I"), keys.run_ctl(r, "ctl")],
    "I": lambda r: [keys.coupling(r, "demand"), keys.run_ctl(r, "I"), keys.data(r, "I", "t")],
    "II": lambda r: [
        keys.coupling(r, "feedback"),
        keys.coupling(r, "echo"),
        keys.run_ctl(r, "II"),
        keys.data(r, "II", "t"),
    ],
    None: lambda r: [f"xil/{r}/unowned"],
}
"""Keys of each participant (None: of nobody) in a run ``r``; each site publishes on all."""


class Inbox:
    """What a session receives on the key space: (key, payload) of puts and deletes, and the
    keys of liveliness tokens that appeared."""

    def __init__(self, session: zenoh.Session) -> None:
        self.got: set[tuple[str, str]] = set()
        self.alive: set[str] = set()
        self.cond = threading.Condition()
        self.subs = [
            session.declare_subscriber("xil/**", self._sample),
            session.liveliness().declare_subscriber("xil/**", self._token, history=True),
        ]

    def _sample(self, s: zenoh.Sample) -> None:
        with self.cond:
            self.got.add((str(s.key_expr), s.payload.to_bytes().decode()))
            self.cond.notify_all()

    def _token(self, s: zenoh.Sample) -> None:
        if s.kind == zenoh.SampleKind.PUT:
            with self.cond:
                self.alive.add(str(s.key_expr))

    def wait_for(self, item: tuple[str, str], timeout_s: float = 5.0) -> bool:
        with self.cond:
            return self.cond.wait_for(lambda: item in self.got, timeout_s)


def _attack(
    target: Inbox, peers: dict[str, zenoh.Session], fences: dict[str, tuple[str, str]]
) -> list[zenoh.LivelinessToken]:
    """Each site puts and deletes on every participant's keys and declares liveliness as
    each, in a run named after it (``r<site>``), with its name as the payload; ``fences``:
    a put per site that must arrive (first, so that the target's subscription is known
    there, and last: a transport keeps order, so everything before it was taken or
    dropped)."""
    for site, (key, payload) in fences.items():
        peers[site].put(key, payload)
        assert target.wait_for((key, payload)), (site, target.got)
    tokens = []
    for site, peer in peers.items():
        rid = f"r{site}"
        for who, made in KEYS.items():
            for key in made(rid):
                peer.put(key, site)
            if who is not None:
                peer.delete(keys.run_ctl(f"d{site}", who))
                tokens.append(peer.liveliness().declare_token(keys.run_alive(rid, who)))
    for site, (key, _) in fences.items():
        peers[site].put(key, f"{site} done")
        assert target.wait_for((key, f"{site} done")), (site, target.got)
    time.sleep(0.2)  # for what has no fence (a stranger's puts, the tokens)
    return tokens


def _from(site: str, who: str) -> set[tuple[str, str]]:
    """What ``site``'s puts and delete on ``who``'s keys look like when they arrive."""
    rid = f"r{site}"
    return {(k, site) for k in KEYS[who](rid)} | {(keys.run_ctl(f"d{site}", who), "")}


def _wait_peers(session: zenoh.Session, n: int) -> None:
    deadline = time.monotonic() + 5.0
    while len(list(session.info.peers_zid())) < n and time.monotonic() < deadline:
        time.sleep(0.02)
    assert len(list(session.info.peers_zid())) == n


def test_between_sites_a_certificate_speaks_only_for_its_participants(test_ca: SiteCA) -> None:
    """Node I's session at site A (``keys.site_acl``): a valid certificate of the CA named
    for node II (``II``) gets node II's keys through, never the controller's or node I's;
    site A's own certificate (``ctl I``) gets the controller's through, not node I's; a
    certificate of another name (``localhost``) gets nothing through and hears nothing."""
    ep = f"tls/localhost:{free_port()}"
    node = open_session(
        SessionOptions(listen=(ep,), tls=test_ca.tls("sitea"), acl=keys.site_acl("I"))
    )
    sites = ("sitea", "siteb", "stranger")
    peers = {s: open_session(SessionOptions(connect=(ep,), tls=test_ca.tls(s))) for s in sites}
    try:
        inbox = Inbox(node)
        heard = {s: Inbox(peers[s]) for s in ("siteb", "stranger")}
        _wait_peers(node, len(peers))
        fences = {
            "sitea": (keys.run_ctl("fence", "ctl"), "sitea"),
            "siteb": (keys.run_ctl("fence", "II"), "siteb"),
        }
        tokens = _attack(inbox, peers, fences)
        node.put(keys.coupling("rI", "demand"), "I")  # what node I says, to whom it reaches
        assert heard["siteb"].wait_for((keys.coupling("rI", "demand"), "I"))
        time.sleep(0.1)
        for t in tokens:
            t.undeclare()
    finally:
        for p in peers.values():
            p.close()
        node.close()
    taken = {(k, v) for k, v in inbox.got if not k.startswith(("xil/fence/", "xil/rI/"))}
    assert taken == _from("sitea", "ctl") | _from("siteb", "II")
    assert inbox.alive == {keys.run_alive("rsitea", "ctl"), keys.run_alive("rsiteb", "II")}
    assert not [k for k, _ in heard["stranger"].got if k.startswith("xil/rI/")]


def test_through_a_router_a_certificate_speaks_only_for_its_participants(
    test_ca: SiteCA,
) -> None:
    """The router (certificate ``router``, ``keys.site_acl(None)``) passes on node II's keys
    from site B's certificate, never the controller's or node I's, and node I's from site
    A's; the controller's session, a client of it (``via_router``), takes no one's puts on
    its own keys; a stranger's certificate gets nothing through."""
    ep = f"tls/localhost:{free_port()}"
    router = open_session(
        SessionOptions(
            mode="router", listen=(ep,), tls=test_ca.tls("router"), acl=keys.site_acl(None)
        )
    )

    def client(site: str, acl: dict[str, object] | None = None) -> zenoh.Session:
        return open_session(
            SessionOptions(mode="client", connect=(ep,), tls=test_ca.tls(site), acl=acl)
        )

    ctl = client("sitea", keys.site_acl("ctl", via_router=True))
    peers = {s: client(s) for s in ("sitea", "siteb", "stranger")}
    try:
        inbox = Inbox(ctl)
        fences = {
            "sitea": (keys.run_ctl("fence", "I"), "sitea"),
            "siteb": (keys.run_ctl("fence", "II"), "siteb"),
        }
        tokens = _attack(inbox, peers, fences)
        for t in tokens:
            t.undeclare()
    finally:
        for p in (*peers.values(), ctl):
            p.close()
        router.close()
    taken = {(k, v) for k, v in inbox.got if not k.startswith("xil/fence/")}
    assert taken == _from("sitea", "I") | _from("siteb", "II")
    assert inbox.alive == {keys.run_alive("rsitea", "I"), keys.run_alive("rsiteb", "II")}
