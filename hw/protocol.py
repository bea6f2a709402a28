"""The MiniHiL CAN protocol: frames from ``minihil.dbc``, rolling counter and checksum.

Every byte on the bus is encoded and decoded as cantools does from the ``.dbc`` shipped in
this package: through the layout ``hw.frame_codec`` reads from cantools' parse of it once
(cantools' own ``encode``/``decode`` stay selectable, ``USE_CANTOOLS``, and a test holds the
two to the same bytes and values); this module adds what a DBC cannot say: the rolling counter
(4 bits, +1 per frame of an ID), the CRC-8/SAE-J1850 checksum over the arbitration ID and
payload bytes 0..6, and the rules by which a receiver rejects a malformed frame (wrong DLC, bad
checksum, stale counter) and counts it. Both ends — the bench client and the software bench —
use the same ``FrameEncoder`` and ``hw.decoder.FrameDecoder``; the host's decoder is stricter
(``STATUS_COUNTER_STEP``) and checks each status frame's physics before it is accepted
(``hw.plausibility``).

The checksum and counter guard against faults, not against a sender who knows this file: a
CRC-8 is no secret. A random frame on a status ID passes the checksum 1 time in 256 and the
host's counter rule 2 times in 16 (1 in 2,048 for both); one forged with a valid checksum and
a random counter passes 1 time in 8, and then meets the plausibility checks.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from functools import cache
from importlib import resources
from typing import Any

import can
import cantools
from cantools.database.can import Database, Message

from hw.frame_codec import FrameLayout
from sim.errors import BenchError

USE_CANTOOLS = False
"""Encode and decode through cantools' generic ``Message.encode``/``decode`` instead of the
layout (``frame_layout``): the reference the codec test compares with, and the baseline of
``benchmarks/bench_b1_accelerated.py``. Read when an encoder or decoder is made."""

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
def frame_layout(message: Message) -> FrameLayout:
    """The packing layout of one of the database's frames, read from it once."""
    return FrameLayout.of(message, f"hw/{DBC_FILE}")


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
        self._cantools = USE_CANTOOLS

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
        if not self._cantools and checksum is None and _checksum_is_last_byte(message):
            payload = frame_layout(message).pack_saturated(
                signals, _counter_signal(message), counter, _checksum_signal(message)
            )
            payload[FRAME_LENGTH - 1] = frame_checksum(message.frame_id, bytes(payload))
            return can.Message(
                arbitration_id=message.frame_id, data=payload, is_extended_id=False, is_rx=False
            )
        values: dict[str, Any] = {}
        for name, lo, hi in _signal_ranges(message):
            value = signals.get(name, 0)
            if isinstance(value, int | float) and not isinstance(value, bool):
                value = min(max(value, lo), hi)
            values[name] = value
        values[_counter_signal(message)] = counter
        values[_checksum_signal(message)] = 0
        # Every value is within its range (saturated above): cantools' own check is redundant.
        if self._cantools:
            payload = bytearray(message.encode(values, strict=False))
        else:
            payload = frame_layout(message).pack(values)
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
