"""Packing and unpacking the MiniHiL's frames through a layout read once from the DBC.

cantools' generic path (``Message.encode``/``decode``) checks, builds and packs through
bitstruct on every call; a lock-step run makes about 720,000 such calls. ``FrameLayout`` reads
each signal's place in the frame (start bit, length, signedness) from cantools' own parse of
``hw/minihil.dbc`` once, and keeps cantools' own conversion object of each signal for the
physical ↔ raw step: what is packed here is what cantools packs, shift for shift. Nothing of
the bit layout is written by hand; a DBC with what this codec does not do (big-endian or
floating-point signals, multiplexing) is refused when the layout is built, not mis-packed.

``tests/hw/test_frame_codec.py`` holds it to cantools frame by frame over a whole lock-step
run, at every signal's minimum and maximum, in between, for negative and rounding values, and
on random payloads.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from cantools.database.can import Message

from sim.errors import BenchError


@dataclass(frozen=True)
class SignalLayout:
    """One signal: where its raw bits are and cantools' conversion to and from them."""

    name: str
    start: int
    """Bit of the frame's little-endian 64-bit word where the signal's least bit is."""
    length: int
    signed: bool
    to_raw: Callable[[Any], int | float]
    """cantools' ``numeric_scaled_to_raw`` of the signal (rounding as cantools rounds)."""
    scale: int | float
    offset: int | float
    """``raw·scale + offset`` is cantools' ``raw_to_scaled`` without choices: both ints where
    cantools keeps an int (no scaling, or integer scaling), else floats."""
    choice_to_number: Callable[[str], int] | None
    """A choice name's raw value (signals with choices only)."""
    minimum: float
    maximum: float
    """The DBC's physical range (±inf where it has none): ``pack_saturated`` clips to it."""
    mask: int
    low: int
    """Smallest raw value the bits hold (two's complement if signed)."""
    high: int


@dataclass(frozen=True)
class FrameLayout:
    """A frame's signals in the DBC's order, as cantools' codec has them."""

    name: str
    frame_id: int
    length: int
    signals: tuple[SignalLayout, ...]

    @classmethod
    def of(cls, message: Message, where: str) -> FrameLayout:
        """The layout of ``message``; ``BenchError`` naming ``where`` for what it cannot do."""
        if message.is_multiplexed() or message.is_container:
            raise BenchError(f"{where}: frame {message.name}: multiplexed frames not supported")
        signals = []
        for sig in message.signals:
            conv = sig.conversion
            linear = _linear(conv)
            if sig.byte_order != "little_endian" or conv.is_float or linear is None:
                raise BenchError(
                    f"{where}: signal {message.name}.{sig.name}: only little-endian integer "
                    "signals are supported"
                )
            if sig.start + sig.length > 8 * message.length:
                raise BenchError(f"{where}: signal {message.name}.{sig.name}: beyond the frame")
            half = 1 << (sig.length - 1)
            signals.append(
                SignalLayout(
                    name=sig.name,
                    start=sig.start,
                    length=sig.length,
                    signed=sig.is_signed,
                    to_raw=conv.numeric_scaled_to_raw,
                    scale=linear.scale,
                    offset=linear.offset,
                    choice_to_number=conv.choice_to_number if conv.choices else None,
                    minimum=-math.inf if sig.minimum is None else sig.minimum,
                    maximum=math.inf if sig.maximum is None else sig.maximum,
                    mask=(1 << sig.length) - 1,
                    low=-half if sig.is_signed else 0,
                    high=half - 1 if sig.is_signed else 2 * half - 1,
                )
            )
        return cls(message.name, message.frame_id, message.length, tuple(signals))

    def pack(self, values: Mapping[str, Any]) -> bytearray:
        """The payload for ``values`` (every signal given), as ``Message.encode(values,
        strict=False)`` gives it; ``ValueError`` for a raw value that does not fit."""
        word = 0
        for sig in self.signals:
            value = values[sig.name]
            if isinstance(value, str):
                if sig.choice_to_number is None:
                    raise ValueError(f"{self.name}.{sig.name}: no choice {value!r}")
                raw = sig.choice_to_number(value)
            else:
                raw = int(sig.to_raw(value))  # an int already: no float signals here
            if not sig.low <= raw <= sig.high:
                raise ValueError(f"{self.name}.{sig.name}: raw {raw} does not fit")
            word |= (raw & sig.mask) << sig.start
        return bytearray(word.to_bytes(self.length, "little"))

    def pack_saturated(
        self, values: Mapping[str, Any], counter_name: str, counter: int, checksum_name: str
    ) -> bytearray:
        """``pack`` of what ``hw.protocol.FrameEncoder.encode_raw`` makes of ``values``: a
        signal not given is 0, a number (not a bool) is clipped to the DBC's range, the
        counter is ``counter`` and the checksum 0 — in one pass, the same bytes."""
        word = 0
        for sig in self.signals:
            name = sig.name
            if name == counter_name:
                value: Any = counter
            elif name == checksum_name:
                value = 0
            else:
                value = values.get(name, 0)
                if isinstance(value, int | float) and not isinstance(value, bool):
                    value = min(max(value, sig.minimum), sig.maximum)
            if isinstance(value, str):
                if sig.choice_to_number is None:
                    raise ValueError(f"{self.name}.{name}: no choice {value!r}")
                raw = sig.choice_to_number(value)
            else:
                raw = int(sig.to_raw(value))
            if not sig.low <= raw <= sig.high:
                raise ValueError(f"{self.name}.{name}: raw {raw} does not fit")
            word |= (raw & sig.mask) << sig.start
        return bytearray(word.to_bytes(self.length, "little"))

    def unpack(self, data: bytes) -> dict[str, Any]:
        """Physical values of a payload of ``length`` bytes, as ``Message.decode(data,
        decode_choices=False)`` gives them; ``ValueError`` for another length."""
        if len(data) != self.length:
            raise ValueError(f"{self.name}: {len(data)} bytes instead of {self.length}")
        word = int.from_bytes(data, "little")
        out: dict[str, Any] = {}
        for sig in self.signals:
            raw = (word >> sig.start) & sig.mask
            if sig.signed and raw >> (sig.length - 1):
                raw -= 1 << sig.length
            out[sig.name] = raw * sig.scale + sig.offset
        return out


def _linear(conv: Any) -> Any | None:
    """The conversion that scales a signal's raw value (a choice table's own, if it has one):
    identity (scale 1, offset 0 as ints), integer or float linear — all ``raw·scale + offset``."""
    inner = getattr(conv, "_conversion", conv)
    if type(inner).__name__ not in {
        "IdentityConversion",
        "LinearIntegerConversion",
        "LinearConversion",
    }:
        return None
    return inner
