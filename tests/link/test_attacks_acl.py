"""The access control of a site's session against other peers (real Zenoh sessions on
loopback): without mutual TLS no peer may publish on a session's own keys; with mutual TLS
(a test CA) a valid certificate speaks only for the participants its common name names, and
one of any other name gets nothing through, directly or by a router.

Every "gets nothing" is preceded by a positive control: puts that must arrive before and
after the refused ones (a transport keeps order), a liveliness token that must appear after
the refused ones; a peer that has no control is given a window measured from the controls,
and the wait ends at once if it does get something."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from functools import partial

import pytest
import zenoh

from link.protocol import keys
from link.protocol.sessions import SessionOptions, free_port, open_session
from tests.linkhelp import SiteCA, wait_until

pytestmark = pytest.mark.slow


def _put_until_taken(
    peer: zenoh.Session, key: str, payload: bytes | str, taken: Callable[[], bool]
) -> bool:
    """Put every 50 ms until ``taken()``: a fresh peer's first puts go nowhere until it knows
    the subscription."""

    def again() -> bool:
        if taken():
            return True
        peer.put(key, payload)
        return False

    return wait_until(again, 5.0, every_s=0.05)


def test_between_sites_no_peer_may_publish_on_a_sessions_own_keys() -> None:
    """The access control of a site's session without mutual TLS (``--insecure``,
    ``keys.ingress_acl``): node II's session drops another peer's feedback, echoes and
    liveliness as II, takes its demands. The controls: a demand put before the others and one
    put after them arrive (a transport keeps order: what came between was taken or dropped),
    and I's token, declared after II's, appears."""
    from link.protocol.sessions import local_endpoint

    ep = local_endpoint()
    got: list[tuple[str, bytes]] = []
    alive: list[str] = []
    node = open_session(SessionOptions(listen=(ep,), acl=keys.ingress_acl("II")))
    other = open_session(SessionOptions(connect=(ep,)))
    try:
        node.declare_subscriber(
            "xil/**", lambda s: got.append((str(s.key_expr), s.payload.to_bytes()))
        )
        node.liveliness().declare_subscriber(
            "xil/**", lambda s: alive.append(str(s.key_expr)), history=True
        )
        fence = keys.coupling("fence", "demand")
        assert _put_until_taken(other, fence, b"in", lambda: (fence, b"in") in got)
        for name in ("feedback", "echo", "demand"):
            other.put(keys.coupling("r1", name), b"x")
        other.put(keys.data("r1", "II", "signals"), b"x")
        other.put(keys.run_ctl("r1", "II"), b"x")
        other.put(keys.run_ctl("r1", "ctl"), b"x")
        other.put(fence, b"out")
        assert wait_until(lambda: (fence, b"out") in got, 5.0), got
        tokens = [
            other.liveliness().declare_token(keys.run_alive("r1", who)) for who in ("II", "I")
        ]
        assert wait_until(lambda: keys.run_alive("r1", "I") in alive, 5.0), alive
        for t in tokens:
            t.undeclare()
        assert wait_until(lambda: alive.count(keys.run_alive("r1", "I")) == 2, 5.0), alive
    finally:
        other.close()
        node.close()
    assert sorted(k for k, _ in got if k != fence) == ["xil/r1/c/demand", "xil/r1/ctl/ctl"]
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
                self.cond.notify_all()

    def wait_for(self, item: tuple[str, str], timeout_s: float = 5.0) -> bool:
        with self.cond:
            return self.cond.wait_for(lambda: item in self.got, timeout_s)

    def has(self, item: tuple[str, str]) -> bool:
        with self.cond:
            return item in self.got

    def wait_alive(self, key: str, timeout_s: float = 5.0) -> bool:
        with self.cond:
            return self.cond.wait_for(lambda: key in self.alive, timeout_s)

    def any_from(self, site: str) -> bool:
        """Whether anything ``site`` put or declared (in ``_attack``) has arrived."""
        with self.cond:
            return any(v == site for _, v in self.got) or any(f"/r{site}/" in k for k in self.alive)


def _attack(
    target: Inbox,
    peers: dict[str, zenoh.Session],
    fences: dict[str, tuple[str, str]],
    allowed: dict[str, str],
) -> tuple[list[zenoh.LivelinessToken], float]:
    """Each site puts and deletes on every participant's keys and declares liveliness as
    each, in a run named after it (``r<site>``), with its name as the payload. The controls:
    ``fences``, a put per site that must arrive (first, repeated until the target's
    subscription is known there, and last: a transport keeps order, so everything before it
    was taken or dropped); ``allowed``, per fenced site the participant whose token it
    declares last and must appear. Returns the tokens and the window for a site without a
    control: twice what the controls took, at least 0.2 s."""
    t0 = time.monotonic()
    for site, (key, payload) in fences.items():
        taken = partial(target.has, (key, payload))
        assert _put_until_taken(peers[site], key, payload, taken), (site, target.got)
    tokens = []
    for site, peer in peers.items():
        rid = f"r{site}"
        for who, made in KEYS.items():
            for key in made(rid):
                peer.put(key, site)
            if who is not None:
                peer.delete(keys.run_ctl(f"d{site}", who))
        last = allowed.get(site)  # the control, after the others
        for who in sorted((p for p in KEYS if p is not None), key=lambda p: p == last):
            tokens.append(peer.liveliness().declare_token(keys.run_alive(rid, who)))
    for site, (key, _) in fences.items():
        peers[site].put(key, f"{site} done")
        assert target.wait_for((key, f"{site} done")), (site, target.got)
        assert target.wait_alive(keys.run_alive(f"r{site}", allowed[site])), target.alive
    return tokens, max(0.2, 2 * (time.monotonic() - t0))


def _from(site: str, who: str) -> set[tuple[str, str]]:
    """What ``site``'s puts and delete on ``who``'s keys look like when they arrive."""
    rid = f"r{site}"
    return {(k, site) for k in KEYS[who](rid)} | {(keys.run_ctl(f"d{site}", who), "")}


def _wait_peers(session: zenoh.Session, n: int) -> None:
    assert wait_until(lambda: len(list(session.info.peers_zid())) >= n, 5.0)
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
        tokens, window = _attack(inbox, peers, fences, {"sitea": "ctl", "siteb": "II"})
        wait_until(lambda: inbox.any_from("stranger"), window)  # ends at once if it does
        node.put(keys.coupling("rI", "demand"), "I")  # what node I says, to whom it reaches
        assert heard["siteb"].wait_for((keys.coupling("rI", "demand"), "I"))  # the control
        heard["stranger"].wait_for((keys.coupling("rI", "demand"), "I"), window)  # at once if so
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
        tokens, window = _attack(inbox, peers, fences, {"sitea": "I", "siteb": "II"})
        wait_until(lambda: inbox.any_from("stranger"), window)  # ends at once if it does
        for t in tokens:
            t.undeclare()
    finally:
        for p in (*peers.values(), ctl):
            p.close()
        router.close()
    taken = {(k, v) for k, v in inbox.got if not k.startswith("xil/fence/")}
    assert taken == _from("sitea", "I") | _from("siteb", "II")
    assert inbox.alive == {keys.run_alive("rsitea", "I"), keys.run_alive("rsiteb", "II")}
