"""The layout codec (``hw.frame_codec``) against cantools: the same bytes for the same values,
the same values for the same bytes, the same frames rejected — over a whole lock-step run,
at the edges of every signal and on random and forged frames."""

from __future__ import annotations

import itertools
import math
import random
from collections.abc import Iterator
from typing import Any

import can
import cantools
import pytest

from hw import protocol
from hw.decoder import FrameDecoder
from hw.frame_codec import FrameLayout
from hw.protocol import (
    CMD,
    STATUS_COUNTER_STEP,
    STATUS_FRAMES,
    FrameEncoder,
    frame_checksum,
    frame_layout,
    load_database,
)
from sim.errors import BenchError
from tests.hw.lockstep_run import lockstep_run

DB = load_database()
FRAMES = (CMD, *STATUS_FRAMES)


def _same(a: dict, b: dict) -> None:
    """Equal values of equal types (an int stays an int, as cantools keeps it)."""
    assert a == b
    assert {k: type(v) for k, v in a.items()} == {k: type(v) for k, v in b.items()}


def test_every_frame_of_a_lockstep_run_is_what_cantools_makes_of_it() -> None:
    """A whole lock-step run (30 s of WLTC 3b: ~3,000 commands and ~6,300 status frames):
    each frame's bytes decode to what cantools decodes, and cantools encodes those values to
    the same bytes — counter and CRC-8 included; and every frame the run encoded, cantools'
    path encodes from the same values to the same bytes."""
    encoded: list[tuple[str, dict, int, bytes]] = []
    original = FrameEncoder.encode_raw

    def encode_raw(self: FrameEncoder, frame: str, signals: dict, **kw: Any) -> can.Message:
        out = original(self, frame, signals, **kw)
        encoded.append((frame, dict(signals), kw["counter"], bytes(out.data)))
        return out

    FrameEncoder.encode_raw = encode_raw  # type: ignore[method-assign]
    try:
        run = lockstep_run(30.0)
    finally:
        FrameEncoder.encode_raw = original  # type: ignore[method-assign]
    frames = list(itertools.chain(run.commands, *run.answers))
    assert len(run.commands) > 3000 and len(frames) > 9000
    assert len(encoded) >= len(frames)
    protocol.USE_CANTOOLS = True
    try:
        reference = FrameEncoder()
    finally:
        protocol.USE_CANTOOLS = False
    for frame, values, counter, data in encoded:  # the physical values the run encoded
        assert bytes(reference.encode_raw(frame, values, counter=counter).data) == data
    for msg in frames:
        message = DB.get_message_by_frame_id(msg.arbitration_id)
        data = bytes(msg.data)
        ours = frame_layout(message).unpack(data)
        _same(ours, message.decode(data, decode_choices=False))
        assert message.encode(ours, strict=False) == data
        assert data[7] == frame_checksum(msg.arbitration_id, data)
    counters = [m.data[0] & 0x0F for m in run.commands]
    assert all((b - a) % 16 == 1 for a, b in itertools.pairwise(counters))  # +1 every frame
    cmd = frame_layout(DB.get_message_by_name(CMD))
    loads = [cmd.unpack(bytes(m.data))["CmdLoadTorque"] for m in run.commands]
    assert min(loads) < 0 < max(loads)  # signed values of either sign went through


def _edge_values(message: cantools.database.can.Message) -> Iterator[dict[str, float | int]]:
    """Each signal at its minimum and maximum, beyond them, at zero, negative, half a quantum
    off its grid either way (the rounding), and mid-range; the others at a varying value."""
    rng = random.Random(7)
    for sig in message.signals:
        lo, hi, q = float(sig.minimum), float(sig.maximum), float(sig.scale)
        for v in (lo, hi, lo - 5 * q, hi + 5 * q, 0, 0.0, -q, -0.5 * q, 0.5 * q, 1.5 * q,
                  2.5 * q, lo + 0.49 * q, hi - 0.51 * q, (lo + hi) / 2, math.inf, -math.inf,
                  True, int(hi), int(lo)):  # fmt: skip
            others = {s.name: rng.uniform(float(s.minimum), float(s.maximum))
                      for s in message.signals}  # fmt: skip
            yield {**others, sig.name: v}


@pytest.mark.parametrize("frame", FRAMES)
def test_edges_encode_to_the_same_bytes_as_cantools(
    frame: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    message = DB.get_message_by_name(frame)
    ours, reference = FrameEncoder(), None
    monkeypatch.setattr(protocol, "USE_CANTOOLS", True)
    reference = FrameEncoder()
    n = 0
    for values in _edge_values(message):
        for counter in (0, 15):
            a = ours.encode_raw(frame, values, counter=counter)
            b = reference.encode_raw(frame, values, counter=counter)
            assert bytes(a.data) == bytes(b.data), values
            n += 1
        forged = ours.encode_raw(frame, values, counter=3, checksum=0x5A)
        assert bytes(forged.data) == bytes(reference.encode_raw(frame, values, counter=3,
                                                                checksum=0x5A).data)  # fmt: skip
    assert n > 100
    with pytest.raises(ValueError):  # NaN cannot be rounded: refused as cantools refuses it
        ours.encode_raw(frame, {message.signals[1].name: math.nan}, counter=0)
    with pytest.raises(ValueError):
        reference.encode_raw(frame, {message.signals[1].name: math.nan}, counter=0)


@pytest.mark.parametrize("frame", FRAMES)
def test_random_payloads_decode_to_the_same_values(frame: str) -> None:
    message = DB.get_message_by_name(frame)
    layout = frame_layout(message)
    rng = random.Random(frame)
    payloads = [bytes(rng.getrandbits(8) for _ in range(8)) for _ in range(3000)]
    payloads += [bytes(8), b"\xff" * 8, b"\x80" * 8, b"\x7f" * 8]
    for data in payloads:
        _same(layout.unpack(data), message.decode(data, decode_choices=False))
    with pytest.raises(ValueError, match="7 bytes"):
        layout.unpack(bytes(7))


def _forged_stream(frame: str, n: int) -> list[can.Message]:
    """Frames of ``frame``'s ID as a bus with a faulty or hostile sender has them: good ones,
    bad CRCs, short and long DLCs, stale and skipped counters, valid-CRC junk, other IDs."""
    rng = random.Random(n)
    enc = FrameEncoder()
    message = DB.get_message_by_name(frame)
    out = []
    for k in range(n):
        kind = rng.randrange(7)
        values = {s.name: rng.uniform(float(s.minimum), float(s.maximum)) for s in message.signals}
        if kind == 0:
            msg = enc.encode(frame, values)
        elif kind == 1:
            msg = enc.encode_raw(frame, values, counter=k % 16, checksum=rng.randrange(256))
        elif kind == 2:
            length = rng.choice((0, 3, 7))
            msg = can.Message(
                arbitration_id=message.frame_id, data=bytes(length), is_extended_id=False
            )
        elif kind == 3:
            data = bytearray(rng.getrandbits(8) for _ in range(8))
            data[7] = frame_checksum(message.frame_id, bytes(data))
            msg = can.Message(arbitration_id=message.frame_id, data=data, is_extended_id=False)
        elif kind == 4:
            msg = enc.encode_raw(frame, values, counter=rng.randrange(16))
        elif kind == 5:
            msg = can.Message(arbitration_id=0x7FF, data=bytes(8), is_extended_id=False)
        else:
            msg = enc.encode_raw(frame, values, counter=k % 16)
            msg.is_extended_id = True
        out.append(msg)
    return out


@pytest.mark.parametrize("frame", FRAMES)
def test_forged_frames_are_rejected_the_same_way(
    frame: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    step = STATUS_COUNTER_STEP if frame != CMD else protocol.MAX_COUNTER_STEP
    ours = FrameDecoder((frame,), max_counter_step=step)
    monkeypatch.setattr(protocol, "USE_CANTOOLS", True)
    reference = FrameDecoder((frame,), max_counter_step=step)
    stream = _forged_stream(frame, 2000)
    accepted = 0
    for k, msg in enumerate(stream):
        a, b = ours.decode(msg, k * 0.01), reference.decode(msg, k * 0.01)
        assert (a is None) == (b is None)
        if a is not None and b is not None:
            _same(a.signals, b.signals)
            accepted += 1
        assert ours.last_reject == reference.last_reject
    assert {n: s.as_dict() for n, s in ours.stats.items()} == {
        n: s.as_dict() for n, s in reference.stats.items()
    }
    assert ours.ignored == reference.ignored
    assert accepted > 100 and ours.rejected_total() > 500  # both kinds were exercised


BIG_ENDIAN = """VERSION ""
BU_: A
BO_ 1 F: 8 A
 SG_ S : 7|16@0+ (1,0) [0|65535] "" A
"""
FLOAT = """VERSION ""
BU_: A
BO_ 1 F: 8 A
 SG_ S : 0|32@1- (1,0) [0|1] "" A
SIG_VALTYPE_ 1 S : 1;
"""


@pytest.mark.parametrize("text", [BIG_ENDIAN, FLOAT])
def test_a_layout_it_cannot_pack_is_refused_when_built(text: str) -> None:
    db = cantools.database.load_string(text, database_format="dbc")
    with pytest.raises(BenchError, match=r"^x\.dbc: signal F\.S: only little-endian integer"):
        FrameLayout.of(db.get_message_by_name("F"), "x.dbc")
