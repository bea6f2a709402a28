"""Zenoh session setup for nodes, the run controller and the router.

Every session is configured explicitly (as eclipse-zenoh 1.10.2 behaves): multicast scouting
off (it would leave loopback), explicit listen and connect endpoints (a peer's default listen is
every interface), and a 1 s lease so that a hung peer (SIGSTOP) is detected within about a
second — a killed one is seen at once because its TCP connection closes. The lease must be set
on both sides.

Authentication is Zenoh's own: on one machine, user-password (``transport/auth/usrpwd``, a
fresh credential per run, ``link.protocol.secrets``) — a session without the password never forms;
between sites, mutual TLS (every side shows a certificate of the sites' CA) and an
access-control list (``access_control``, ``link.protocol.keys.site_acl``) under which a peer may
publish
only on the keys of the participants its certificate's common name speaks for, never on this
side's (``link.protocol.keys.own_keys``).
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import zenoh

from host.ports import free_port
from host.private_tmp import make_private_file
from sim.errors import ConfigError, LinkError

__all__ = [
    "LEASE_MS",
    "SessionOptions",
    "TlsOptions",
    "UsrPwd",
    "check_endpoint",
    "check_trust",
    "free_port",
    "local_endpoint",
    "open_session",
]

SessionMode = Literal["peer", "router", "client"]
LEASE_MS = 1000
_SCHEMES = ("tcp/", "tls/", "udp/", "quic/", "unixsock-stream/")


@dataclass(frozen=True)
class TlsOptions:
    """Certificates for ``tls/`` endpoints (PEM files)."""

    root_ca: Path | None = None
    """CA that signed the other side's certificate (needed to connect)."""
    certificate: Path | None = None
    """This side's certificate (needed to listen; to connect with mutual TLS)."""
    private_key: Path | None = None
    """This side's private key (with ``certificate``)."""
    mutual: bool = False
    """Require and present client certificates (mTLS)."""
    verify_name: bool = True
    """Check that the server's certificate names the host of the endpoint."""

    def is_mutual(self) -> bool:
        """Both sides show a certificate of the CA (so each peer has a name for the ACL)."""
        return self.mutual and self.root_ca is not None and self.certificate is not None

    def check(self) -> None:
        for name in ("root_ca", "certificate", "private_key"):
            path = getattr(self, name)
            if path is not None and not Path(path).is_file():
                raise ConfigError(f"TLS {name.replace('_', ' ')} {path}: no such file")
        if (self.certificate is None) != (self.private_key is None):
            raise ConfigError("TLS needs both a certificate and its private key")
        from link.protocol.certs import check_tls_files

        # dates, issuer, key: refused here, not by a silent peer
        check_tls_files(self.root_ca, self.certificate, self.private_key)


@dataclass(frozen=True)
class UsrPwd:
    """Zenoh user-password authentication: this side's credential and whom it accepts."""

    user: str
    password: str = field(repr=False)
    dictionary: dict[str, str] = field(default_factory=dict, repr=False)
    """user → password accepted from the other side (written to a private temporary file for
    Zenoh's ``dictionary_file`` while the session opens, then removed)."""


@dataclass(frozen=True)
class SessionOptions:
    """How to open one Zenoh session."""

    mode: SessionMode = "peer"
    listen: tuple[str, ...] = ()
    """Endpoints to listen on, e.g. ``tcp/127.0.0.1:7447`` or ``tls/localhost:7448``."""
    connect: tuple[str, ...] = ()
    """Endpoints to connect to (retried in the background until they answer)."""
    lease_ms: int = LEASE_MS
    """Transport lease [ms]: a silent peer is declared gone after this."""
    tls: TlsOptions | None = None
    auth: UsrPwd | None = None
    acl: dict[str, Any] | None = None
    """Zenoh ``access_control`` (``link.protocol.keys.site_acl`` or ``ingress_acl``), or None."""
    extra: dict[str, Any] = field(default_factory=dict)
    """More configuration keys (``insert_json5`` path → JSON value)."""
    client_wait_s: float = 15.0
    """A client needs its router at once; retry this long for one that is starting."""

    def endpoints(self) -> str:
        return ", ".join((*self.listen, *self.connect)) or "(none)"


def check_endpoint(endpoint: str) -> str:
    if not endpoint.startswith(_SCHEMES) or ":" not in endpoint.split("/", 1)[1]:
        raise ConfigError(
            f"endpoint {endpoint!r}: expected <proto>/<host>:<port>, e.g. tcp/127.0.0.1:7447"
        )
    return endpoint


def make_config(opts: SessionOptions, dictionary_file: Path | None = None) -> zenoh.Config:
    for ep in (*opts.listen, *opts.connect):
        check_endpoint(ep)
    c = zenoh.Config()
    values: dict[str, Any] = {
        "mode": opts.mode,
        "scouting/multicast/enabled": False,
        "listen/endpoints": list(opts.listen),
        "connect/endpoints": list(opts.connect),
        "transport/link/tx/lease": opts.lease_ms,
    }
    if opts.tls is not None:
        opts.tls.check()
        t = opts.tls
        pre = "transport/link/tls/"
        if t.root_ca is not None:
            values[pre + "root_ca_certificate"] = str(t.root_ca)
        if t.certificate is not None:
            values[pre + "listen_certificate"] = str(t.certificate)
            values[pre + "listen_private_key"] = str(t.private_key)
            if t.mutual:
                values[pre + "connect_certificate"] = str(t.certificate)
                values[pre + "connect_private_key"] = str(t.private_key)
        values[pre + "enable_mtls"] = t.mutual
        values[pre + "verify_name_on_connect"] = t.verify_name
    if opts.auth is not None:
        usrpwd: dict[str, Any] = {"user": opts.auth.user, "password": opts.auth.password}
        if dictionary_file is not None:
            usrpwd["dictionary_file"] = str(dictionary_file)
        values["transport/auth/usrpwd"] = usrpwd
    if opts.acl is not None:
        values["access_control"] = opts.acl
    values.update(opts.extra)
    for key, value in values.items():
        try:
            c.insert_json5(key, json.dumps(value))
        except zenoh.ZError as err:
            shown = "(credentials)" if key == "transport/auth/usrpwd" else repr(value)
            raise ConfigError(f"zenoh config {key} = {shown}: {err}") from None
    return c


def open_session(opts: SessionOptions) -> zenoh.Session:
    """Open a session; failures (port taken, bad certificate) name the endpoints."""
    import time

    deadline = time.monotonic() + (opts.client_wait_s if opts.mode == "client" else 0.0)
    while True:
        try:
            with _DictionaryFile(opts.auth) as dictionary:
                return zenoh.open(make_config(opts, dictionary))
        except zenoh.ZError as err:
            if time.monotonic() < deadline:
                time.sleep(0.2)
                continue
            raise LinkError(f"cannot open Zenoh {opts.mode} on {opts.endpoints()}: {err}") from err


def check_trust(what: str, opts: SessionOptions, *, insecure: bool) -> None:
    """A session reachable from other sites needs mutual TLS, unless ``--insecure`` (warned);
    listening on every interface needs it in any case."""
    from link.protocol.endpoints import check_listen

    t = opts.tls
    if t is not None:
        t.check()
    if t is not None and t.is_mutual():
        return
    check_listen(what, opts.listen, mutual=False)
    if not insecure:
        raise ConfigError(
            f"{what}: without mutual TLS anyone who reaches {opts.endpoints()} could drive "
            "the run; give --tls-root-ca, --tls-cert and --tls-key (or --insecure)"
        )
    print(
        f"xilbench: warning: {what} runs without authentication (--insecure): anyone who "
        f"reaches {opts.endpoints()} can join",
        file=sys.stderr,
        flush=True,
    )


def local_endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


class _DictionaryFile:
    """The accepted credentials as Zenoh's ``dictionary_file`` (``user:password`` lines) in a
    file only this user can read, for as long as the session takes to open (Zenoh reads it
    once, at open)."""

    def __init__(self, auth: UsrPwd | None) -> None:
        self.auth = auth
        self.path: Path | None = None

    def __enter__(self) -> Path | None:
        if self.auth is None or not self.auth.dictionary:
            return None
        # 0600, O_EXCL, in the per-user 0700 folder: no other user can see or plant the name.
        fd, self.path = make_private_file(prefix="xil-usr-", suffix=".txt")
        with os.fdopen(fd, "w") as f:
            f.writelines(f"{u}:{p}\n" for u, p in self.auth.dictionary.items())
        return self.path

    def __exit__(self, *exc: object) -> None:
        if self.path is not None:
            self.path.unlink(missing_ok=True)
