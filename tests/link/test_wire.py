"""The wire protocol: round trips, and strict decoding of anything else (DecodeError only)."""

import random
import struct

import numpy as np
import pytest

from link.protocol import wire as w

RID = "20261213-081500-A2-3f9c"


def _samples() -> list[bytes]:
    recs = [w.CouplingRecord(k, k, k * 10_000_000, 1.5 * k, -2.0) for k in range(5)]
    echo = [w.EchoRecord(3, 30_000_000, 230_000_000, w.FLAG_LATE)]
    batch = w.TableBatch(
        w.Table.SIGNALS, w.Role.II, 7, {"time_s": np.arange(3) * 0.01, "v_mps": np.ones(3)}
    )
    return [
        w.encode_coupling(w.Kind.DEMAND, RID, 1, 4, 123, recs),
        w.encode_coupling(w.Kind.FEEDBACK, RID, 2, 4, 123, recs[:1]),
        w.encode_echo(RID, 3, 0, 5, echo),
        w.encode_json(w.Kind.HELLO, RID, 4, 6, {"run_id": RID, "n": 3}),
        w.encode_start(RID, 5, 7, 1_800_000_000_000_000_000),
        w.encode_text(w.Kind.ABORT, RID, 6, 9, 8, "lost node II"),
        w.encode_table(RID, 7, 7, 9, batch),
    ]


def test_round_trip_of_every_kind() -> None:
    msgs = [w.decode(b, RID) for b in _samples()]
    assert [m.header.kind for m in msgs] == [
        w.Kind.DEMAND,
        w.Kind.FEEDBACK,
        w.Kind.ECHO,
        w.Kind.HELLO,
        w.Kind.START,
        w.Kind.ABORT,
        w.Kind.TABLE,
    ]
    assert msgs[0].body[4] == w.CouplingRecord(4, 4, 40_000_000, 6.0, -2.0)
    assert msgs[0].header.step == 4 and msgs[0].header.sent_ns == 123
    assert msgs[2].body == [w.EchoRecord(3, 30_000_000, 230_000_000, w.FLAG_LATE)]
    assert msgs[3].body == {"run_id": RID, "n": 3}
    assert msgs[4].body == 1_800_000_000_000_000_000
    assert msgs[5].body == "lost node II"
    tb = msgs[6].body
    assert tb.role == w.Role.II and tb.first_step == 7
    np.testing.assert_array_equal(tb.columns["time_s"], np.arange(3) * 0.01)


@pytest.mark.parametrize("index", range(7))
def test_every_truncation_and_extension_is_refused(index: int) -> None:
    buf = _samples()[index]
    for n in range(len(buf)):
        with pytest.raises(w.DecodeError):
            w.decode(buf[:n], RID)
    with pytest.raises(w.DecodeError, match="trailing"):
        w.decode(buf + b"\x00", RID)


def test_wrong_version_run_magic_and_kind() -> None:
    buf = bytearray(_samples()[0])
    with pytest.raises(w.DecodeError, match="run"):
        w.decode(bytes(buf), "another-run")
    bad = bytearray(buf)
    bad[2] = w.PROTOCOL_VERSION + 1
    with pytest.raises(w.DecodeError, match="version"):
        w.decode(bytes(bad))
    bad = bytearray(buf)
    bad[0:2] = b"ZZ"
    with pytest.raises(w.DecodeError, match="magic"):
        w.decode(bytes(bad))
    bad = bytearray(buf)
    bad[3] = 99
    with pytest.raises(w.DecodeError, match="kind"):
        w.decode(bytes(bad))


def test_json_body_must_be_an_object() -> None:
    buf = w.encode_json(w.Kind.READY, RID, 1, 1, {})
    head = buf[: -len(b"{}") - 4]
    for body in (b"[1]", b"\xff\xfe", b"{bad"):
        with pytest.raises(w.DecodeError):
            w.decode(head + struct.pack("<I", len(body)) + body)


def test_random_garbage_and_bit_flips_raise_only_decode_error() -> None:
    rng = random.Random(7)
    samples = _samples()
    for _ in range(5000):
        if rng.random() < 0.5:
            buf = bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 80)))
        else:
            b = bytearray(rng.choice(samples))
            for _ in range(rng.randrange(1, 4)):
                b[rng.randrange(len(b))] = rng.getrandbits(8)
            buf = bytes(b)
        try:
            w.decode(buf, RID)
        except w.DecodeError:
            pass


def test_a_block_of_records_encodes_byte_for_byte_as_the_records() -> None:

    recs = [w.CouplingRecord(s, s, s * 10_000_000, 0.5 * s, -1.25 * s) for s in range(1, 300)]
    block = np.zeros(len(recs), dtype=w.COUPLING_DTYPE)
    for j, r in enumerate(recs):
        block[j] = (r.seq, r.step, r.sent_ns, r.a, r.b)
    one = w.encode_coupling(w.Kind.DEMAND, "run-1", 7, 299, 123, recs)
    assert w.encode_coupling_block(w.Kind.DEMAND, "run-1", 7, 299, 123, block) == one
    assert w.decode(one, "run-1").body == recs
    with pytest.raises(ValueError, match="COUPLING_DTYPE"):
        w.encode_coupling_block(w.Kind.DEMAND, "run-1", 7, 0, 0, np.zeros(3))
