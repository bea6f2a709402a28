"""Decoding the MiniHiL's frames (hw/minihil.dbc) with their checks: the DLC, the CRC-8, the
rolling counter and, for the bench's status, physical plausibility; every frame not taken is
counted by why.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, cast

import can
from cantools.database.can import Message

from hw import protocol
from hw.protocol import (
    COUNTER_MODULO,
    FAULT_SIGNALS,
    FRAME_LENGTH,
    MAX_COUNTER_STEP,
    RESYNC_AFTER_STALE,
    Fault,
    _checksum_signal,
    _counter_signal,
    frame_checksum,
    frame_layout,
    load_database,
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
        self._unpack = {
            fid: _cantools_unpack(m) if protocol.USE_CANTOOLS else frame_layout(m).unpack
            for fid, m in self._messages.items()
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
        signals = self._unpack[msg.arbitration_id](data)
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


def _cantools_unpack(message: Message) -> Callable[[bytes], dict[str, Any]]:
    """cantools' generic decode of ``message`` (the reference of ``hw.frame_codec``)."""

    def unpack(data: bytes) -> dict[str, Any]:
        return cast(dict[str, Any], message.decode(data, decode_choices=False))

    return unpack


Check = Callable[
    [str, Mapping[str, Any], Mapping[str, Any] | None, float], tuple[Reject, str] | None
]
"""A receiver's plausibility check: (frame, signals, last accepted signals of that frame or
None, time since it [s]) -> (why, signal) if the frame is implausible, else None."""


def reported_faults(elec: Decoded) -> Fault:
    """The fault bits a decoded ``BENCH_STATUS_ELEC`` frame reports."""
    bits = Fault.NONE
    for bit, signal in FAULT_SIGNALS.items():
        if elec.signals.get(signal):
            bits |= bit
    return bits
