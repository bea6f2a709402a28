"""Whom a session trusts: the one decision for the controller, a node and a router.

In this order:

* **one machine** — the run's user-password credential (``link.protocol.secrets``): the
  controller and the nodes it started on its machine authenticate with Zenoh's ``usrpwd``;
  a session without the password never forms, so no access list is needed;
* **between sites over mutual TLS** — this side's certificate must be named for what it runs
  (``link.protocol.certs``), and the access list takes each participant's keys only from a
  certificate named for it (``keys.site_acl``);
* **between sites without mutual TLS** (``--insecure``, warned) — no peer may publish on this
  side's own keys (``keys.ingress_acl``); a router then relays everything.

Listening on every interface needs mutual TLS in every case (``link.protocol.endpoints``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

from link.protocol import keys
from link.protocol.certs import check_site_certificate
from link.protocol.endpoints import check_listen
from link.protocol.sessions import SessionOptions, UsrPwd, check_trust


@dataclass(frozen=True)
class Participant:
    """Who opens the session, as the trust decision needs it."""

    what: str
    """For messages: ``node I``, ``router``, ``this site``."""
    keys_of: str | None
    """Whose keys it publishes on (``ctl``, ``I``, ``II``); None: a router, which has none."""
    speaks_for: Sequence[str] = ()
    """The participants its site certificate must name (empty: the router's name)."""


def trusted_session(
    who: Participant,
    opts: SessionOptions,
    *,
    credential: UsrPwd | None = None,
    insecure: bool = False,
    placement_checked: bool = False,
    via_router: bool = False,
) -> SessionOptions:
    """``opts`` with the authentication or access list ``who`` runs under; refuses (one line)
    what it must not run. ``placement_checked``: the controller that started this side already
    refused a placement between sites without mutual TLS (unless told ``insecure``)."""
    mutual = opts.tls is not None and opts.tls.is_mutual()
    check_listen(who.what, opts.listen, mutual=mutual)
    if credential is not None:
        return replace(opts, auth=credential)
    if not placement_checked:
        check_trust(who.what, opts, insecure=insecure)
    if mutual:
        assert opts.tls is not None and opts.tls.certificate is not None
        check_site_certificate(opts.tls.certificate, who.speaks_for, who.what)
        return replace(opts, acl=keys.site_acl(who.keys_of, via_router=via_router))
    if who.keys_of is None:
        return opts
    return replace(opts, acl=keys.ingress_acl(who.keys_of))
