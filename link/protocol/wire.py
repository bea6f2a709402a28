"""The wire protocol between nodes and the run controller: versioned binary messages.

Every message is ``header + payload + tag``, little-endian, packed with ``struct`` (never
pickle, so a message from the network can never run code):

======  =====  ===================================================================
field   type   meaning
======  =====  ===================================================================
magic   2 B    ``b"XB"``
version u8     ``PROTOCOL_VERSION``; a different one is refused
kind    u8     ``Kind``
sender  u8     ``Sender``: who sent it (the controller, Module I or Module II)
runlen  u8     length of the run id (1..128)
run_id  bytes  ASCII run id (the run folder's name); a message of another run is refused
seq     u32    per sender and kind, strictly increasing (stamped by ``WireKey.seal``)
step    u32    the sender's simulated exchange step k when it sent (t = k * 10 ms)
sent_ns i64    the sender's clock when it sent [ns] (wall or simulated, see ``node``)
tag     16 B   after the payload: keyed BLAKE2b-128 over everything before it
======  =====  ===================================================================

The tag is a MAC with the run's key (``WireKey``, 256 bits, fresh per run): a message that
does not carry the right tag is refused before it is parsed. ``seal`` stamps the sender and
its sequence number into the header, so the tag covers both; a receiver drops a sequence
number it has seen before (``link.protocol.guard``).

Coupling messages carry *records*, one per exchange, so that the accelerated loop can send
many exchanges in one Zenoh put (batching within the lookahead that the link delay allows);
in real time each put holds one record. Decoding is strict: anything malformed, truncated,
with trailing bytes, of another version or another run raises ``DecodeError``, which a node
counts and drops.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Callable
from hashlib import blake2b
from hmac import compare_digest
from typing import Any

import numpy as np

from link.protocol.messages import (
    FLAG_DUPLICATE,
    FLAG_LATE,
    BadMacError,
    CouplingRecord,
    DecodeError,
    EchoRecord,
    Header,
    Kind,
    Message,
    R,
    Role,
    Sender,
    Table,
    TableBatch,
)

# The message types are the wire's names too (``wire.Kind`` is ``messages.Kind``).
__all__ = [
    "COUPLING_DTYPE", "FLAG_DUPLICATE", "FLAG_LATE", "KEY_SIZE", "MAGIC", "MAX_COLUMNS",
    "MAX_RECORDS", "MAX_ROWS", "MAX_RUN_ID", "PROTOCOL_VERSION", "TAG_SIZE", "BadMacError",
    "CouplingRecord", "DecodeError", "EchoRecord", "Header", "Kind", "Message", "R", "Role",
    "Sender", "Table", "TableBatch", "WireKey", "decode", "encode_coupling",
    "encode_coupling_block", "encode_echo", "encode_json", "encode_start", "encode_table",
    "encode_text", "strip_tag",
]  # fmt: skip


MAGIC = b"XB"
PROTOCOL_VERSION = 2
MAX_RUN_ID = 128
MAX_RECORDS = 65535
MAX_COLUMNS = 1024
MAX_ROWS = 1_000_000

_HEAD = struct.Struct("<2sBBBB")  # magic, version, kind, sender, run id length
_SEQ = struct.Struct("<I")
TAG_SIZE = 16
KEY_SIZE = 32
_HEAD_TAIL = struct.Struct("<IIq")
_COUNT = struct.Struct("<H")
_LEN32 = struct.Struct("<I")
# One coupling record: seq, step, sent_ns, two float64 values.
_COUPLING = struct.Struct("<IIqdd")
# One echo record: seq of the echoed packet, its original send time, echo send time, flags.
_ECHO = struct.Struct("<IqqB")
_START = struct.Struct("<q")
_TABLE_HEAD = struct.Struct("<BBIIH")  # table, role, first_step, rows, columns


_COUPLING_KINDS = (Kind.DEMAND, Kind.FEEDBACK)
_JSON_KINDS = (Kind.HELLO, Kind.READY, Kind.DONE)
_TEXT_KINDS = (Kind.STOP, Kind.ABORT)


def _header(kind: Kind, run_id: str, seq: int, step: int, sent_ns: int) -> bytes:
    rid = run_id.encode("ascii")
    if not 0 < len(rid) <= MAX_RUN_ID:
        raise ValueError(f"run id must be 1..{MAX_RUN_ID} ASCII characters: {run_id!r}")
    return (
        _HEAD.pack(MAGIC, PROTOCOL_VERSION, int(kind), 0, len(rid))
        + rid
        + _HEAD_TAIL.pack(seq & 0xFFFFFFFF, step & 0xFFFFFFFF, sent_ns)
    )


class WireKey:
    """A run's message key: ``seal`` appends the tag, ``verify`` checks and strips it."""

    __slots__ = ("_key",)

    def __init__(self, key: bytes) -> None:
        if len(key) != KEY_SIZE:
            raise ValueError(f"a wire key has {KEY_SIZE} bytes, not {len(key)}")
        self._key = bytes(key)

    @classmethod
    def fresh(cls) -> WireKey:
        import secrets

        return cls(secrets.token_bytes(KEY_SIZE))

    @classmethod
    def from_hex(cls, text: str) -> WireKey:
        try:
            return cls(bytes.fromhex(text))
        except ValueError as err:
            raise DecodeError(f"bad wire key: {err}") from None

    def hex(self) -> str:
        return self._key.hex()

    def __repr__(self) -> str:  # never the key itself in a log or a traceback
        return "WireKey(...)"

    def seal(self, data: bytes, sender: Sender, seq: int) -> bytes:
        """``data`` (an ``encode_*`` message) with ``sender`` and ``seq`` stamped, tag appended."""
        # Few steps and one C call per tag: a loop that seals one message per 10 ms runs this
        # code cold every time, where each interpreter step costs far more than when warm.
        if data[:2] != MAGIC or len(data) < _HEAD.size:
            raise ValueError("not a message of this protocol")
        buf = bytearray(data)
        buf[4] = sender
        _SEQ.pack_into(buf, _HEAD.size + buf[5], seq & 0xFFFFFFFF)
        buf += blake2b(buf, key=self._key, digest_size=TAG_SIZE).digest()
        return bytes(buf)

    def verify(self, buf: bytes) -> bytes:
        """The message without its tag; ``DecodeError('bad MAC')`` if the tag is not ours."""
        body = buf[:-TAG_SIZE]
        if len(buf) <= TAG_SIZE:
            raise DecodeError(f"truncated message ({len(buf)} bytes)")
        tag = blake2b(body, key=self._key, digest_size=TAG_SIZE).digest()
        if not compare_digest(tag, buf[-TAG_SIZE:]):
            raise BadMacError("bad MAC (not sealed with this run's key)")
        return body

    def open(self, buf: bytes, run_id: str | None = None) -> Message:
        """A sealed message, its tag checked, decoded (``BadMacError``, ``DecodeError``)."""
        return decode(self.verify(bytes(buf)), run_id)


def strip_tag(buf: bytes) -> bytes:
    """A sealed message without its (unchecked) tag: for a HELLO that brings the key."""
    if len(buf) <= TAG_SIZE:
        raise DecodeError(f"truncated message ({len(buf)} bytes)")
    return bytes(buf[:-TAG_SIZE])


def encode_coupling(
    kind: Kind, run_id: str, seq: int, step: int, sent_ns: int, records: list[CouplingRecord]
) -> bytes:
    if kind not in _COUPLING_KINDS:
        raise ValueError(f"{kind!r} is not a coupling kind")
    if not 0 < len(records) <= MAX_RECORDS:
        raise ValueError("a coupling message holds 1..65535 records")
    parts = [_header(kind, run_id, seq, step, sent_ns), _COUNT.pack(len(records))]
    pack = _COUPLING.pack
    parts.extend(pack(r.seq, r.step, r.sent_ns, r.a, r.b) for r in records)
    return b"".join(parts)


COUPLING_DTYPE = np.dtype(
    [("seq", "<u4"), ("step", "<u4"), ("sent_ns", "<i8"), ("a", "<f8"), ("b", "<f8")]
)
"""One coupling record as a packed numpy record: the same 32 bytes as ``_COUPLING``."""


def encode_coupling_block(
    kind: Kind, run_id: str, seq: int, step: int, sent_ns: int, records: np.ndarray
) -> bytes:
    """``encode_coupling`` for records held in an array of ``COUPLING_DTYPE`` (byte for byte
    the same message), without a Python object per record."""
    if kind not in _COUPLING_KINDS:
        raise ValueError(f"{kind!r} is not a coupling kind")
    if records.dtype != COUPLING_DTYPE or not 0 < len(records) <= MAX_RECORDS:
        raise ValueError("a coupling block holds 1..65535 records of COUPLING_DTYPE")
    head = _header(kind, run_id, seq, step, sent_ns) + _COUNT.pack(len(records))
    return head + np.ascontiguousarray(records).tobytes()


def encode_echo(run_id: str, seq: int, step: int, sent_ns: int, records: list[EchoRecord]) -> bytes:
    if not 0 < len(records) <= MAX_RECORDS:
        raise ValueError("an echo message holds 1..65535 records")
    parts = [_header(Kind.ECHO, run_id, seq, step, sent_ns), _COUNT.pack(len(records))]
    pack = _ECHO.pack
    parts.extend(pack(r.seq, r.orig_sent_ns, r.echo_sent_ns, r.flags) for r in records)
    return b"".join(parts)


def encode_json(kind: Kind, run_id: str, seq: int, sent_ns: int, obj: dict[str, Any]) -> bytes:
    if kind not in _JSON_KINDS:
        raise ValueError(f"{kind!r} does not carry JSON")
    data = json.dumps(obj, separators=(",", ":")).encode()
    return _header(kind, run_id, seq, 0, sent_ns) + _LEN32.pack(len(data)) + data


def encode_start(run_id: str, seq: int, sent_ns: int, start_wall_ns: int) -> bytes:
    return _header(Kind.START, run_id, seq, 0, sent_ns) + _START.pack(start_wall_ns)


def encode_text(kind: Kind, run_id: str, seq: int, step: int, sent_ns: int, text: str) -> bytes:
    if kind not in _TEXT_KINDS:
        raise ValueError(f"{kind!r} does not carry text")
    data = text.encode()[:65535]
    return _header(kind, run_id, seq, step, sent_ns) + _COUNT.pack(len(data)) + data


def encode_table(run_id: str, seq: int, step: int, sent_ns: int, batch: TableBatch) -> bytes:
    names = list(batch.columns)
    if not 0 < len(names) <= MAX_COLUMNS:
        raise ValueError("a table batch holds 1..1024 columns")
    rows = len(batch.columns[names[0]])
    parts = [
        _header(Kind.TABLE, run_id, seq, step, sent_ns),
        _TABLE_HEAD.pack(int(batch.table), int(batch.role), batch.first_step, rows, len(names)),
    ]
    for name in names:
        raw = name.encode()
        parts.append(_COUNT.pack(len(raw)) + raw)
    for name in names:
        col = np.ascontiguousarray(batch.columns[name], dtype="<f8")
        if col.shape != (rows,):
            raise ValueError(f"column {name!r} has {col.shape}, expected ({rows},)")
        parts.append(col.tobytes())
    return b"".join(parts)


class _Reader:
    """Bounds-checked cursor over a message; every overrun is a ``DecodeError``."""

    __slots__ = ("buf", "pos")

    def __init__(self, buf: bytes) -> None:
        self.buf = buf
        self.pos = 0

    def take(self, n: int) -> bytes:
        end = self.pos + n
        if n < 0 or end > len(self.buf):
            raise DecodeError(f"truncated message ({len(self.buf)} bytes)")
        out = self.buf[self.pos : end]
        self.pos = end
        return out

    def unpack(self, st: struct.Struct) -> tuple[Any, ...]:
        return st.unpack(self.take(st.size))

    def finish(self) -> None:
        if self.pos != len(self.buf):
            raise DecodeError(f"{len(self.buf) - self.pos} trailing bytes")


def decode(buf: bytes, run_id: str | None = None) -> Message:
    """Decode one message without its tag (``WireKey.open`` checks and strips the tag first);
    ``run_id`` (if given) must match. Raises ``DecodeError``."""
    r = _Reader(bytes(buf))
    header = _decode_header(r, run_id)
    body = _BODIES[header.kind](r, header.kind)
    r.finish()
    return Message(header, body)


def _decode_header(r: _Reader, run_id: str | None) -> Header:
    magic, version, kind_raw, sender_raw, rlen = r.unpack(_HEAD)
    if magic != MAGIC:
        raise DecodeError("bad magic")
    if version != PROTOCOL_VERSION:
        raise DecodeError(f"protocol version {version}, expected {PROTOCOL_VERSION}")
    try:
        kind = Kind(kind_raw)
    except ValueError as err:
        raise DecodeError(f"unknown message kind {kind_raw}") from err
    try:
        sender = Sender(sender_raw)
    except ValueError as err:
        raise DecodeError(f"unknown sender {sender_raw}") from err
    if not 0 < rlen <= MAX_RUN_ID:
        raise DecodeError(f"bad run id length {rlen}")
    try:
        rid = r.take(rlen).decode("ascii")
    except UnicodeDecodeError as err:
        raise DecodeError("run id is not ASCII") from err
    if run_id is not None and rid != run_id:
        raise DecodeError(f"message of run {rid!r}, expected {run_id!r}")
    seq, step, sent_ns = r.unpack(_HEAD_TAIL)
    return Header(kind, sender, rid, seq, step, sent_ns)


def _records(r: _Reader, kind: Kind) -> list[CouplingRecord] | list[EchoRecord]:
    (count,) = r.unpack(_COUNT)
    if count == 0:
        raise DecodeError("empty record batch")
    if kind == Kind.ECHO:
        return [EchoRecord(*t) for t in _ECHO.iter_unpack(r.take(_ECHO.size * count))]
    return [CouplingRecord(*t) for t in _COUPLING.iter_unpack(r.take(_COUPLING.size * count))]


def _json_body(r: _Reader, kind: Kind) -> dict[str, Any]:
    (n,) = r.unpack(_LEN32)
    try:
        body = json.loads(r.take(n).decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DecodeError(f"bad JSON body: {err}") from err
    if not isinstance(body, dict):
        raise DecodeError("JSON body is not an object")
    return body


def _start_body(r: _Reader, kind: Kind) -> int:
    (start_wall_ns,) = r.unpack(_START)
    return int(start_wall_ns)


def _text_body(r: _Reader, kind: Kind) -> str:
    (n,) = r.unpack(_COUNT)
    return r.take(n).decode("utf-8", errors="replace")


def _table_body(r: _Reader, kind: Kind) -> TableBatch:
    table_raw, role_raw, first, rows, ncols = r.unpack(_TABLE_HEAD)
    try:
        table, role = Table(table_raw), Role(role_raw)
    except ValueError as err:
        raise DecodeError(f"bad table/role {table_raw}/{role_raw}") from err
    if not 0 < ncols <= MAX_COLUMNS or rows > MAX_ROWS:
        raise DecodeError(f"bad table size {rows}x{ncols}")
    names = []
    for _ in range(ncols):
        (n,) = r.unpack(_COUNT)
        try:
            names.append(r.take(n).decode())
        except UnicodeDecodeError as err:
            raise DecodeError("column name is not UTF-8") from err
    if len(set(names)) != ncols:
        raise DecodeError("duplicate column names")
    cols = {name: np.frombuffer(r.take(8 * rows), dtype="<f8").astype(np.float64) for name in names}
    return TableBatch(table, role, first, cols)


_BODIES: dict[Kind, Callable[[_Reader, Kind], Any]] = {
    Kind.DEMAND: _records,
    Kind.FEEDBACK: _records,
    Kind.ECHO: _records,
    Kind.HELLO: _json_body,
    Kind.READY: _json_body,
    Kind.DONE: _json_body,
    Kind.START: _start_body,
    Kind.STOP: _text_body,
    Kind.ABORT: _text_body,
    Kind.TABLE: _table_body,
}
"""How each kind's payload is read: every kind has one (a kind without is refused above)."""
