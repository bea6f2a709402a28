"""Why a TLS peer does not appear: one handshake with it, made as Zenoh makes it.

Zenoh retries a refused TLS link in the background and tells the Python side nothing: a peer
whose certificate this side refuses, or that refuses this side's, is only a node that never
appears. When one does not, the controller shakes hands with its endpoint once itself, with
the same root CA, certificate and key (Python's ``ssl``), and names the endpoint and the
reason: which side refused which certificate, and why.
"""

from __future__ import annotations

import socket
import ssl

from link.protocol.endpoints import endpoint_host
from link.protocol.sessions import TlsOptions

ALERT_WAIT_S = 0.5
"""After the handshake: how long to wait for the peer's verdict on this side's certificate
(TLS 1.3 sends it after the handshake, as an alert on the first read)."""


def tls_refusal(
    endpoint: str, tls: TlsOptions, timeout_s: float = 3.0, *, connect_errors: bool = True
) -> str | None:
    """Why a TLS session with ``endpoint`` (``tls/host:port``) does not form, in words; None
    if the handshake succeeds both ways (then TLS is not why the peer is missing), and, unless
    ``connect_errors``, if nothing answers there (yet)."""
    host = endpoint_host(endpoint)
    port = endpoint.split("#", 1)[0].split("?", 1)[0].rpartition(":")[2]
    if not endpoint.startswith("tls/") or not host or not port.isdigit():
        return None
    try:
        ctx = _context(tls)
    except (OSError, ssl.SSLError) as err:
        return f"this side's TLS files cannot be loaded ({err})"
    try:
        with (
            socket.create_connection((host, int(port)), timeout=timeout_s) as raw,
            ctx.wrap_socket(raw, server_hostname=host) as conn,
        ):
            return _verdict(conn)
    except ssl.SSLCertVerificationError as err:
        return (
            f"this side refused the certificate of {endpoint}: {err.verify_message} "
            f"(root CA {tls.root_ca})"
        )
    except ssl.SSLError as err:
        return f"the TLS handshake with {endpoint} failed: {_reason(err)}"
    except ConnectionRefusedError:
        return f"nothing listens at {endpoint}" if connect_errors else None
    except OSError as err:
        return f"cannot connect to {endpoint}: {err.strerror or err}" if connect_errors else None


def _context(tls: TlsOptions) -> ssl.SSLContext:
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    ctx.minimum_version = ssl.TLSVersion.TLSv1_2
    ctx.check_hostname = tls.verify_name
    if tls.root_ca is not None:
        ctx.load_verify_locations(cafile=str(tls.root_ca))
    if tls.mutual and tls.certificate is not None and tls.private_key is not None:
        ctx.load_cert_chain(str(tls.certificate), str(tls.private_key))
    return ctx


def _verdict(conn: ssl.SSLSocket) -> str | None:
    """The peer's answer to this side's certificate: an alert, or silence (it waits for
    Zenoh's first message: accepted)."""
    conn.settimeout(ALERT_WAIT_S)
    endpoint = f"tls/{conn.server_hostname}:{conn.getpeername()[1]}"
    try:
        data = conn.recv(1)
    except TimeoutError:
        return None
    except ssl.SSLError as err:
        return f"{endpoint} refused this side's certificate: {_reason(err)}"
    except OSError:
        data = b""
    if not data:
        return f"{endpoint} closed the TLS session at once (it refused this side's certificate?)"
    return None


def _reason(err: ssl.SSLError) -> str:
    """``TLSV1_ALERT_UNKNOWN_CA`` → ``alert unknown ca`` (what the peer said)."""
    reason = str(err.reason or err).lower().replace("_", " ")
    for prefix in ("tlsv13 ", "tlsv1 ", "sslv3 "):
        reason = reason.removeprefix(prefix)
    return reason


def log_tls_refusals() -> None:
    """Let Zenoh's TLS link write to this process's log why it refused a peer (``invalid peer
    certificate: UnknownIssuer``, ``... certificate expired``): without it a site whose peer is
    refused logs nothing. Once per process; a ``RUST_LOG`` the operator set decides instead."""
    import os

    import zenoh

    os.environ.setdefault("NO_COLOR", "1")  # plain lines in a log file
    zenoh.init_log_from_env_or("zenoh_link_tls=warn")  # a second call changes nothing
