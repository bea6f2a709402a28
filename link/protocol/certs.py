"""Whom a site certificate speaks for: its subject's common name, as Zenoh's access control
reads it (the first common name of the first certificate), and the check that this site's own
certificate is named for the participants it runs (``link.protocol.keys.cert_name``).

Between sites every session takes a participant's keys only from a certificate whose common
name speaks for that participant (``link.protocol.keys.site_acl``): a certificate of another name
gets
a TLS session and then nothing through, which a run would only show as a node that never
appears. So each side checks its own certificate's name before it opens a session, and a
wrong one is one line naming the file and the name it needs.

The same goes for what a TLS handshake would refuse later with nothing more than a peer that
never appears: ``check_tls_files`` (run by ``link.protocol.sessions.TlsOptions.check``, so by the
controller, a node and a router before they open a session) refuses, in one line naming the
file, a certificate that has expired or is not yet valid, a site certificate the root CA did
not issue, and a private key that is not the certificate's.

The certificates are read with ``cryptography``'s X.509 parser.
"""

from __future__ import annotations

import datetime as dt
import itertools
from collections.abc import Iterable
from pathlib import Path

from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.x509.oid import NameOID

from link.protocol import keys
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


def check_tls_files(
    root_ca: Path | None,
    certificate: Path | None,
    private_key: Path | None,
    now: dt.datetime | None = None,
) -> None:
    """Refuse, in one line naming the file, what the TLS handshake would refuse: a certificate
    out of its validity period, a site certificate not issued by the root CA, a private key
    that is not the certificate's."""
    now = now or dt.datetime.now(dt.UTC)
    roots = _certificates(root_ca, "TLS root CA") if root_ca is not None else []
    if certificate is None:
        if roots and not any(_valid_at(c, now) for c in roots):
            _check_dates(roots[0], root_ca, "TLS root CA", now)
        return
    chain = _certificates(certificate, "TLS certificate")
    for cert in chain:
        _check_dates(cert, certificate, "TLS certificate", now)
    if roots:
        root = _issuer(chain, roots)
        if root is None:
            raise ConfigError(
                f"TLS certificate {certificate}: not issued by the root CA {root_ca} "
                f"(its issuer is {chain[-1].issuer.rfc4514_string()!r}): the other sites, "
                "which trust that CA, would refuse it"
            )
        _check_dates(root, root_ca, "TLS root CA", now)
    if private_key is not None:
        _check_key(private_key, certificate, chain[0])


def _certificates(path: Path, what: str) -> list[x509.Certificate]:
    try:
        data = Path(path).read_bytes()
    except OSError as err:
        raise ConfigError(f"{what} {path}: {err.strerror}") from None
    try:
        certs = x509.load_pem_x509_certificates(data)
    except ValueError:
        certs = []
    if not certs:
        raise ConfigError(f"{what} {path}: not a readable PEM X.509 certificate")
    return certs


def _valid_at(cert: x509.Certificate, now: dt.datetime) -> bool:
    return cert.not_valid_before_utc <= now <= cert.not_valid_after_utc


def _check_dates(cert: x509.Certificate, path: Path | None, what: str, now: dt.datetime) -> None:
    if now > cert.not_valid_after_utc:
        when = f"expired on {cert.not_valid_after_utc:%Y-%m-%d %H:%M} UTC"
    elif now < cert.not_valid_before_utc:
        when = f"not valid before {cert.not_valid_before_utc:%Y-%m-%d %H:%M} UTC"
    else:
        return
    name = cert.subject.rfc4514_string()
    raise ConfigError(f"{what} {path}: {name!r} {when}; a TLS peer would refuse it")


def _issuer(
    chain: list[x509.Certificate], roots: list[x509.Certificate]
) -> x509.Certificate | None:
    """The root CA that issued the chain (its certificates in order, each issued by the next)."""
    for child, parent in itertools.pairwise(chain):
        if not _issued_by(child, parent):
            return None
    return next((r for r in roots if _issued_by(chain[-1], r)), None)


def _issued_by(child: x509.Certificate, parent: x509.Certificate) -> bool:
    try:
        child.verify_directly_issued_by(parent)
    except (ValueError, TypeError, InvalidSignature):
        return False
    return True


def _check_key(key_path: Path, cert_path: Path, cert: x509.Certificate) -> None:
    try:
        data = Path(key_path).read_bytes()
    except OSError as err:
        raise ConfigError(f"TLS private key {key_path}: {err.strerror}") from None
    try:
        key = serialization.load_pem_private_key(data, password=None)
    except (ValueError, TypeError):
        raise ConfigError(
            f"TLS private key {key_path}: not a readable unencrypted PEM private key"
        ) from None
    der = serialization.Encoding.DER
    spki = serialization.PublicFormat.SubjectPublicKeyInfo
    if key.public_key().public_bytes(der, spki) != cert.public_key().public_bytes(der, spki):
        raise ConfigError(f"TLS private key {key_path}: not the key of certificate {cert_path}")
