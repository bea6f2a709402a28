"""The MiniHiL CAN protocol: DBC contents, checksum, counter rules, malformed-frame rejection."""

import can
import pytest

from hw.decoder import FrameDecoder
from hw.protocol import (
    CMD,
    STATUS_ELEC,
    STATUS_FRAMES,
    STATUS_MECH,
    STATUS_THERM,
    FrameEncoder,
    crc8_sae_j1850,
    cycle_time_s,
    frame_checksum,
    load_database,
)


def test_dbc_describes_command_and_status_frames_with_cycle_times() -> None:
    db = load_database()
    cmd = db.get_message_by_name(CMD)
    names = {s.name for s in cmd.signals}
    assert {"CmdDriveTorque", "CmdDriveSpeed", "CmdLoadTorque", "CmdEnable", "CmdEStop"} <= names
    assert {"CmdReset", "CmdCounter", "CmdChecksum"} <= names
    status = {s.name for f in STATUS_FRAMES for s in db.get_message_by_name(f).signals}
    for signal in (
        "ShaftSpeed", "DriveTorque", "LoadTorque", "PhaseCurrent", "DcPower",
        "DriveWindingTemp", "LoadWindingTemp", "BenchState", "FaultWatchdog", "FaultEStop",
    ):  # fmt: skip
        assert signal in status
    assert cycle_time_s(CMD) == 0.01
    assert cycle_time_s(STATUS_MECH) == 0.01
    assert cycle_time_s(STATUS_ELEC) == 0.01
    assert cycle_time_s(STATUS_THERM) == 0.1


def test_crc8_sae_j1850_check_value() -> None:
    # The catalogue check value of CRC-8/SAE-J1850 (reveng CRC catalogue): 0x4B for "123456789".
    assert crc8_sae_j1850(b"123456789") == 0x4B
    assert crc8_sae_j1850(b"") == 0x00


def test_encode_decode_round_trip_with_counter_and_checksum() -> None:
    enc = FrameEncoder()
    dec = FrameDecoder((CMD,))
    for k in range(20):  # past the counter wrap at 16
        msg = enc.encode(CMD, {"CmdEnable": 1, "CmdDriveTorque": 1.234, "CmdLoadTorque": -0.5})
        assert msg.dlc == 8
        assert msg.data[7] == frame_checksum(msg.arbitration_id, bytes(msg.data))
        out = dec.decode(msg, k * 0.01)
        assert out is not None
        assert out.signals["CmdCounter"] == k % 16
        assert out.signals["CmdDriveTorque"] == pytest.approx(1.234)
        assert out.signals["CmdLoadTorque"] == pytest.approx(-0.5)
    assert dec.stats[CMD].accepted == 20
    assert dec.stats[CMD].missed == 0
    assert dec.rejected_total() == 0


def test_out_of_range_values_saturate_to_the_signal_range() -> None:
    msg = FrameEncoder().encode(CMD, {"CmdDriveTorque": 1e6})
    out = FrameDecoder((CMD,)).decode(msg, 0.0)
    assert out is not None
    assert out.signals["CmdDriveTorque"] == pytest.approx(32.767)


def _good(enc: FrameEncoder) -> can.Message:
    return enc.encode(CMD, {"CmdEnable": 1, "CmdDriveTorque": 2.0})


def test_wrong_dlc_is_rejected_and_counted() -> None:
    enc, dec = FrameEncoder(), FrameDecoder((CMD,))
    msg = _good(enc)
    short = can.Message(arbitration_id=msg.arbitration_id, data=msg.data[:6], is_extended_id=False)
    assert dec.decode(short, 0.0) is None
    assert dec.stats[CMD].rejected == {"wrong_dlc": 1}
    assert dec.decode(_good(enc), 0.01) is not None


def test_bad_checksum_is_rejected_and_counted() -> None:
    enc, dec = FrameEncoder(), FrameDecoder((CMD,))
    msg = _good(enc)
    data = bytearray(msg.data)
    data[1] ^= 0x01  # one flipped bit in the torque setpoint
    bad = can.Message(arbitration_id=msg.arbitration_id, data=data, is_extended_id=False)
    assert dec.decode(bad, 0.0) is None
    wrong_sum = enc.encode_raw(CMD, {"CmdEnable": 1}, counter=1, checksum=0x00)
    if wrong_sum.data[7] != frame_checksum(wrong_sum.arbitration_id, bytes(wrong_sum.data)):
        assert dec.decode(wrong_sum, 0.0) is None
    assert dec.stats[CMD].rejected["bad_checksum"] >= 1
    assert dec.stats[CMD].accepted == 0


def test_repeated_or_old_counter_is_stale_and_a_gap_counts_missed_frames() -> None:
    enc, dec = FrameEncoder(), FrameDecoder((CMD,))
    assert dec.decode(enc.encode_raw(CMD, {}, counter=5), 0.00) is not None
    assert dec.decode(enc.encode_raw(CMD, {}, counter=5), 0.01) is None  # repeat
    assert dec.decode(enc.encode_raw(CMD, {}, counter=2), 0.02) is None  # from the past
    assert dec.stats[CMD].rejected == {"stale_counter": 2}
    assert dec.decode(enc.encode_raw(CMD, {}, counter=8), 0.03) is not None  # 6 and 7 lost
    assert dec.stats[CMD].missed == 2
    assert dec.decode(enc.encode_raw(CMD, {}, counter=9), 0.04) is not None


def test_decoder_resynchronises_after_the_sender_restarts() -> None:
    enc, dec = FrameEncoder(), FrameDecoder((CMD,))
    assert dec.decode(enc.encode_raw(CMD, {}, counter=3), 0.0) is not None
    results = [dec.decode(enc.encode_raw(CMD, {}, counter=c), 0.0) for c in (0, 1, 2, 3, 4)]
    # 0, 1, 2 after 3 look like frames from the past; after three of them the decoder follows
    # the restarted sender and accepts 3 and 4.
    assert [r is not None for r in results] == [False, False, False, True, True]
    assert dec.stats[CMD].rejected == {"stale_counter": 3}


def test_foreign_frames_are_ignored_not_rejected() -> None:
    dec = FrameDecoder(STATUS_FRAMES)
    msg = can.Message(arbitration_id=0x7FF, data=[0] * 8, is_extended_id=False)
    assert dec.decode(msg, 0.0) is None
    assert dec.unknown == 1
    assert dec.rejected_total() == 0


def test_extended_remote_and_error_frames_are_counted_and_never_decoded() -> None:
    enc, dec = FrameEncoder(), FrameDecoder((CMD,))
    genuine = enc.encode(CMD, {"CmdEnable": 1, "CmdDriveTorque": 2.0})
    cmd_id = genuine.arbitration_id
    forged = [
        # the command's ID and a valid payload, but as a 29-bit ID: not BENCH_CMD
        can.Message(arbitration_id=cmd_id, data=genuine.data, is_extended_id=True),
        can.Message(arbitration_id=cmd_id, is_remote_frame=True, dlc=8, is_extended_id=False),
        can.Message(arbitration_id=cmd_id, is_error_frame=True, data=genuine.data),
        can.Message(arbitration_id=0x123, data=genuine.data, is_extended_id=False),
    ]
    assert [dec.decode(m, 0.0) for m in forged] == [None] * 4
    assert dec.ignored == {
        "error_frame": 1,
        "remote_frame": 1,
        "extended_id": 1,
        "unknown_id": 1,
    }
    assert dec.rejected_total() == 0
    decoded = dec.decode(genuine, 0.0)  # the counter was not advanced by the forged copies
    assert decoded is not None and decoded.signals["CmdDriveTorque"] == pytest.approx(2.0)
