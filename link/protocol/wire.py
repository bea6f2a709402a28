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
from dataclasses import dataclass
from enum import IntEnum
from hashlib import blake2b
from hmac import compare_digest
from typing import Any, TypeVar

import numpy as np

from sim.errors import LinkError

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


class Kind(IntEnum):
    """Message kinds (the header's ``kind``)."""

    DEMAND = 1
    """I → II: torque demand records."""
    FEEDBACK = 2
    """II → I: vehicle feedback records."""
    ECHO = 3
    """Echo of coupling records (seq + original send time) for the per-packet roundtrip."""
    HELLO = 10
    """Controller → node: the run plan (``link.plan.runplan.RunPlan``, JSON object)."""
    READY = 11
    """Node → controller: built its module, sees its peer, ready to start (JSON info)."""
    START = 12
    """Controller → nodes: common start time [wall ns since the epoch]."""
    STOP = 13
    """Controller → nodes: clean stop (text reason)."""
    ABORT = 14
    """Anyone → everyone: the run is aborted (text reason)."""
    DONE = 15
    """Node → controller: finished its last exchange and flushed its data (JSON summary)."""
    TABLE = 20
    """Node → anyone: a batch of table rows (float64 columns), under ``xil/<run_id>/**``."""


class Role(IntEnum):
    I = 1  # noqa: E741 - the paper's "Module I"
    II = 2


class Sender(IntEnum):
    """Who sent a message (the header's ``sender``): the controller or a module's node."""

    CTL = 0
    I = 1  # noqa: E741
    II = 2

    @property
    def who(self) -> str:
        """The name in the key space (``ctl``, ``I``, ``II``)."""
        return "ctl" if self is Sender.CTL else self.name


class Table(IntEnum):
    SIGNALS = 1
    LINK = 2
    HEALTH = 3


FLAG_LATE = 1
"""Echo flag: the packet reached the receiver after a newer one (superseded, not used)."""
FLAG_DUPLICATE = 2


class DecodeError(LinkError):
    """A message that is not a valid message of this protocol and run (dropped and counted)."""


class BadMacError(DecodeError):
    """A message whose tag is not the run key's: forged, or of another run."""


@dataclass(frozen=True, slots=True)
class Header:
    kind: Kind
    sender: Sender
    run_id: str
    seq: int
    step: int
    sent_ns: int


@dataclass(frozen=True, slots=True)
class CouplingRecord:
    """One exchange's coupling signal: ``values`` are (torque N·m, brake N) for a demand and
    (speed m/s, motor power W) for a feedback."""

    seq: int
    step: int
    sent_ns: int
    a: float
    b: float


@dataclass(frozen=True, slots=True)
class EchoRecord:
    seq: int
    orig_sent_ns: int
    echo_sent_ns: int
    flags: int


R = TypeVar("R", CouplingRecord, EchoRecord)
"""A record with a sequence number (coupling or echo)."""


@dataclass(frozen=True, slots=True)
class TableBatch:
    """Consecutive rows of one node's table: ``columns`` share the same length."""

    table: Table
    role: Role
    first_step: int
    columns: dict[str, np.ndarray]


@dataclass(frozen=True, slots=True)
class Message:
    header: Header
    body: Any
    """``list[CouplingRecord]``, ``list[EchoRecord]``, ``dict`` (HELLO/READY/DONE), ``int``
    (START), ``str`` (STOP/ABORT) or ``TableBatch``."""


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
    header = Header(kind, sender, rid, seq, step, sent_ns)
    body: Any
    if kind in _COUPLING_KINDS or kind == Kind.ECHO:
        (count,) = r.unpack(_COUNT)
        if count == 0:
            raise DecodeError("empty record batch")
        st = _ECHO if kind == Kind.ECHO else _COUPLING
        raw = r.take(st.size * count)
        cls = EchoRecord if kind == Kind.ECHO else CouplingRecord
        body = [cls(*t) for t in st.iter_unpack(raw)]
    elif kind in _JSON_KINDS:
        (n,) = r.unpack(_LEN32)
        try:
            body = json.loads(r.take(n).decode())
        except (UnicodeDecodeError, json.JSONDecodeError) as err:
            raise DecodeError(f"bad JSON body: {err}") from err
        if not isinstance(body, dict):
            raise DecodeError("JSON body is not an object")
    elif kind == Kind.START:
        (body,) = r.unpack(_START)
    elif kind in _TEXT_KINDS:
        (n,) = r.unpack(_COUNT)
        body = r.take(n).decode("utf-8", errors="replace")
    else:  # TABLE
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
        cols = {
            name: np.frombuffer(r.take(8 * rows), dtype="<f8").astype(np.float64) for name in names
        }
        body = TableBatch(table, role, first, cols)
    r.finish()
    return Message(header, body)
