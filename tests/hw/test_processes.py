"""Bench emulator and bench client in separate processes through the bench bridge.

The test starts the bench bridge (python-can-remote's protocol on a private Unix socket,
``hw.unix_bridge``) and the software bench as its own process on it; the bench client runs in
the test process. These tests run on the wall clock, so every bound is generous: they check
behaviour, not speed (benchmarks/ does that).
"""

import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import can
import pytest

from host.realtime import BENCH_PRIORITY
from hw.bus import BusSpec, open_bus, read_log
from hw.client import BenchDrivetrain, ClientConfig
from hw.decoder import FrameDecoder
from hw.launch import (
    EmbeddedBench,
    _child_env,
    bench_drivetrain,
    bridge_server,
    embedded_bench,
    stop_process,
)
from hw.protocol import CMD, STATUS_ELEC, STATUS_FRAMES, STATUS_MECH, FrameEncoder
from hw.scaling import VehicleMotorRating, derive_scaling
from sim.coupling import DrivetrainCommand
from sim.errors import BenchError

pytestmark = pytest.mark.slow

SCALING = derive_scaling(VehicleMotorRating())
# Generous timing for a loaded 2-core machine: the protocol still runs at 10 ms.
WATCHDOG_MS = 250.0
CLIENT = ClientConfig(status_timeout_s=2.0, stale_command_s=0.25, connect_timeout_s=10.0)
MASS_KG, RADIUS_M = 1600.0, 0.3


@pytest.fixture(scope="module")
def bench() -> Iterator[EmbeddedBench]:
    with embedded_bench(timeout_ms=WATCHDOG_MS, seed=5) as b:
        yield b


def drive(client: BenchDrivetrain, wheel_torque: float, exchanges: int, v0: float = 0.0) -> float:
    """A minimal vehicle closed around the bench; returns the final speed [m/s]."""
    v = v0
    for _ in range(exchanges):
        road = (0.01 * MASS_KG * 9.81 + 0.5 * 1.2 * 0.35 * 2.8 * v * v) * RADIUS_M
        state = client.exchange(
            DrivetrainCommand(
                wheel_torque_nm=wheel_torque,
                wheel_speed_radps=v / RADIUS_M,
                road_load_nm=road,
                interval_s=0.01,
            )
        )
        v = max(0.0, v + (state.wheel_torque_nm - road) / RADIUS_M / MASS_KG * 0.01)
    return v


def test_closed_loop_exchange_over_python_can_remote(bench: EmbeddedBench, tmp_path: Path) -> None:
    log = tmp_path / "can.blf"
    client = BenchDrivetrain.open(bench.spec, SCALING, CLIENT, log_path=log)
    try:
        v = drive(client, 300.0, 150)
        state = client.exchange(
            DrivetrainCommand(300.0, v / RADIUS_M, 50.0, 0.01)
        )  # one more for the checks below
        signals = client.latest_signals()
        health = client.health()
    finally:
        client.close()
    assert v > 0.5  # 300 N·m on 1600 kg for 1.5 s: about 0.9 m/s
    assert state.wheel_torque_nm == pytest.approx(300.0, rel=0.03)
    assert state.electrical_power_w > 0
    # The load motor keeps the shaft at the scaled wheel speed.
    target_rpm = SCALING.bench_speed_radps(v / RADIUS_M) * 60 / (2 * math.pi)
    assert signals["bench_shaft_speed_rpm"] == pytest.approx(target_rpm, rel=0.2, abs=5.0)
    assert health["faults_seen"] == []
    assert health["errors"] == []
    assert health["bench_state"] == "running"
    assert health["command"]["sent"] > 100
    assert 20 < health["status"][STATUS_MECH]["rate_hz"] < 200
    assert health["rejected_frames"] == 0
    assert health["scaling"]["torque_factor"] == SCALING.torque_factor
    frames = read_log(log)
    ids = {f.arbitration_id for f in frames}
    assert {0x100, 0x200, 0x201} <= ids


def test_client_commands_zero_torque_when_the_exchange_stops(bench: EmbeddedBench) -> None:
    with BenchDrivetrain.open(bench.spec, SCALING, CLIENT) as client:
        drive(client, 200.0, 30)
        assert client.latest_signals()["bench_drive_torque_nm"] > 1.0
        time.sleep(1.0)  # Module II stops exchanging (or the site link is lost)
        signals = client.latest_signals()
        health = client.health()
        assert abs(signals["bench_drive_torque_nm"]) < 0.1
        assert health["safe_stops"].get("stale_command", 0) >= 1
        assert health["bench_state"] == "standby"  # disabled by the client, not tripped
        drive(client, 200.0, 30)  # exchanging again re-enables
        assert client.health()["bench_state"] == "running"


def test_bench_watchdog_trips_when_the_host_goes_silent(bench: EmbeddedBench) -> None:
    host = open_bus(bench.spec)
    listener = open_bus(bench.spec)
    try:
        enc = FrameEncoder()
        for _ in range(30):
            host.send(
                enc.encode(CMD, {"CmdEnable": 1, "CmdDriveTorque": 1.0, "CmdLoadTorque": 1.0})
            )
            time.sleep(0.01)
        silent_since = time.monotonic()
        dec = FrameDecoder(STATUS_FRAMES)
        tripped_after = None
        torque = None
        while time.monotonic() - silent_since < 5.0:
            msg = listener.recv(timeout=0.1)
            decoded = dec.decode(msg, time.monotonic()) if msg else None
            if decoded and decoded.frame == STATUS_ELEC and decoded.signals["FaultWatchdog"]:
                tripped_after = tripped_after or time.monotonic() - silent_since
            if tripped_after and decoded and decoded.frame == STATUS_MECH:
                torque = decoded.signals["DriveTorque"]
                if time.monotonic() - silent_since > tripped_after + 0.1:
                    break
        assert tripped_after is not None
        assert tripped_after > WATCHDOG_MS / 1000 * 0.5
        assert torque is not None and abs(torque) < 0.1
    finally:
        host.shutdown()
        listener.shutdown()
    # A new client clears the latched watchdog fault with a reset.
    with BenchDrivetrain.open(bench.spec, SCALING, CLIENT) as client:
        drive(client, 100.0, 10)
        assert client.health()["faults_now"] == []


def test_bench_faults_reach_the_operator_in_plain_words(bench: EmbeddedBench) -> None:
    with BenchDrivetrain.open(bench.spec, SCALING, CLIENT) as client:
        drive(client, 100.0, 10)
        client.estop()
        with pytest.raises(BenchError, match="emergency stop"):
            for _ in range(200):
                drive(client, 100.0, 1)
        assert "estop" in client.health()["faults_seen"]
        client.reset()  # the operator clears it
        drive(client, 100.0, 10)
        assert client.health()["bench_state"] == "running"


def test_cli_emulator_stops_on_sigterm_and_the_client_reports_the_lost_bench() -> None:
    with bridge_server() as server:
        spec = server.spec()
        cmd = [sys.executable, "-m", "console.cli", "bench-emulator", "--interface", "unix",
               "--channel", spec.channel, "--timeout-ms", "100", "--seed", "1"]  # fmt: skip
        proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=_child_env()
        )
        try:
            assert proc.stdout is not None
            assert "bench-emulator ready" in proc.stdout.readline().decode()
            client = BenchDrivetrain.open(spec, SCALING, ClientConfig(status_timeout_s=0.5))
            try:
                drive(client, 100.0, 20)
                proc.send_signal(signal.SIGTERM)
                assert proc.wait(timeout=10) == 0
                assert "bench-emulator stopped" in proc.stdout.read().decode()
                with pytest.raises(BenchError, match="lost"):
                    drive(client, 100.0, 100)
            finally:
                client.close()
        finally:
            stop_process(proc)
            if proc.stdout:
                proc.stdout.close()


def test_unreachable_bench_is_a_one_line_bench_error() -> None:
    with bridge_server() as server:  # a bridge with no bench behind it
        with pytest.raises(BenchError, match="does not answer"):
            BenchDrivetrain.open(
                server.spec(),
                SCALING,
                ClientConfig(connect_timeout_s=0.5),
            )


def test_open_bus_names_interface_and_channel() -> None:
    with pytest.raises(BenchError, match=r"'remote' channel 'ws://127\.0\.0\.1:9/'"):
        open_bus(BusSpec(interface="remote", channel="ws://127.0.0.1:9/"))
    with pytest.raises(BenchError, match="unknown interface"):
        open_bus(BusSpec(interface="nosuch", channel="x"))
    assert can.VALID_INTERFACES  # python-can lists its interfaces


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_embedded_default_starts_and_stops_both_processes() -> None:
    with bench_drivetrain(SCALING, config=CLIENT, timeout_ms=WATCHDOG_MS) as client:
        drive(client, 150.0, 20)
        # The bridge's socket in a private folder (tests/hw/test_local_edge.py attacks it).
        assert client.spec.interface == "unix"
        assert client.spec.channel.endswith("/can.sock")
        health = client.health()
    assert health["faults_seen"] == []
    # The launcher reaped both children (no zombies, no orphans).
    with embedded_bench(timeout_ms=WATCHDOG_MS) as bench:
        pids = (bench.server_pid, bench.emulator_pid)
        assert all(_alive(p) for p in pids)
        # Real time: both bench processes keep their period on a busy machine (host.realtime).
        if _may_be_realtime():
            assert [os.sched_getscheduler(p) for p in pids] == [os.SCHED_FIFO] * 2
            assert {os.sched_getparam(p).sched_priority for p in pids} == {BENCH_PRIORITY}
    assert not any(_alive(p) for p in pids)
    with embedded_bench(timeout_ms=WATCHDOG_MS, lockstep=True) as bench:
        # Lock step computes flat out: never a real-time class that could own a core.
        pids = (bench.server_pid, bench.emulator_pid)
        assert [os.sched_getscheduler(p) for p in pids] == [os.SCHED_OTHER] * 2


def _may_be_realtime() -> bool:
    return (
        subprocess.run(
            [sys.executable, "-c", "from host.realtime import claim; assert claim().realtime"],
            capture_output=True,
            check=False,
        ).returncode
        == 0
    )


def test_bench_session_for_a_module_ii_node() -> None:
    from hw.session import BenchSession
    from sim.presets import load_preset

    session = BenchSession.open(load_preset("paper"), config=CLIENT, timeout_ms=WATCHDOG_MS)
    try:
        drive(session.drivetrain, 150.0, 20)
        assert "bench_shaft_speed_rpm" in session.signals()
        health = session.health()
        assert health["embedded"] is True
        assert health["scaling"]["vehicle_motor"]["peak_torque_nm"] == 100.0
    finally:
        session.close()
    session.close()  # idempotent
