"""Where a networked run's participants listen and connect, and whom the controller trusts.

On one machine: the controller listens on E0; node II listens on E2 and connects to E0; node I
listens on E1 and connects to E0 and E2 — a full mesh of direct peer links, so the coupling
traffic never takes a detour through the controller. With a remote node, the remote node's
endpoint replaces E2 (both the controller and the local node connect to it). Through a router
every participant is the router's client.
"""

from __future__ import annotations

from dataclasses import dataclass

from link.plan.options import NodePlacement
from link.protocol import wire as w
from link.protocol.secrets import RunSecret
from link.protocol.sessions import SessionOptions, local_endpoint
from link.protocol.trust import Participant, trusted_session


def loopback_endpoint(placement: NodePlacement, two_sites: bool) -> str:
    """A fresh endpoint of this site: TLS on loopback between sites (the site's certificate
    must name localhost too), else plain TCP on loopback (user-password)."""
    ep = local_endpoint()
    tls = placement.tls
    if two_sites and tls is not None and tls.certificate is not None:
        return ep.replace("tcp/127.0.0.1:", "tls/localhost:")
    return ep


def controller_session(
    placement: NodePlacement, two_sites: bool, secret: RunSecret
) -> tuple[str, SessionOptions]:
    """E0 (where the nodes reach the controller) and the controller's session options."""
    pl = placement
    if pl.router:
        e0 = pl.router
        opts = SessionOptions(mode="client", connect=(pl.router,), tls=pl.tls)
    else:
        e0 = loopback_endpoint(pl, two_sites)
        connect = (pl.remote_endpoint,) if pl.remote_endpoint else ()
        opts = SessionOptions(listen=(e0,), connect=connect, tls=pl.tls)
    here = ["ctl", *(r.name for r in (w.Role.I, w.Role.II) if r != pl.remote_role)]
    opts = trusted_session(
        Participant("this site", "ctl", here),
        opts,
        credential=None if two_sites else secret.usrpwd("ctl"),
        placement_checked=True,
        via_router=pl.router is not None,
    )
    return e0, opts


@dataclass(frozen=True)
class NodeLinks:
    spawn: list[tuple[w.Role, str | None, list[str]]]
    """Each local node in the order it is started: its role, where it listens (None through
    a router) and the endpoints it connects to."""
    where: dict[w.Role, str | None]
    """Where each node, local or remote, is to appear (for the line that says it did not)."""


def node_links(placement: NodePlacement, e0: str, two_sites: bool) -> NodeLinks:
    """The local nodes' endpoints (node II's first: node I connects to it)."""
    pl = placement
    local = [r for r in (w.Role.II, w.Role.I) if r != pl.remote_role]
    listen: dict[w.Role, str | None] = {
        r: None if pl.router else loopback_endpoint(pl, two_sites) for r in local
    }
    spawn: list[tuple[w.Role, str | None, list[str]]] = []
    for role in local:
        connect = [e0]
        if pl.router:
            spawn.append((role, None, connect))
            continue
        if role == w.Role.I:
            connect.append(pl.remote_endpoint or str(listen[w.Role.II]))
        elif pl.remote_role == w.Role.I and pl.remote_endpoint:
            connect.append(pl.remote_endpoint)
        spawn.append((role, listen[role], connect))
    where = {
        role: (pl.remote_endpoint or pl.router)
        if role == pl.remote_role
        else (listen.get(role) or pl.router)
        for role in (w.Role.I, w.Role.II)
    }
    return NodeLinks(spawn, where)


def tls_hint(placement: NodePlacement, endpoint: str | None, *, connect_errors: bool = True) -> str:
    """Why a TLS peer is missing, if a handshake with it tells (``link.protocol.tls_probe``):
    Zenoh keeps a refused TLS link to itself."""
    tls = placement.tls
    if endpoint is None or tls is None or not endpoint.startswith("tls/"):
        return ""
    from link.protocol.tls_probe import tls_refusal

    refusal = tls_refusal(endpoint, tls, connect_errors=connect_errors)
    return f": {refusal}" if refusal else ""
