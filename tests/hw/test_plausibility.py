"""The host's status check: counter rule, plausibility bounds from the bench's physics, and
that the software bench's own frames never fail them (however hard it is driven)."""

from __future__ import annotations

import can
import numpy as np
import pytest

from hw.bench_physics import DEFAULT_BENCH
from hw.decoder import FrameDecoder
from hw.emulator import BenchEmulator, EmulatorConfig
from hw.plausibility import StatusCheck, StatusLimits
from hw.protocol import (
    CMD,
    STATUS_COUNTER_STEP,
    STATUS_ELEC,
    STATUS_FRAMES,
    STATUS_MECH,
    FrameEncoder,
)

LIMITS = StatusLimits.from_bench(DEFAULT_BENCH)


def host_decoder() -> tuple[FrameDecoder, StatusCheck]:
    check = StatusCheck(LIMITS, DEFAULT_BENCH)
    return FrameDecoder(
        STATUS_FRAMES, max_counter_step=STATUS_COUNTER_STEP, check=check.check
    ), check


def test_limits_are_the_bench_ratings_and_inertia_with_their_margins() -> None:
    # (2 × 10.3 + 0.03 + 2e-5 × 628) N·m / 4e-3 kg·m² ≈ 5,160 rad/s² ≈ 49,280 r/min/s.
    assert LIMITS.max_accel_rpm_per_s / 1.5 == pytest.approx(49_280, rel=1e-3)
    assert LIMITS.max_speed_step_rpm(0.01) == pytest.approx(1.5 * 492.8 + 8.5, rel=1e-3)
    assert LIMITS.max_speed_rpm == pytest.approx(6600)
    assert LIMITS.max_torque_nm == pytest.approx(11.33)


def test_the_software_benchs_own_frames_always_pass_even_driven_to_its_limits() -> None:
    """Full torque both ways to the over-speed trip, reset, reverse, e-stop, in real time with
    an injected clock: not one genuine frame is rejected (that would change a clean run)."""
    emulator = BenchEmulator(EmulatorConfig(seed=5))
    dec, check = host_decoder()
    enc = FrameEncoder()
    script = [
        (0.05, {"CmdReset": 1}),
        (0.3, {"CmdEnable": 1, "CmdDriveTorque": 10.3, "CmdLoadTorque": -10.3}),  # to 6000
        (0.3, {"CmdReset": 1}),
        (0.2, {}),
        (0.4, {"CmdEnable": 1, "CmdDriveTorque": -10.3, "CmdLoadTorque": 10.3}),
        (0.2, {"CmdReset": 1}),
        (0.05, {"CmdEnable": 1, "CmdDriveTorque": 10.3, "CmdLoadTorque": -10.3}),
        (0.1, {"CmdEnable": 1, "CmdEStop": 1}),
    ]
    now, speeds = 0.0, []
    for seconds, cmd in script:
        for k in range(round(seconds / 0.001)):
            now += 0.001
            frames = []
            if k % 10 == 0:
                check.command_sent(cmd.get("CmdDriveTorque", 0.0), cmd.get("CmdLoadTorque", 0.0))
                frames += emulator.receive(enc.encode(CMD, cmd), now)
            for frame in frames + emulator.advance(now):
                decoded = dec.decode(frame, now)
                if decoded is not None and decoded.frame == STATUS_MECH:
                    speeds.append(decoded.signals["ShaftSpeed"])
    assert max(speeds) > 5900 and min(speeds) < -3000  # it really went to its limits
    assert dec.rejected_total() == 0, dec.rejected_by_reason()
    assert len(emulator.fault_log) >= 2  # over-speed and e-stop tripped it


def _mech(enc: FrameEncoder, counter: int, **signals: float) -> can.Message:
    return enc.encode_raw(STATUS_MECH, {"BenchState": 1, **signals}, counter=counter)


def test_junk_values_of_the_issue_are_rejected_by_reason_and_the_last_good_value_holds() -> None:
    dec, check = host_decoder()
    check.command_sent(2.0, 0.5)
    enc = FrameEncoder()
    good = dec.decode(_mech(enc, 0, ShaftSpeed=100.0, DriveTorque=2.0, LoadTorque=0.5), 0.0)
    assert good is not None
    junk = [
        {"ShaftSpeed": 7922.0},  # beyond 6,600 r/min
        {"ShaftSpeed": -5715.0},  # inside the envelope, 5,815 r/min from the last in 10 ms
        {"ShaftSpeed": 100.0, "DriveTorque": -32.0},  # beyond 11.3 N·m
        {"ShaftSpeed": 100.0, "DriveTorque": 9.0},  # never commanded
        {"ShaftSpeed": 100.0, "BenchState": 9},  # no such state
    ]
    for k, signals in enumerate(junk):  # each with the right next counter and checksum
        msg = enc.encode_raw(STATUS_MECH, {"BenchState": 1, **signals}, counter=1)
        assert dec.decode(msg, 0.01 * (k + 1)) is None
    stats = dec.stats[STATUS_MECH]
    assert stats.rejected == {"out_of_envelope": 3, "rate_limit": 1, "not_commanded": 1}
    assert stats.implausible == {"ShaftSpeed": 2, "DriveTorque": 2, "BenchState": 1}
    # The counter did not move: the bench's next frame (counter 1) is accepted.
    nxt = dec.decode(_mech(enc, 1, ShaftSpeed=104.0, DriveTorque=2.0, LoadTorque=0.5), 0.06)
    assert nxt is not None and nxt.signals["ShaftSpeed"] == 104.0


def test_the_host_accepts_the_next_counter_or_one_missed_frame_only() -> None:
    dec, _ = host_decoder()
    enc = FrameEncoder()
    assert dec.decode(_mech(enc, 4), 0.00) is not None
    assert dec.decode(_mech(enc, 6), 0.02) is not None  # 5 missed
    assert dec.decode(_mech(enc, 9), 0.05) is None  # two missed: not the bench's stream
    assert dec.stats[STATUS_MECH].missed == 1
    assert dec.stats[STATUS_MECH].rejected == {"stale_counter": 1}
    # Of the 16 counters a random frame can carry, exactly STATUS_COUNTER_STEP pass.
    passing = 0
    for counter in range(16):
        probe, _ = host_decoder()
        probe.decode(_mech(enc, 6), 0.0)
        passing += probe.decode(_mech(enc, counter), 0.01) is not None
    assert passing == STATUS_COUNTER_STEP == 2


def test_junk_with_random_counters_never_resynchronises_the_decoder_a_restart_does() -> None:
    dec, _ = host_decoder()
    enc = FrameEncoder()
    assert dec.decode(_mech(enc, 0), 0.0) is not None
    rng = np.random.default_rng(1)
    counter = 5
    for _ in range(300):  # stale counters at random (not 1 or 2), never continuing each other
        choices = [c for c in range(3, 16) if c != (counter + 1) % 16]
        counter = int(rng.choice(choices))
        assert dec.decode(_mech(enc, counter), 0.0) is None
    assert dec.stats[STATUS_MECH].rejected == {"stale_counter": 300}
    # Whatever those did, the decoder still expects the bench's next counter...
    assert dec.decode(_mech(enc, 1), 0.01) is not None
    # ...and a restarted sender (0, 1, 2, ... after 5) is followed after three frames.
    assert dec.decode(_mech(enc, 2), 0.02) is not None and dec.decode(_mech(enc, 3), 0.03)
    assert dec.decode(_mech(enc, 5), 0.04) is not None
    results = [dec.decode(_mech(enc, c), 0.05 + 0.01 * c) for c in (0, 1, 2, 3, 4)]
    assert [r is not None for r in results] == [False, False, False, True, True]


def test_a_random_frame_that_passed_checksum_and_counter_rarely_passes_the_physics() -> None:
    """The share of random mechanical frames (uniform over the DBC's ranges) that pass the
    check, measured: the envelope and the speed rate alone let about 2 in 1,000 through; held
    to commands of 0..2 N·m, about 1 in 100,000 or fewer."""
    rng = np.random.default_rng(7)
    check = StatusCheck(LIMITS, DEFAULT_BENCH)
    check.command_sent(2.0, 1.0)
    prev = {"ShaftSpeed": 1000.0, "DriveTorque": 2.0, "LoadTorque": 1.0, "BenchState": 1}
    n = 100_000
    speed = rng.uniform(-8192, 8191.75, n)
    drive, load = rng.uniform(-32.768, 32.767, (2, n))
    state = rng.integers(0, 16, n)
    limits_only = both = 0
    for k in range(n):
        signals = {
            "ShaftSpeed": speed[k],
            "DriveTorque": drive[k],
            "LoadTorque": load[k],
            "BenchState": state[k],
        }
        if LIMITS.check(STATUS_MECH, signals, prev, 0.01) is None:
            limits_only += 1
            both += check.check(STATUS_MECH, signals, prev, 0.01) is None
    print(f"pass: limits {limits_only / n:.2e}, with the commands {both / n:.2e}")
    assert 1e-3 < limits_only / n < 4e-3  # ≈ 0.091 × 0.346² × 3/16 = 2.0e-3
    assert both / n < 5e-5


def test_the_phase_current_must_be_that_of_a_commanded_drive_torque() -> None:
    dec, check = host_decoder()
    check.command_sent(1.0, 0.0)
    enc = FrameEncoder()

    def elec(counter: int, amps: float) -> can.Message:
        return enc.encode_raw(STATUS_ELEC, {"PhaseCurrent": amps, "DcVoltage": 48}, counter=counter)

    assert dec.decode(elec(0, 2.7), 0.0) is not None  # 1 N·m / 0.37 N·m/A
    assert dec.decode(elec(1, 20.0), 0.01) is None  # 7.4 N·m: never commanded
    assert dec.stats[STATUS_ELEC].rejected == {"not_commanded": 1}
    assert dec.stats[STATUS_ELEC].implausible == {"PhaseCurrent": 1}
