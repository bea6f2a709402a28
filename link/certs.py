"""Whom a site certificate speaks for: its subject's common name, as Zenoh's access control
reads it (the first common name of the first certificate), and the check that this site's own
certificate is named for the participants it runs (``link.keys.cert_name``).

Between sites every session takes a participant's keys only from a certificate whose common
name speaks for that participant (``link.keys.site_acl``): a certificate of another name gets
a TLS session and then nothing through, which a run would only show as a node that never
appears. So each side checks its own certificate's name before it opens a session, and a
wrong one is one line naming the file and the name it needs.

The certificate is read with ``cryptography``'s X.509 parser.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from cryptography import x509
from cryptography.x509.oid import NameOID

from link import keys
from sim.errors import ConfigError


def common_name(path: Path) -> str | None:
    """The first common name in the subject of the first certificate of a PEM file; None if
    the subject has none."""
    try:
        data = Path(path).read_bytes()
    except OSError as err:
        raise ConfigError(f"TLS certificate {path}: {err.strerror}") from None
    try:
        cert = x509.load_pem_x509_certificate(data)
    except ValueError:
        raise ConfigError(f"TLS certificate {path}: not a readable PEM X.509 certificate") from None
    names = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    if not names:
        return None
    value = names[0].value
    return value.decode() if isinstance(value, bytes) else value


def check_site_certificate(certificate: Path, roles: Iterable[str], what: str) -> None:
    """``what``'s certificate must speak for every one of ``roles`` (``keys.cert_name``); the
    router's (``roles`` empty) must be named ``keys.ROUTER_NAME``."""
    wanted = tuple(roles)
    name = common_name(certificate)
    if not wanted:
        if name != keys.ROUTER_NAME:
            raise ConfigError(
                f"{what}: certificate {certificate} has the common name {name!r}; a router's "
                f"certificate must be named {keys.ROUTER_NAME!r} (the sites take relayed "
                "traffic only from that name)"
            )
        return
    speaks = keys.cert_roles(name or "")
    if not set(wanted) <= set(speaks):
        raise ConfigError(
            f"{what}: certificate {certificate} has the common name {name!r}; between sites "
            "a certificate's common name names the participants its site runs, so this "
            f"site's must be {keys.cert_name(wanted)!r} (the other sites take "
            f"{' and '.join(wanted)}'s keys only from that name)"
        )
