"""Which address a Zenoh endpoint listens on, worked out as Zenoh works it out.

Zenoh (1.10) resolves an endpoint's host with the C library's ``getaddrinfo``: besides
``0.0.0.0`` and ``[::]``, the legacy ``inet_aton`` spellings ``0``, ``0x0``, ``00.0.0.0``,
``0.0`` and every other spelling of the unspecified address (``[0:0:0:0:0:0:0:0]``,
``[::ffff:0.0.0.0]``, a host name that resolves to one of them) listen on every interface.
So the host is resolved here the same way (``socket.getaddrinfo``, the same library call) and
each address is judged with ``ipaddress``, never by matching text.
"""

from __future__ import annotations

import ipaddress
import socket
from collections.abc import Sequence

from sim.errors import ConfigError

IPAddress = ipaddress.IPv4Address | ipaddress.IPv6Address


def endpoint_host(endpoint: str) -> str | None:
    """The host of ``<proto>/<host>:<port>[?metadata][#config]`` (brackets of an IPv6 address
    removed); None for an endpoint without a host (``unixsock-stream/<path>``)."""
    proto, _, address = endpoint.partition("/")
    if proto.startswith("unixsock"):
        return None
    address = address.split("#", 1)[0].split("?", 1)[0]
    host = address.rpartition(":")[0]
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    return host


def host_addresses(host: str) -> list[IPAddress]:
    """The addresses ``host`` means to Zenoh: a literal address, else what ``getaddrinfo``
    gives (which also reads the ``inet_aton`` forms); empty if it does not resolve (Zenoh
    then cannot listen on it either)."""
    try:
        return [ipaddress.ip_address(host)]
    except ValueError:
        pass
    try:
        infos = socket.getaddrinfo(host, None, type=socket.SOCK_STREAM)
    except (OSError, UnicodeError):
        return []
    return [ipaddress.ip_address(str(info[4][0]).split("%", 1)[0]) for info in infos]


def is_unspecified(addr: IPAddress) -> bool:
    """``0.0.0.0``, ``::`` or ``::ffff:0.0.0.0`` (an IPv4-mapped unspecified address)."""
    if addr.is_unspecified:
        return True
    mapped = getattr(addr, "ipv4_mapped", None)
    return mapped is not None and mapped.is_unspecified


def every_interface(endpoint: str) -> IPAddress | None:
    """The unspecified address ``endpoint`` would listen on, or None (a host of its own)."""
    host = endpoint_host(endpoint)
    if host is None:
        return None
    if host == "":
        return ipaddress.IPv4Address(0)  # no host at all: no address is chosen
    return next((a for a in host_addresses(host) if is_unspecified(a)), None)


def check_listen(what: str, listen: Sequence[str], *, mutual: bool) -> None:
    """Listening on every interface needs mutual TLS: one line naming the endpoint."""
    if mutual:
        return
    for ep in listen:
        addr = every_interface(ep)
        if addr is not None:
            raise ConfigError(
                f"{what}: --listen {ep} (every interface) needs mutual TLS "
                f"(--tls-root-ca, --tls-cert, --tls-key): its host {endpoint_host(ep)!r} "
                f"is the unspecified address {addr}"
            )
