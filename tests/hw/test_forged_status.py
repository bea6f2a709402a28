"""Junk on the bench's status IDs never reaches the results .

A sender on the bench's bus — a thread here, or a process of its own on the embedded bench's
bus — forges status frames with valid checksums, random payloads and other IDs. No forged value
is in a recorded row, every junk frame is counted by the reason that refused it, and above ten
of them the run is suspect; fault bits from another sender abort nothing.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest

from hw.bus import open_bus
from hw.client import BenchDrivetrain
from hw.launch import embedded_bench
from hw.protocol import STATUS_ELEC, STATUS_MECH, STATUS_THERM, FrameEncoder
from hw.telemetry import SUSPECT_BAD_FRAMES, suspect_reasons
from link.runs.finish import run_suspect
from tests.hw.can_junk import (
    CLIENT,
    SCALING,
    Junk,
    assert_within_the_bench,
    drive,
    junk_frames,
    junk_sender,
    run_client,
    virtual_bench,
)

pytestmark = pytest.mark.slow


def test_forged_and_junk_status_frames_never_reach_the_signals_and_make_it_suspect() -> None:
    """A sender on the bench's bus forges BENCH_STATUS_MECH with valid checksums (cantools,
    random counters and values), random payloads on the other status IDs and frames on other
    IDs, about as often as the bench sends. None reaches a recorded row; every one is counted
    by reason; the run is suspect."""
    junk, rng, enc = Junk(), np.random.default_rng(20), FrameEncoder()
    rows: list[dict[str, float]] = []
    with virtual_bench() as spec, BenchDrivetrain.open(spec, SCALING, CLIENT) as client:
        drive(client, 20, rows)  # positive control: the genuine stream is accepted
        assert client.health()["rejected_frames"] == 0 and not suspect_reasons(client.health())
        intruder = open_bus(spec)
        frames = junk_frames(rng, enc, junk)
        stop = threading.Event()

        def flood() -> None:  # about 1,000 frames/s, as the 880
            while not stop.is_set():
                for _ in range(4):
                    intruder.send(next(frames))
                stop.wait(0.004)

        thread = threading.Thread(target=flood, daemon=True)
        thread.start()
        try:
            for _ in range(40):  # at least 1.5 s, and until 250 forged frames went out
                drive(client, 10, rows)
                if len(rows) > 170 and junk.sent.get("forged_mech", 0) >= 250:
                    break
        finally:
            stop.set()
            thread.join(2)
            intruder.shutdown()
        drive(client, 10, rows)
        health = client.health()
    recorded = {
        (r["bench_shaft_speed_rpm"], r["bench_drive_torque_nm"], r["bench_load_torque_nm"])
        for r in rows
    }
    print(f"junk sent: {junk.sent}; bad frames: {health['bad_frames']}")
    assert junk.sent["forged_mech"] >= 250
    assert not recorded & junk.forged, "a forged frame reached the signals"
    assert_within_the_bench(rows)
    bad, status = health["bad_frames"], health["status"]
    # Each junk frame counted once, under the reason that refused it; no genuine one lost.
    assert bad["ignored"]["unknown_id"] == junk.sent["other_id"]
    assert sum(status[STATUS_MECH]["rejected"].values()) == junk.sent["forged_mech"]
    for name in (STATUS_ELEC, STATUS_THERM):
        assert sum(status[name]["rejected"].values()) == junk.sent[name]
    assert status[STATUS_MECH]["missed"] == 0
    assert set(bad["rejected_by_reason"]) >= {"bad_checksum", "out_of_envelope", "rate_limit"}
    assert health["rejected_frames"] == sum(bad["rejected_by_reason"].values())
    reasons = suspect_reasons(health)
    assert len(reasons) == 1 and f"{health['rejected_frames']} bad CAN frames" in reasons[0]
    # run.json's ``suspect`` of a run with this bench health (direct and networked runs).
    suspect = run_suspect([], None, health)
    assert suspect is not None and suspect["reasons"] == reasons
    assert suspect["bad_frames"]["rejected_by_reason"] == bad["rejected_by_reason"]


def test_the_run_is_suspect_above_ten_bad_frames_and_not_at_ten() -> None:
    """Both sides of the threshold: ten rejected status frames are counted and told, not
    suspect; the eleventh makes it suspect."""
    enc = FrameEncoder()
    with virtual_bench() as spec, BenchDrivetrain.open(spec, SCALING, CLIENT) as client:
        rows: list[dict[str, float]] = []
        drive(client, 10, rows)
        intruder = open_bus(spec)
        try:
            for k in range(SUSPECT_BAD_FRAMES + 1):
                if k == SUSPECT_BAD_FRAMES:
                    health = client.health()
                    assert health["rejected_frames"] == SUSPECT_BAD_FRAMES
                    assert suspect_reasons(health) == []
                    assert run_suspect([], None, health) is None
                msg = enc.encode_raw(STATUS_MECH, {"ShaftSpeed": 7922.0}, counter=k % 16)
                intruder.send(msg)  # a valid checksum and a value beyond the envelope
                drive(client, 1, rows)
        finally:
            intruder.shutdown()
        drive(client, 2, rows)
        health = client.health()
    assert health["bad_frames"]["rejected_by_reason"].get("out_of_envelope", 0) >= 1
    assert health["rejected_frames"] == SUSPECT_BAD_FRAMES + 1
    assert health["bad_frames"]["implausible"].get("ShaftSpeed", 0) >= 1
    assert suspect_reasons(health) != []
    assert_within_the_bench(rows)


@pytest.mark.wallclock  # the bench runs in real time (tests/wallclock.py)
def test_forged_status_frames_from_another_process_leave_only_plausible_values(
    tmp_path: Path,
) -> None:
    """The issue's finding, between processes: the embedded bench (python-can-remote server
    and emulator), a junk sender process on its bus, the real client here. Every recorded value
    is within the bench's envelope, the junk is counted and the health makes the run suspect.
    A forged frame with a valid checksum, a counter that continues and values the bench could
    have measured cannot be told from the bench's own: a rare one may reach a row (at most
    1 % of those sent; one of 670 was seen on a loaded host), never an implausible one."""
    with embedded_bench(emulator_log=tmp_path / "emulator.log", timeout_ms=500) as bench:
        clean, health = run_client(bench, 50)  # positive control: a clean bus
        assert health["rejected_frames"] == 0 and suspect_reasons(health) == []
        with junk_sender(bench, "status", tmp_path / "junk.json"):
            rows, health = run_client(bench, 300)
    junk = json.loads((tmp_path / "junk.json").read_text())
    print(f"junk sent: {junk['sent']}; bad frames: {health['bad_frames']}")
    assert junk["sent"]["forged_mech"] > 100
    recorded = {
        (r["bench_shaft_speed_rpm"], r["bench_drive_torque_nm"], r["bench_load_torque_nm"])
        for r in rows
    }
    taken = recorded & {tuple(v) for v in junk["forged"]}
    assert len(taken) <= junk["sent"]["forged_mech"] // 100, taken
    assert_within_the_bench(clean + rows)
    bad = health["bad_frames"]
    assert bad["ignored"]["unknown_id"] > 100  # the junk on other IDs, counted
    assert health["rejected_frames"] > SUSPECT_BAD_FRAMES
    assert sum(health["status"][STATUS_MECH]["rejected"].values()) > 100
    assert any("bad CAN frames" in r for r in suspect_reasons(health))


def test_fault_bits_from_another_sender_neither_abort_nor_count_as_the_benchs() -> None:
    """Electrical frames with the e-stop bit, a valid checksum and every counter: the few with
    a next counter get through the decoder (no check can tell them), but without the FAULT
    state the bench sends with its fault bits they abort nothing and are no fault seen."""
    enc = FrameEncoder()
    with virtual_bench() as spec, BenchDrivetrain.open(spec, SCALING, CLIENT) as client:
        rows: list[dict[str, float]] = []
        drive(client, 10, rows)
        intruder = open_bus(spec)
        try:
            forged = [
                enc.encode_raw(STATUS_ELEC, {"FaultEStop": 1, "DcVoltage": 48}, counter=c % 16)
                for c in range(0, 80, 5)  # every counter, never one continuing the last
            ]
            for msg in forged:
                intruder.send(msg)
            drive(client, 30, rows)  # no BenchError
        finally:
            intruder.shutdown()
        health = client.health()
    accepted = health["status"][STATUS_ELEC]["accepted"]
    # Checksum and physics passed: only the counter stopped them, so the ones that had the
    # next counter were accepted (and the bench's own went stale until theirs came round).
    assert set(health["status"][STATUS_ELEC]["rejected"]) == {"stale_counter"}
    assert accepted > 30 and health["faults_seen"] == [] and health["bench_state"] == "running"
