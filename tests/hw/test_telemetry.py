"""The bench client's telemetry (``hw.telemetry``) fed by hand: no bus, no threads, no clock."""

import pytest

from hw.decoder import Decoded, FrameDecoder
from hw.protocol import (
    CMD,
    STATUS_ELEC,
    STATUS_FRAMES,
    STATUS_MECH,
    Fault,
    FrameEncoder,
    cycle_time_s,
)
from hw.telemetry import BenchTelemetry, PeriodLog, event_rate_hz


def test_a_period_log_gives_the_rate_and_the_period_percentiles() -> None:
    log = PeriodLog()
    assert log.summary(0.01) == {
        "nominal_hz": 100.0,
        "rate_hz": 0.0,
        "period_p50_s": None,
        "period_p99_s": None,
    }
    for time_s in (1.0, 1.01, 1.02, 1.04):
        log.tick(time_s)
    summary = log.summary(0.01)
    assert summary["rate_hz"] == pytest.approx(3 / 0.04)
    assert summary["period_p50_s"] == pytest.approx(0.01)
    assert summary["period_p99_s"] == pytest.approx(0.01 + 0.01 * 0.98)
    copy = log.copy()
    log.tick(2.0)
    assert copy.count == 4 and len(copy.periods) == 3  # a snapshot, not a view


def test_the_event_rate_needs_two_events_in_a_positive_span() -> None:
    assert event_rate_hz(1, 0.0, 1.0) == 0.0
    assert event_rate_hz(2, 1.0, 1.0) == 0.0
    assert event_rate_hz(2, None, 1.0) == 0.0
    assert event_rate_hz(11, 0.0, 0.1) == pytest.approx(100.0)


def elec_frame(signals: dict[str, int]) -> Decoded:
    return Decoded(STATUS_ELEC, signals, 0.0)


def test_health_reports_counters_faults_and_the_decoders_counts() -> None:
    decoder = FrameDecoder(STATUS_FRAMES)
    telemetry = BenchTelemetry(decoder, cycle_time_s(CMD))
    telemetry.start(100.0)
    for i in range(5):
        telemetry.command_sent()
        telemetry.command_cycle(100.0 + 0.01 * i)
    telemetry.cycles_late(2)
    telemetry.setpoint_limited()
    telemetry.error_frame()
    telemetry.safe_stop("stale_command")
    telemetry.safe_stop("stale_command")
    telemetry.faults_reported(Fault.NONE, 100.5)
    telemetry.faults_reported(Fault.WATCHDOG, 101.25)
    telemetry.faults_reported(Fault.WATCHDOG, 101.26)  # the same bit again: not a new event
    telemetry.faults_reported(Fault.ESTOP, 102.0)
    frame = FrameEncoder().encode(STATUS_MECH, {"BenchState": 1, "ShaftSpeed": 10.0})
    mech = decoder.decode(frame, 101.0)
    assert mech is not None
    telemetry.status_received(STATUS_MECH, 101.0)

    health = telemetry.health(
        now_s=103.0,
        bus={"interface": "virtual"},
        latest={STATUS_MECH: mech, STATUS_ELEC: elec_frame({"FaultEStop": 1})},
        errors=[],
        scaling={"torque_factor": 1.0},
    )
    assert health["elapsed_s"] == pytest.approx(3.0)
    command = health["command"]
    assert (command["sent"], command["late_cycles"], command["limited"]) == (5, 2, 1)
    assert command["nominal_hz"] == pytest.approx(100.0)
    assert command["rate_hz"] == pytest.approx(100.0)
    assert health["status"][STATUS_MECH]["accepted"] == 1
    assert health["status"][STATUS_MECH]["nominal_hz"] == pytest.approx(100.0)
    assert health["error_frames"] == 1
    assert health["missed_frames"] == 0 and health["rejected_frames"] == 0
    assert health["bench_state"] == "running"
    assert health["faults_now"] == ["estop"]
    assert health["faults_seen"] == ["watchdog", "estop"]
    assert health["fault_events"] == [
        {"time_s": 1.25, "faults": ["watchdog"]},
        {"time_s": 2.0, "faults": ["estop"]},
    ]
    assert health["safe_stops"] == {"stale_command": 2}
    assert list(health) == [
        "bus", "elapsed_s", "command", "status", "missed_frames", "rejected_frames",
        "error_frames", "bench_state", "faults_now", "faults_seen", "fault_text",
        "fault_events", "safe_stops", "errors", "scaling", "bad_frames",
    ]  # fmt: skip

    telemetry.forget_faults()
    after_reset = telemetry.health(now_s=103.0, bus={}, latest={}, errors=[], scaling={})
    assert after_reset["faults_seen"] == [] and after_reset["fault_events"] == []
    assert after_reset["bench_state"] is None and after_reset["faults_now"] == []


def test_the_longest_command_gap_counts_the_time_since_the_newest_frame() -> None:
    """Beside a watchdog trip the client tells whether it went quiet itself: the longest gap
    between its own command frames over the last 100 cycles, the time since the newest too."""
    telemetry = BenchTelemetry(FrameDecoder(STATUS_FRAMES), cycle_time_s(CMD))
    assert telemetry.command_gap_s(0.0) is None  # no sender of its own (lock step)
    for t in (0.0, 0.01, 0.02, 0.09, 0.10):
        telemetry.command_cycle(t)
    assert telemetry.command_gap_s(0.105) == pytest.approx(0.07)
    assert telemetry.command_gap_s(0.30) == pytest.approx(0.20)  # silent since 0.10
    for i in range(100):
        telemetry.command_cycle(0.31 + 0.01 * i)
    assert telemetry.command_gap_s(1.305) == pytest.approx(0.21)  # 0.10 -> 0.31, still in
    telemetry.command_cycle(1.31)
    assert telemetry.command_gap_s(1.315) == pytest.approx(0.01)  # out of the last 100
