"""Whom a site certificate speaks for: its subject's common name, as Zenoh's access control
reads it (the first common name of the first certificate), and the check that this site's own
certificate is named for the participants it runs (``link.keys.cert_name``).

Between sites every session takes a participant's keys only from a certificate whose common
name speaks for that participant (``link.keys.site_acl``): a certificate of another name gets
a TLS session and then nothing through, which a run would only show as a node that never
appears. So each side checks its own certificate's name before it opens a session, and a
wrong one is one line naming the file and the name it needs.

The reader is a minimal DER walk (no X.509 library is a dependency): certificate → to-be-signed
part → subject → the first ``commonName`` (OID 2.5.4.3) attribute.
"""

from __future__ import annotations

import base64
import binascii
import re
from collections.abc import Iterable
from pathlib import Path

from link import keys
from sim.errors import ConfigError

_PEM = re.compile(r"-----BEGIN CERTIFICATE-----(.+?)-----END CERTIFICATE-----", re.S)
_COMMON_NAME = bytes([0x55, 0x04, 0x03])  # OID 2.5.4.3
_SEQUENCE, _SET, _OID, _VERSION = 0x30, 0x31, 0x06, 0xA0
_STRINGS = {
    0x0C: "utf-8",  # UTF8String
    0x13: "ascii",  # PrintableString
    0x16: "ascii",  # IA5String
    0x14: "latin-1",  # TeletexString
    0x1E: "utf-16-be",  # BMPString
    0x1C: "utf-32-be",  # UniversalString
}


def common_name(path: Path) -> str | None:
    """The first common name in the subject of the first certificate of a PEM file; None if
    the subject has none."""
    try:
        text = Path(path).read_text(encoding="ascii", errors="replace")
    except OSError as err:
        raise ConfigError(f"TLS certificate {path}: {err.strerror}") from None
    m = _PEM.search(text)
    if m is None:
        raise ConfigError(f"TLS certificate {path}: no PEM certificate in it")
    try:
        return _subject_common_name(base64.b64decode("".join(m.group(1).split()), validate=True))
    except (ValueError, IndexError, binascii.Error, UnicodeDecodeError):
        raise ConfigError(f"TLS certificate {path}: not a readable X.509 certificate") from None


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


def _subject_common_name(der: bytes) -> str | None:
    tag, start, end = _tlv(der, 0)
    _expect(tag, _SEQUENCE)  # Certificate
    tag, start, end = _tlv(der, start)
    _expect(tag, _SEQUENCE)  # TBSCertificate
    fields = _items(der, start, end)
    if fields and fields[0][0] == _VERSION:
        fields = fields[1:]
    # serialNumber, signature, issuer, validity, subject
    tag, start, end = fields[4]
    _expect(tag, _SEQUENCE)
    for rdn_tag, rdn_start, rdn_end in _items(der, start, end):
        _expect(rdn_tag, _SET)
        for atv_tag, atv_start, atv_end in _items(der, rdn_start, rdn_end):
            _expect(atv_tag, _SEQUENCE)
            (oid_tag, oid_start, oid_end), (value_tag, value_start, value_end) = _items(
                der, atv_start, atv_end
            )
            _expect(oid_tag, _OID)
            if der[oid_start:oid_end] == _COMMON_NAME:
                codec = _STRINGS.get(value_tag)
                if codec is None:
                    raise ValueError(f"common name of ASN.1 type {value_tag:#x}")
                return der[value_start:value_end].decode(codec)
    return None


def _tlv(der: bytes, pos: int) -> tuple[int, int, int]:
    """Tag, start and end of the value of the DER element at ``pos`` (one-byte tags)."""
    tag, n = der[pos], der[pos + 1]
    pos += 2
    if n & 0x80:
        width = n & 0x7F
        if not 1 <= width <= 4:
            raise ValueError("bad DER length")
        n = int.from_bytes(der[pos : pos + width], "big")
        pos += width
    if pos + n > len(der):
        raise ValueError("truncated DER")
    return tag, pos, pos + n


def _items(der: bytes, start: int, end: int) -> list[tuple[int, int, int]]:
    out = []
    while start < end:
        out.append(_tlv(der, start))
        start = out[-1][2]
    return out


def _expect(tag: int, wanted: int) -> None:
    if tag != wanted:
        raise ValueError(f"DER tag {tag:#x}, expected {wanted:#x}")
