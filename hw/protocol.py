"""The MiniHiL CAN protocol: frames from ``minihil.dbc``, rolling counter and checksum.

Every byte on the bus is encoded and decoded by cantools from the ``.dbc`` shipped in this
package; this module adds what a DBC cannot say: the rolling counter (4 bits, +1 per frame of an
ID), the CRC-8/SAE-J1850 checksum over the arbitration ID and payload bytes 0..6, and the rules
by which a receiver rejects a malformed frame (wrong DLC, bad checksum, stale counter) and counts
it. Both ends — the bench client and the software bench — use the same ``FrameEncoder`` and
``FrameDecoder``; the host's decoder is stricter (``STATUS_COUNTER_STEP``) and checks each
status frame's physics before it is accepted (``hw.plausibility``).

The checksum and counter guard against faults, not against a sender who knows this file: a
CRC-8 is no secret. A random frame on a status ID passes the checksum 1 time in 256 and the
host's counter rule 2 times in 16 (1 in 2,048 for both); one forged with a valid checksum and
a random counter passes 1 time in 8, and then meets the plausibility checks.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from typing import Any, cast

import can
import cantools
from cantools.database.can import Database, Message

from sim.errors import BenchError

DBC_FILE = "minihil.dbc"

CMD = "BENCH_CMD"
STATUS_MECH = "BENCH_STATUS_MECH"
STATUS_ELEC = "BENCH_STATUS_ELEC"
STATUS_THERM = "BENCH_STATUS_THERM"
COMMAND_FRAMES = (CMD,)
STATUS_FRAMES = (STATUS_MECH, STATUS_ELEC, STATUS_THERM)

COUNTER_MODULO = 16
# A counter step of 1..MAX_COUNTER_STEP is accepted (step-1 frames were missed); 0 is a repeat
# and MAX_COUNTER_STEP+1..15 is a frame from the past: both are stale.
MAX_COUNTER_STEP = 7
STATUS_COUNTER_STEP = 2
"""The host accepts a status frame whose counter is the next one or the one after it (one
frame missed). Its receive path (python-can's queue, a loopback socket, an adapter's FIFO) does
not lose frames in normal operation; one lost in an overrun costs nothing, and a random
counter passes 2 times in 16 instead of 7."""
# After this many stale frames in a row whose counters continue each other (c, c+1, c+2) the
# sender has evidently restarted: resynchronise. Stale frames with unrelated counters (junk)
# never make a chain; a live sender also comes round to the expected counter within 16 frames.
RESYNC_AFTER_STALE = 3
FRAME_LENGTH = 8


class BenchState(enum.IntEnum):
    """``BenchState`` in ``BENCH_STATUS_MECH``."""

    STANDBY = 0
    RUNNING = 1
    FAULT = 2


class Fault(enum.IntFlag):
    """Latched fault bits of ``BENCH_STATUS_ELEC`` (cleared only by an explicit reset)."""

    NONE = 0
    WATCHDOG = 1
    ESTOP = 2
    OVERSPEED = 4
    SETPOINT_LIMIT = 8
    OVERTEMP = 16
    BAD_FRAMES = 32
    BUS_FLOOD = 64


FAULT_SIGNALS: dict[Fault, str] = {
    Fault.WATCHDOG: "FaultWatchdog",
    Fault.ESTOP: "FaultEStop",
    Fault.OVERSPEED: "FaultOverSpeed",
    Fault.SETPOINT_LIMIT: "FaultSetpointLimit",
    Fault.OVERTEMP: "FaultOverTemp",
    Fault.BAD_FRAMES: "FaultBadFrames",
    Fault.BUS_FLOOD: "FaultBusFlood",
}

FAULT_WORDS: dict[Fault, str] = {
    Fault.WATCHDOG: "no valid command frame within the watchdog timeout",
    Fault.ESTOP: "emergency stop pressed or commanded",
    Fault.OVERSPEED: "shaft over-speed (above 6000 r/min)",
    Fault.SETPOINT_LIMIT: "setpoint beyond the motor limits (10.3 Nm, 6000 r/min)",
    Fault.OVERTEMP: "motor winding over-temperature",
    Fault.BAD_FRAMES: "too many malformed command frames",
    Fault.BUS_FLOOD: "CAN bus flooded: malformed command frames came faster than the host sends",
}


def describe_faults(faults: Fault, rejected_per_s: int | None = None) -> str:
    """The fault bits in plain words, e.g. ``"emergency stop pressed or commanded"``;
    ``rejected_per_s``: the bench's rejected command frames in the last second (a flood's)."""
    words = [text for bit, text in FAULT_WORDS.items() if faults & bit]
    if faults & Fault.BUS_FLOOD and rejected_per_s:
        flood = FAULT_WORDS[Fault.BUS_FLOOD]
        words[words.index(flood)] = (
            f"CAN bus flooded: {rejected_per_s} rejected command frames in the last second"
        )
    return "; ".join(words) if words else "no fault"


def reported_faults(elec: Decoded) -> Fault:
    """The fault bits a decoded ``BENCH_STATUS_ELEC`` frame reports."""
    bits = Fault.NONE
    for bit, signal in FAULT_SIGNALS.items():
        if elec.signals.get(signal):
            bits |= bit
    return bits


def fault_names(faults: Fault) -> list[str]:
    """Names of the set bits, lower case (``["watchdog", "estop"]``), for ``run.json``."""
    return [str(bit.name).lower() for bit in FAULT_SIGNALS if faults & bit]


@cache
def load_database() -> Database:
    """The bench's CAN database, parsed once from the packaged ``minihil.dbc``."""
    text = resources.files("hw").joinpath(DBC_FILE).read_text(encoding="utf-8")
    db = cantools.database.load_string(text, database_format="dbc")
    if not isinstance(db, Database):  # pragma: no cover - the file is ours and is a DBC
        raise BenchError(f"hw/{DBC_FILE}: not a CAN database")
    return db


def cycle_time_s(frame: str) -> float:
    """Nominal cycle time of ``frame`` [s], from the DBC's ``GenMsgCycleTime``."""
    ms = load_database().get_message_by_name(frame).cycle_time
    if not ms:
        raise BenchError(f"hw/{DBC_FILE}: frame {frame} has no GenMsgCycleTime")
    return ms / 1000.0


def _crc8_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8_TABLE = _crc8_table()


def crc8_sae_j1850(data: bytes) -> int:
    """CRC-8/SAE-J1850: poly 0x1D, init 0xFF, xorout 0xFF, not reflected (check 0x4B)."""
    crc = 0xFF
    table = _CRC8_TABLE  # one lookup per byte instead of eight shifts
    for byte in data:
        crc = table[crc ^ byte]
    return crc ^ 0xFF


def frame_checksum(frame_id: int, payload: bytes) -> int:
    """Checksum of one frame: CRC-8/SAE-J1850 over the ID (2 bytes, low first) and bytes 0..6."""
    return crc8_sae_j1850(bytes((frame_id & 0xFF, (frame_id >> 8) & 0xFF)) + payload[:7])


@cache
def _counter_signal(message: Message) -> str:
    return next(s.name for s in message.signals if s.name.endswith("Counter"))


@cache
def _checksum_signal(message: Message) -> str:
    return next(s.name for s in message.signals if s.name.endswith("Checksum"))


@cache
def _checksum_is_last_byte(message: Message) -> bool:
    """The checksum is byte 7 as a plain unsigned byte (then it is patched in, not encoded)."""
    sig = message.get_signal_by_name(_checksum_signal(message))
    return (
        sig.start == 8 * (FRAME_LENGTH - 1)
        and sig.length == 8
        and sig.byte_order == "little_endian"
        and not sig.is_signed
        and sig.scale == 1
        and sig.offset == 0
    )


@cache
def _signal_ranges(message: Message) -> tuple[tuple[str, float, float], ...]:
    """(name, minimum, maximum) of each signal of ``message`` (±inf where the DBC has none)."""
    return tuple(
        (
            sig.name,
            -math.inf if sig.minimum is None else sig.minimum,
            math.inf if sig.maximum is None else sig.maximum,
        )
        for sig in message.signals
    )


class FrameEncoder:
    """Encodes frames with cantools, adding the rolling counter and checksum of each ID.

    Physical values beyond a signal's DBC range are saturated to it, as a transmitter's
    fixed-point conversion would; limits that matter are enforced before encoding.
    """

    def __init__(self) -> None:
        self._db = load_database()
        self._counters: dict[int, int] = {}

    def encode(self, frame: str, signals: Mapping[str, float | int | str]) -> can.Message:
        """One ``can.Message`` of ``frame`` with ``signals`` (counter and checksum added)."""
        message = self._db.get_message_by_name(frame)
        counter = self._counters.get(message.frame_id, -1)
        counter = (counter + 1) % COUNTER_MODULO
        self._counters[message.frame_id] = counter
        return self.encode_raw(frame, signals, counter=counter)

    def encode_raw(
        self,
        frame: str,
        signals: Mapping[str, float | int | str],
        *,
        counter: int,
        checksum: int | None = None,
    ) -> can.Message:
        """Encode with an explicit counter and (if given) a deliberately chosen checksum."""
        message = self._db.get_message_by_name(frame)
        values: dict[str, Any] = {}
        for name, lo, hi in _signal_ranges(message):
            value = signals.get(name, 0)
            if isinstance(value, int | float) and not isinstance(value, bool):
                value = min(max(value, lo), hi)
            values[name] = value
        values[_counter_signal(message)] = counter
        values[_checksum_signal(message)] = 0
        # Every value is within its range (saturated above): cantools' own check is redundant.
        payload = bytearray(message.encode(values, strict=False))
        value = frame_checksum(message.frame_id, bytes(payload)) if checksum is None else checksum
        if _checksum_is_last_byte(message):
            payload[FRAME_LENGTH - 1] = value  # what a second encode would give, at half the cost
        else:  # pragma: no cover - every frame of minihil.dbc has its checksum in byte 7
            values[_checksum_signal(message)] = value
            payload = bytearray(message.encode(values))
        # is_rx=False: the encoder makes what this node transmits (the log shows its direction).
        return can.Message(
            arbitration_id=message.frame_id, data=payload, is_extended_id=False, is_rx=False
        )


class Ignored(enum.Enum):
    """Frames a receiver ignores without decoding them: not malformed, just not its frames."""

    ERROR_FRAME = "error_frame"
    REMOTE_FRAME = "remote_frame"
    EXTENDED_ID = "extended_id"
    """A 29-bit ID: the MiniHiL protocol is 11-bit only, so 29-bit 0x100 is not BENCH_CMD."""
    UNKNOWN_ID = "unknown_id"


class Reject(enum.Enum):
    """Why a received frame was rejected."""

    UNKNOWN_ID = "unknown_id"
    DLC = "wrong_dlc"
    CHECKSUM = "bad_checksum"
    COUNTER = "stale_counter"
    ENVELOPE = "out_of_envelope"
    """A value beyond what the bench can measure (``hw.plausibility``)."""
    RATE = "rate_limit"
    """A value changed faster since the last accepted frame than the bench's physics allows."""
    COMMAND = "not_commanded"
    """A torque the bench was not commanded (``hw.plausibility.StatusCheck``)."""


Check = Callable[
    [str, Mapping[str, Any], Mapping[str, Any] | None, float], tuple[Reject, str] | None
]
"""A receiver's plausibility check: (frame, signals, last accepted signals of that frame or
None, time since it [s]) -> (why, signal) if the frame is implausible, else None."""


@dataclass
class FrameStats:
    """Receive statistics of one frame ID."""

    accepted: int = 0
    missed: int = 0
    """Frames inferred lost from counter gaps."""
    rejected: dict[str, int] = field(default_factory=dict)
    implausible: dict[str, int] = field(default_factory=dict)
    """Frames rejected by the plausibility check, by the signal that failed it."""
    first_time_s: float | None = None
    last_time_s: float | None = None
    max_gap_s: float = 0.0
    """Largest interval between two accepted frames [s]."""

    def as_dict(self) -> dict[str, Any]:
        return {
            "accepted": self.accepted,
            "missed": self.missed,
            "rejected": dict(self.rejected),
            "implausible": dict(self.implausible),
            "max_gap_s": self.max_gap_s,
        }


@dataclass(frozen=True)
class Decoded:
    """An accepted frame: its DBC name, physical signal values and receive time [s]."""

    frame: str
    signals: dict[str, Any]
    time_s: float


class FrameDecoder:
    """Validates and decodes the frames of ``frames``; rejects and counts malformed ones.

    A frame of a known ID is checked in this order and counted under the first check it
    fails: DLC, checksum, ``check`` (plausibility against the last accepted frame of its ID,
    if given), rolling counter (a step of 1..``max_counter_step``). Only an accepted frame
    moves the counter and becomes the reference of the next plausibility check.
    """

    def __init__(
        self,
        frames: tuple[str, ...],
        *,
        max_counter_step: int = MAX_COUNTER_STEP,
        check: Check | None = None,
    ) -> None:
        db = load_database()
        self._messages = {
            db.get_message_by_name(f).frame_id: db.get_message_by_name(f) for f in frames
        }
        self._cycle_s = {m.frame_id: (m.cycle_time or 0) / 1000.0 for m in self._messages.values()}
        self._max_step = max_counter_step
        self._check = check
        self._last_counter: dict[int, int] = {}
        self._last_good: dict[int, Decoded] = {}
        self._chain: dict[int, tuple[int, int]] = {}
        """Per ID: (counter, length) of the run of stale frames whose counters continue."""
        self.stats: dict[str, FrameStats] = {m.name: FrameStats() for m in self._messages.values()}
        self.ignored: dict[str, int] = {kind.value: 0 for kind in Ignored}
        """Frames ignored by kind (``Ignored``): other traffic on the bus, not an error."""
        self.last_reject: tuple[str, Reject] | None = None

    @property
    def unknown(self) -> int:
        """Standard frames with an ID not in ``frames``."""
        return self.ignored[Ignored.UNKNOWN_ID.value]

    def ignored_total(self) -> int:
        return sum(self.ignored.values())

    def ignored_kind(self, msg: can.Message) -> Ignored | None:
        """Why ``msg`` is not one of this decoder's frames, or None if it is (by its ID)."""
        if msg.is_error_frame:
            return Ignored.ERROR_FRAME
        if msg.is_remote_frame:
            return Ignored.REMOTE_FRAME
        if msg.is_extended_id:
            return Ignored.EXTENDED_ID
        if msg.arbitration_id not in self._messages:
            return Ignored.UNKNOWN_ID
        return None

    def reset_counters(self) -> None:
        """Forget the last counters (the peer restarted): the next frame of each ID is accepted."""
        self._last_counter.clear()
        self._chain.clear()

    def rejected_total(self) -> int:
        """All frames of known IDs rejected so far."""
        return sum(sum(s.rejected.values()) for s in self.stats.values())

    def rejected_by_reason(self) -> dict[str, int]:
        """Rejected frames of all IDs by reason (``Reject`` values)."""
        out: dict[str, int] = {}
        for stats in list(self.stats.values()):
            for why, n in list(stats.rejected.items()):
                out[why] = out.get(why, 0) + n
        return out

    def _reject(self, message: Message, why: Reject) -> None:
        stats = self.stats[message.name]
        stats.rejected[why.value] = stats.rejected.get(why.value, 0) + 1
        self.last_reject = (message.name, why)

    def decode(self, msg: can.Message, time_s: float) -> Decoded | None:
        """The decoded frame, or ``None`` if it is not ours (``ignored``) or was rejected
        (``stats``); either way counted."""
        kind = self.ignored_kind(msg)
        if kind is not None:
            self.ignored[kind.value] += 1
            return None
        message = self._messages[msg.arbitration_id]
        data = bytes(msg.data)
        if msg.dlc != FRAME_LENGTH or len(data) != FRAME_LENGTH:
            self._reject(message, Reject.DLC)
            return None
        # One decode: counter and checksum are unscaled integers (factor 1, offset 0) in the DBC.
        signals = cast(dict[str, Any], message.decode(data, decode_choices=False))
        if int(signals[_checksum_signal(message)]) != frame_checksum(message.frame_id, data):
            self._reject(message, Reject.CHECKSUM)
            return None
        fid = message.frame_id
        counter = int(signals[_counter_signal(message)])
        last = self._last_counter.get(fid)
        step = 1 if last is None else (counter - last) % COUNTER_MODULO
        in_order = 1 <= step <= self._max_step
        if self._check is not None and not self._plausible(message, signals, time_s, step):
            return None
        stats = self.stats[message.name]
        if not in_order:
            self._stale(message, counter)
            return None
        stats.missed += step - 1
        self._last_counter[fid] = counter
        self._chain.pop(fid, None)
        stats.accepted += 1
        if stats.last_time_s is not None:
            stats.max_gap_s = max(stats.max_gap_s, time_s - stats.last_time_s)
        else:
            stats.first_time_s = time_s
        stats.last_time_s = time_s
        decoded = Decoded(message.name, signals, time_s)
        self._last_good[fid] = decoded
        return decoded

    def _plausible(
        self, message: Message, signals: dict[str, Any], time_s: float, step: int
    ) -> bool:
        """Run ``check`` against the last accepted frame; count a failure (by signal)."""
        assert self._check is not None
        prev = self._last_good.get(message.frame_id)
        # At least the frames' nominal spacing: a transport that delivers two frames together
        # does not make the bench's measurements closer in time.
        cycles = step if 1 <= step <= self._max_step else 1
        elapsed = 0.0 if prev is None else time_s - prev.time_s
        elapsed = max(elapsed, cycles * self._cycle_s[message.frame_id])
        verdict = self._check(
            message.name, signals, None if prev is None else prev.signals, elapsed
        )
        if verdict is None:
            return True
        why, signal = verdict
        stats = self.stats[message.name]
        stats.implausible[signal] = stats.implausible.get(signal, 0) + 1
        self._reject(message, why)
        return False

    def _stale(self, message: Message, counter: int) -> None:
        """A repeated or old counter: rejected; a run of them that continue each other is a
        restarted sender, followed from the next frame on."""
        fid = message.frame_id
        self._reject(message, Reject.COUNTER)
        chain = self._chain.get(fid)
        length = chain[1] + 1 if chain and counter == (chain[0] + 1) % COUNTER_MODULO else 1
        if length >= RESYNC_AFTER_STALE:
            self._last_counter[fid] = counter
            self._chain.pop(fid, None)
        else:
            self._chain[fid] = (counter, length)
