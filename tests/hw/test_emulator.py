"""The software bench on python-can's ``virtual`` bus, in one process, on an injected clock.

Two Bus objects share a channel: the test is the host on one, the emulator serves the other.
Time is the test's: every millisecond the bench bus is drained and the emulator advanced to
that instant, so the results do not depend on how fast this machine is.
"""

from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from uuid import uuid4

import can
import pytest

from hw.bench_physics import DEFAULT_BENCH, RPM_PER_RADPS
from hw.bus import TrafficLog, read_log
from hw.decoder import Decoded, FrameDecoder
from hw.emulator import BenchEmulator, EmulatorConfig
from hw.protocol import (
    CMD,
    STATUS_ELEC,
    STATUS_FRAMES,
    STATUS_MECH,
    BenchState,
    Fault,
    FrameEncoder,
)

TICK = 0.001
RIG_CONFIG = EmulatorConfig(seed=3)


class Rig:
    """Host and bench on one virtual channel; ``run`` steps the injected time."""

    def __init__(self, log: TrafficLog | None = None, config: EmulatorConfig = RIG_CONFIG) -> None:
        channel = f"hw-test-{uuid4()}"
        self.host = can.Bus(interface="virtual", channel=channel)
        self.bench_bus = can.Bus(interface="virtual", channel=channel)
        self.emulator = BenchEmulator(config)
        self.encoder = FrameEncoder()
        self.decoder = FrameDecoder(STATUS_FRAMES)
        self.log = log
        self.now = 0.0
        self._k = 0
        self.mech: list[Decoded] = []
        self.elec: list[Decoded] = []

    def close(self) -> None:
        self.host.shutdown()
        self.bench_bus.shutdown()

    def send(self, msg: can.Message) -> None:
        self.host.send(msg)
        if self.log:
            self.log.log(msg)

    def command(self, **signals: float) -> None:
        self.send(self.encoder.encode(CMD, signals))

    def run(self, seconds: float, command: dict[str, float] | None = None) -> None:
        """Advance ``seconds``; send ``command`` every 10 ms if given (else send nothing)."""
        end = self._k + round(seconds / TICK)
        while self._k < end:
            if command is not None and self._k % 10 == 0:
                self.command(**command)
            self._k += 1
            self.now = self._k * TICK
            out: list[can.Message] = []
            while (msg := self.bench_bus.recv(timeout=0)) is not None:
                out += self.emulator.receive(msg, self.now)
            out += self.emulator.advance(self.now)
            for frame in out:
                frame.timestamp = self.now
                self.bench_bus.send(frame)
            while (msg := self.host.recv(timeout=0)) is not None:
                if self.log:
                    self.log.log(msg)
                decoded = self.decoder.decode(msg, self.now)
                if decoded is None:
                    continue
                if decoded.frame == STATUS_MECH:
                    self.mech.append(decoded)
                elif decoded.frame == STATUS_ELEC:
                    self.elec.append(decoded)

    def state(self) -> BenchState:
        return BenchState(int(self.mech[-1].signals["BenchState"]))

    def fault_bit(self, name: str) -> int:
        return int(self.elec[-1].signals[name])


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig()
    yield r
    r.close()


ENABLE = {"CmdEnable": 1.0}


def test_torque_step_gives_the_shaft_acceleration_the_inertia_predicts(rig: Rig) -> None:
    rig.run(0.1, ENABLE)
    assert rig.state() is BenchState.RUNNING
    step = {"CmdEnable": 1.0, "CmdDriveTorque": 1.5, "CmdLoadTorque": 0.5}
    rig.run(0.5, step)
    # Fit the measured speed (noisy, quantised) over the last 0.4 s: the slope is ω̇.
    samples = [(d.time_s, d.signals["ShaftSpeed"] / RPM_PER_RADPS) for d in rig.mech]
    window = [(t, w) for t, w in samples if t >= 0.2]
    n = len(window)
    mt = sum(t for t, _ in window) / n
    mw = sum(w for _, w in window) / n
    slope = sum((t - mt) * (w - mw) for t, w in window) / sum((t - mt) ** 2 for t, _ in window)
    p = DEFAULT_BENCH
    predicted = (1.5 - 0.5 - p.coulomb_friction_nm - p.viscous_friction_nms * mw) / p.inertia_kgm2
    assert slope == pytest.approx(predicted, rel=0.01)
    torques = [d.signals["DriveTorque"] for d in rig.mech[-10:]]
    assert sum(torques) / len(torques) == pytest.approx(1.5, abs=0.01)


def test_watchdog_zeroes_torque_when_commands_stop(rig: Rig) -> None:
    rig.run(0.2, {"CmdEnable": 1.0, "CmdDriveTorque": 2.0, "CmdLoadTorque": 2.0})
    last_command = 0.19  # commands go out on every 10th tick, the last at 190 ms
    assert rig.state() is BenchState.RUNNING
    rig.run(0.2)  # silence
    trips = rig.emulator.fault_log
    assert [bits for _, bits in trips] == [Fault.WATCHDOG]
    trip_time = trips[0][0]
    assert 0.050 < trip_time - last_command <= 0.052  # timeout 50 ms, 1 ms physics step
    assert rig.state() is BenchState.FAULT
    assert rig.fault_bit("FaultWatchdog") == 1
    # Zero torque within a few torque-loop time constants of the trip.
    after = [d for d in rig.mech if d.time_s >= trip_time + 0.01]
    assert after
    assert all(abs(d.signals["DriveTorque"]) < 0.05 for d in after)
    assert all(abs(d.signals["LoadTorque"]) < 0.05 for d in after)
    # Commands again do not restart it: only a reset does.
    rig.run(0.1, ENABLE)
    assert rig.state() is BenchState.FAULT


def test_estop_latches_until_an_explicit_reset(rig: Rig) -> None:
    rig.run(0.1, {"CmdEnable": 1.0, "CmdDriveTorque": 1.0})
    rig.run(0.05, {"CmdEnable": 1.0, "CmdEStop": 1.0})
    assert rig.state() is BenchState.FAULT
    assert rig.fault_bit("FaultEStop") == 1
    assert rig.emulator.inputs.enabled is False
    rig.run(0.05, {"CmdEnable": 1.0, "CmdDriveTorque": 1.0})
    assert rig.state() is BenchState.FAULT  # enable alone does not clear it
    rig.run(0.05, {"CmdEnable": 1.0, "CmdReset": 1.0})
    assert rig.state() is BenchState.FAULT  # reset must come with enable off
    rig.run(0.05, {"CmdReset": 1.0})
    assert rig.state() is BenchState.STANDBY
    assert rig.fault_bit("FaultEStop") == 0
    rig.run(0.05, {"CmdEnable": 1.0, "CmdDriveTorque": 1.0})
    assert rig.state() is BenchState.RUNNING


def test_setpoint_beyond_table7_trips_the_bench(rig: Rig) -> None:
    rig.run(0.05, ENABLE)
    rig.run(0.05, {"CmdEnable": 1.0, "CmdDriveTorque": 12.0})
    assert rig.state() is BenchState.FAULT
    assert rig.fault_bit("FaultSetpointLimit") == 1
    assert rig.emulator.shaft.drive_torque_nm == pytest.approx(0.0, abs=1e-3)


def test_speed_mode_follows_the_setpoint_and_refuses_one_beyond_6000(rig: Rig) -> None:
    rig.run(1.0, {"CmdEnable": 1.0, "CmdDriveMode": 1.0, "CmdDriveSpeed": 1500.0})
    assert rig.mech[-1].signals["ShaftSpeed"] == pytest.approx(1500.0, abs=5.0)
    rig.run(0.05, {"CmdEnable": 1.0, "CmdDriveMode": 1.0, "CmdDriveSpeed": 7000.0})
    assert rig.state() is BenchState.FAULT
    assert rig.fault_bit("FaultSetpointLimit") == 1


def test_overspeed_trips_the_bench() -> None:
    r = Rig()
    try:
        # Max torque with no load: the shaft passes 6000 r/min in well under a second.
        r.run(0.8, {"CmdEnable": 1.0, "CmdDriveTorque": 10.3})
        assert r.state() is BenchState.FAULT
        assert r.fault_bit("FaultOverSpeed") == 1
        peak = max(d.signals["ShaftSpeed"] for d in r.mech)
        assert peak < 6200
    finally:
        r.close()


def test_overtemperature_trips_and_resets_only_once_cooled() -> None:
    # A small heat capacity (τ_th = 1.2 K/W · 5 J/K = 6 s) so that it happens in seconds.
    params = replace(DEFAULT_BENCH, thermal_capacitance_j_per_k=5.0)
    r = Rig(config=EmulatorConfig(params=params, seed=1))
    try:
        hold = {"CmdEnable": 1.0, "CmdDriveTorque": 10.0, "CmdLoadTorque": 10.0}  # stalled
        for _ in range(100):
            r.run(0.1, hold)
            if r.emulator.state is BenchState.FAULT:
                break
        r.run(0.02, hold)
        assert r.state() is BenchState.FAULT
        assert r.fault_bit("FaultOverTemp") == 1
        assert r.emulator.shaft.drive_winding_c > params.overtemp_c - 1
        r.run(0.05, {"CmdReset": 1.0})
        assert r.state() is BenchState.FAULT  # still hot: the cause is not gone
        r.run(10.0, {})  # cool down with torque off (commands keep coming, enable off)
        r.run(0.05, {"CmdReset": 1.0})
        assert r.state() is BenchState.STANDBY
    finally:
        r.close()


def test_malformed_frames_are_rejected_and_counted(rig: Rig) -> None:
    rig.run(0.05, {"CmdEnable": 1.0, "CmdDriveTorque": 1.0})
    cmd_id = rig.encoder.encode(CMD, {}).arbitration_id  # uses one counter value
    rig.run(0.01, {"CmdEnable": 1.0, "CmdDriveTorque": 1.0})
    good = rig.encoder.encode(CMD, {"CmdEnable": 1.0, "CmdDriveTorque": 5.0})
    rig.send(can.Message(arbitration_id=cmd_id, data=good.data[:5], is_extended_id=False))
    corrupt = bytearray(good.data)
    corrupt[2] ^= 0x10
    rig.send(can.Message(arbitration_id=cmd_id, data=corrupt, is_extended_id=False))
    rig.send(good)
    rig.send(good)  # the same counter again: stale
    rig.run(0.001)
    stats = rig.emulator.decoder.stats[CMD]
    assert stats.rejected == {"wrong_dlc": 1, "bad_checksum": 1, "stale_counter": 1}
    assert rig.emulator.inputs.drive_torque_nm == 5.0  # only the good frame took effect
    assert rig.state() is BenchState.RUNNING  # a few bad frames do not trip it
    for _ in range(5):
        rig.send(can.Message(arbitration_id=cmd_id, data=good.data[:4], is_extended_id=False))
    rig.run(0.02)
    assert rig.state() is BenchState.FAULT
    assert rig.fault_bit("FaultBadFrames") == 1


def test_status_frames_keep_their_cycle_times(rig: Rig) -> None:
    rig.run(1.0, ENABLE)
    stats = rig.decoder.stats
    assert stats[STATUS_MECH].accepted == 100
    assert stats[STATUS_ELEC].accepted == 100
    assert stats["BENCH_STATUS_THERM"].accepted == 10
    assert all(s.missed == 0 for s in stats.values())


@pytest.mark.parametrize("suffix", [".blf", ".asc"])
def test_can_log_reads_back(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"traffic{suffix}"
    log = TrafficLog(path)
    r = Rig(log=log)
    try:
        r.run(0.2, {"CmdEnable": 1.0, "CmdDriveTorque": 1.0})
    finally:
        r.close()
        log.close()
    frames = read_log(path)
    assert len(frames) == log.frames == 20 + 20 + 20 + 2  # commands, mech, elec, therm
    ids = {f.arbitration_id for f in frames}
    assert ids == {0x100, 0x200, 0x201, 0x202}
    # The host logged its commands as transmitted and the bench's status as received.
    assert all(not f.is_rx for f in frames if f.arbitration_id == 0x100)
    assert all(f.is_rx for f in frames if f.arbitration_id != 0x100)
    decoder = FrameDecoder((CMD,))
    commands = [decoder.decode(f, 0.0) for f in frames if f.arbitration_id == 0x100]
    assert all(c is not None and c.signals["CmdDriveTorque"] == 1.0 for c in commands)


def _command(enc: FrameEncoder, **signals: float) -> can.Message:
    return enc.encode(CMD, {"CmdEnable": 0, **signals})


def test_lockstep_steps_one_exchange_per_command_and_answers_at_once() -> None:
    emulator = BenchEmulator(EmulatorConfig(seed=3))
    enc, dec = FrameEncoder(), FrameDecoder(STATUS_FRAMES)
    answers = []
    for k in range(10):
        frames = emulator.exchange_step(_command(enc, CmdEnable=1, CmdDriveTorque=2.0))
        answers.append([dec.decode(f, 0.0).frame for f in frames])  # type: ignore[union-attr]
        assert emulator.time_s == pytest.approx(0.01 * (k + 1))
    # mechanical last (its fault bits already sent), thermal every 100 ms
    assert answers[0] == [STATUS_ELEC, STATUS_MECH]
    assert answers[9] == [STATUS_ELEC, "BENCH_STATUS_THERM", STATUS_MECH]
    assert emulator.state is BenchState.RUNNING and emulator.shaft.speed_radps > 0
    # Frames that are not a standard-ID command change nothing and are not answered.
    valid = _command(enc, CmdEnable=1, CmdDriveTorque=9.0)
    junk = [
        can.Message(arbitration_id=valid.arbitration_id, data=valid.data, is_extended_id=True),
        can.Message(arbitration_id=0x100, is_remote_frame=True, dlc=8, is_extended_id=False),
        can.Message(arbitration_id=0x100, is_error_frame=True, data=valid.data),
        can.Message(arbitration_id=0x7FF, data=valid.data, is_extended_id=False),
    ]
    assert [emulator.exchange_step(m) for m in junk] == [[]] * 4
    assert emulator.time_s == pytest.approx(0.1)
    assert emulator.inputs.drive_torque_nm == 2.0  # the 29-bit copy of 9 N·m was not applied
    assert emulator.decoder.ignored == {
        "error_frame": 1,
        "remote_frame": 1,
        "extended_id": 1,
        "unknown_id": 1,
    }


def test_lockstep_is_the_same_bench_for_the_same_frames() -> None:
    def run(seed: int) -> list[bytes]:
        emulator, enc = BenchEmulator(EmulatorConfig(seed=seed)), FrameEncoder()
        out = []
        for k in range(300):
            torque = 5.0 if k < 150 else -3.0
            frames = emulator.exchange_step(_command(enc, CmdEnable=1, CmdDriveTorque=torque))
            out += [bytes(f.data) for f in frames]
        return out

    assert run(3) == run(3)
    assert run(3) != run(4)  # the seed is the measurement noise


def test_drained_commands_apply_only_the_newest_but_every_estop() -> None:
    emulator, enc = BenchEmulator(EmulatorConfig(seed=3)), FrameEncoder()
    burst = [_command(enc, CmdEnable=1, CmdDriveTorque=float(t)) for t in (1, 2, 3)]
    emulator.receive_many(burst, 0.001)
    assert emulator.inputs.drive_torque_nm == 3.0 and emulator.stale_commands == 2
    # 10,000 queued frames: one call, the newest command applied — never behind the host
    backlog = [_command(enc, CmdEnable=1, CmdDriveTorque=1.0 + (k % 5)) for k in range(10_000)]
    emulator.receive_many(backlog, 0.002)
    assert emulator.inputs.drive_torque_nm == 5.0 and emulator.stale_commands == 2 + 9_999
    assert emulator.decoder.rejected_total() == 0  # the counters of the dropped ones were fine
    # an e-stop in an older frame of the batch still trips the bench
    emulator.receive_many([_command(enc, CmdEStop=1), _command(enc, CmdEnable=1)], 0.003)
    assert emulator.state is BenchState.FAULT and emulator.faults & Fault.ESTOP
    assert emulator.inputs.enabled is False


def test_can_log_of_a_channel_named_with_digits(tmp_path: Path) -> None:
    """A virtual channel whose name ends in a large number (a uuid's digits) logs as one bus."""
    log = TrafficLog(tmp_path / "t.blf")
    bus = can.Bus(interface="virtual", channel="hw-test-123456789")
    try:
        msg = can.Message(
            arbitration_id=0x100, data=bytes(8), is_extended_id=False, channel="x-99999999"
        )
        log.log(msg)
    finally:
        bus.shutdown()
        log.close()
    assert log.error is None and log.frames == 1
    assert [f.arbitration_id for f in read_log(tmp_path / "t.blf")] == [0x100]
