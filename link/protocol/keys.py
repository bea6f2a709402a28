"""The Zenoh key space of xilbench (one place, so nodes, controller and tests agree).

``xil/alive/node/<role>``       liveliness: a node is up and waiting for a run
``xil/ctl/hello/<role>``        controller → waiting node: HELLO with the run plan
``xil/<run>/alive/<who>``       liveliness during a run (``I``, ``II``, ``ctl``)
``xil/<run>/ctl/<who>``         READY / DONE / ABORT from a node; START / STOP / ABORT from ``ctl``
``xil/<run>/c/demand``          I → II coupling records
``xil/<run>/c/feedback``        II → I coupling records
``xil/<run>/c/echo``            II → I echoes of demand records (roundtrip per packet)
``xil/<run>/data/<role>/<tbl>`` TABLE batches (signals, link, health) for any subscriber

Each key belongs to one participant (``own_keys``). Between sites over mutual TLS a session
takes a participant's keys only from a certificate whose common name speaks for that
participant (``site_acl``, names by ``cert_name``); without mutual TLS it refuses puts from
any peer on its own keys (``ingress_acl``).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable

PARTICIPANTS = ("ctl", "I", "II")
"""Who publishes on the key space, in the order a certificate's common name lists them."""
ROUTER_NAME = "router"
"""The common name of a router's certificate (``xilbench router``): it relays every site."""


def node_alive(role: str) -> str:
    return f"xil/alive/node/{role}"


def hello(role: str) -> str:
    return f"xil/ctl/hello/{role}"


def run_alive(run_id: str, who: str) -> str:
    return f"xil/{run_id}/alive/{who}"


def run_ctl(run_id: str, who: str) -> str:
    return f"xil/{run_id}/ctl/{who}"


def coupling(run_id: str, name: str) -> str:
    return f"xil/{run_id}/c/{name}"


def data(run_id: str, role: str, table: str) -> str:
    return f"xil/{run_id}/data/{role}/{table}"


def run_data(run_id: str) -> str:
    """Every table batch of a run (what the controller collects)."""
    return f"xil/{run_id}/data/**"


def any_node_alive() -> str:
    """The liveliness of every waiting node."""
    return node_alive("*")


def own_keys(who: str) -> list[str]:
    """The key expressions only ``who`` (``ctl``, ``I``, ``II``) publishes on (any run)."""
    if who == "ctl":
        return ["xil/ctl/hello/*", "xil/*/ctl/ctl", "xil/*/alive/ctl"]
    out = {"I": ["xil/*/c/demand"], "II": ["xil/*/c/feedback", "xil/*/c/echo"]}[who]
    return [
        node_alive(who),
        f"xil/*/alive/{who}",
        f"xil/*/ctl/{who}",
        f"xil/*/data/{who}/**",
        *out,
    ]


def cert_name(roles: Iterable[str]) -> str:
    """The common name of a site certificate that speaks for ``roles``: the participants in
    ``PARTICIPANTS`` order, separated by one space (``ctl I``, ``II``, ``ctl I II``)."""
    wanted = set(roles)
    unknown = wanted - set(PARTICIPANTS)
    if unknown or not wanted:
        raise ValueError(f"not participants: {sorted(unknown) or 'none'}")
    return " ".join(r for r in PARTICIPANTS if r in wanted)


def cert_roles(common_name: str) -> tuple[str, ...]:
    """The participants a site certificate's common name speaks for (``cert_name``'s form
    exactly, as Zenoh compares names as strings); () for any other name, ``router``'s too."""
    roles = tuple(common_name.split(" "))
    if len(set(roles)) == len(roles) and all(r in PARTICIPANTS for r in roles):
        if cert_name(roles) == common_name:
            return roles
    return ()


def site_cert_names() -> dict[str, tuple[str, ...]]:
    """Every site certificate name → the participants it speaks for (7 names)."""
    return {
        cert_name(roles): roles
        for n in range(1, len(PARTICIPANTS) + 1)
        for roles in itertools.combinations(PARTICIPANTS, n)
    }


DATA_MESSAGES = ["put", "delete", "liveliness_token", "reply"]
"""What carries a participant's data (or presence): taken only from whom it belongs to."""
CONTROL_MESSAGES = [
    "declare_subscriber",
    "declare_queryable",
    "query",
    "declare_liveliness_subscriber",
    "liveliness_query",
]
"""Interest in keys (no data of its own): exchanged with every known certificate."""


def site_acl(me: str | None, *, via_router: bool = False) -> dict[str, object]:
    """Zenoh access control between sites over mutual TLS, by certificate common name, for
    ``me``'s session (``ctl``, ``I``, ``II``; None: the router's).

    Nothing is taken by default. A peer whose certificate speaks for participants
    (``cert_name``) may publish (put, delete, liveliness token, reply) on those participants'
    keys (``own_keys``), never on ``me``'s; ``via_router``: the session is a client of a router,
    so everything comes from the router's certificate (``ROUTER_NAME``), which may publish on
    every other participant's keys, and the router (``me`` None) takes each site's keys only
    from that site's certificate. A known certificate may declare subscribers and queries on
    any key; a certificate of any other name (or a link without one) gets nothing through and
    is sent nothing."""
    names = {ROUTER_NAME: PARTICIPANTS} if via_router else site_cert_names()
    rules: list[dict[str, object]] = [
        {
            "id": "interest",
            "messages": CONTROL_MESSAGES,
            "flows": ["ingress", "egress"],
            "permission": "allow",
            "key_exprs": ["**"],
        },
        {
            "id": "send",
            "messages": DATA_MESSAGES,
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": ["**"],
        },
    ]
    subjects: list[dict[str, object]] = []
    policies: list[dict[str, object]] = []
    for name, roles in names.items():
        theirs = [key for r in roles if r != me for key in own_keys(r)]
        mine = ["interest", "send"]
        if theirs:
            rules.append(
                {
                    "id": f"from {name}",
                    "messages": DATA_MESSAGES,
                    "flows": ["ingress"],
                    "permission": "allow",
                    "key_exprs": theirs,
                }
            )
            mine.append(f"from {name}")
        subjects.append({"id": f"cn {name}", "cert_common_names": [name]})
        policies.append({"rules": mine, "subjects": [f"cn {name}"]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def ingress_acl(who: str) -> dict[str, object]:
    """Zenoh access control for ``who``'s session without mutual TLS (``--insecure`` between
    sites: no certificate names a peer): no peer may publish (put, delete, liveliness token)
    on ``who``'s own keys; everything else is allowed."""
    return {
        "enabled": True,
        "default_permission": "allow",
        "rules": [
            {
                "id": "own-keys",
                "messages": ["put", "delete", "liveliness_token"],
                "flows": ["ingress"],
                "permission": "deny",
                "key_exprs": own_keys(who),
            }
        ],
        "subjects": [{"id": "any-link", "link_protocols": ["tcp", "tls", "quic", "udp"]}],
        "policies": [{"rules": ["own-keys"], "subjects": ["any-link"]}],
    }
