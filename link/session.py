"""Zenoh session setup for nodes, the run controller and the router.

Every session is configured explicitly (as eclipse-zenoh 1.10.2 behaves): multicast scouting
off (it would leave loopback), explicit listen and connect endpoints (a peer's default listen is
every interface), and a 1 s lease so that a hung peer (SIGSTOP) is detected within about a
second — a killed one is seen at once because its TCP connection closes. The lease must be set
on both sides.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import zenoh

from hw.ports import free_port
from sim.errors import ConfigError, LinkError

__all__ = [
    "LEASE_MS",
    "SessionOptions",
    "TlsOptions",
    "check_endpoint",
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

    def check(self) -> None:
        for name in ("root_ca", "certificate", "private_key"):
            path = getattr(self, name)
            if path is not None and not Path(path).is_file():
                raise ConfigError(f"TLS {name.replace('_', ' ')} {path}: no such file")
        if (self.certificate is None) != (self.private_key is None):
            raise ConfigError("TLS needs both a certificate and its private key")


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


def make_config(opts: SessionOptions) -> zenoh.Config:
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
    values.update(opts.extra)
    for key, value in values.items():
        try:
            c.insert_json5(key, json.dumps(value))
        except zenoh.ZError as err:
            raise ConfigError(f"zenoh config {key} = {value!r}: {err}") from err
    return c


def open_session(opts: SessionOptions) -> zenoh.Session:
    """Open a session; failures (port taken, bad certificate) name the endpoints."""
    import time

    deadline = time.monotonic() + (opts.client_wait_s if opts.mode == "client" else 0.0)
    while True:
        try:
            return zenoh.open(make_config(opts))
        except zenoh.ZError as err:
            if time.monotonic() < deadline:
                time.sleep(0.2)
                continue
            raise LinkError(f"cannot open Zenoh {opts.mode} on {opts.endpoints()}: {err}") from err


def local_endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"
