"""The software bench under a flood of junk frames, on the real bus between processes.

The embedded bench (its bridge and the emulator, two processes on a private Unix socket) in
real time; a third process floods the bus with 20,000 frames/s of what the bench must ignore
(29-bit 0x100 with a valid command payload, remote and error frames, unknown IDs). The test is
the host: it commands the bench every 10 ms and reads its status frames on the same bus.
Measured: the e-stop takes effect at the bench (its trip time on the machine's monotonic
clock, from the emulator's report) within the issue's 20 ms of the host sending it, and shows
in the bench's status soon after; the watchdog does not trip while valid commands flow, and
trips when they stop.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from uuid import uuid4

import can
import numpy as np
import pytest

from hw.bench_physics import DEFAULT_BENCH
from hw.bus import BusSpec, open_bus
from hw.client import BenchDrivetrain, ClientConfig
from hw.decoder import FrameDecoder
from hw.emulator import DEFAULT_WATCHDOG_S, PHYSICS_DT_S, EmulatorConfig
from hw.launch import EmbeddedBench, embedded_bench
from hw.plausibility import StatusLimits
from hw.protocol import (
    CMD,
    STATUS_ELEC,
    STATUS_FRAMES,
    STATUS_MECH,
    STATUS_THERM,
    BenchState,
    FrameEncoder,
    frame_checksum,
)
from hw.scaling import VehicleMotorRating, derive_scaling
from hw.service import serve
from hw.telemetry import SUSPECT_BAD_FRAMES, suspect_reasons
from link.runs.finish import run_suspect
from sim.coupling import DrivetrainCommand
from sim.errors import BenchError

pytestmark = pytest.mark.slow

JUNK_PER_S = 20_000
ESTOP_WITHIN_S = 0.020
"""Issue 11, item 4: under the flood an e-stop takes effect within 20 ms."""

FLOODER = """
import sys, time, can
from hw.bus import BusSpec, open_bus
bus = open_bus(BusSpec(interface="unix", channel=sys.argv[1]))  # the bench's own bridge
rate, seconds = float(sys.argv[2]), float(sys.argv[3])
junk = [
    can.Message(arbitration_id=0x100, data=bytes.fromhex(sys.argv[4]), is_extended_id=True),
    can.Message(arbitration_id=0x100, is_remote_frame=True, dlc=8, is_extended_id=False),
    can.Message(arbitration_id=0x100, is_error_frame=True, data=bytes(8)),
    can.Message(arbitration_id=0x321, data=bytes(8), is_extended_id=False),
]
print("flooding", flush=True)
t0, n = time.perf_counter(), 0
while (now := time.perf_counter()) - t0 < seconds:
    while n < int((now - t0) * rate):
        bus.send(junk[n % 4])
        n += 1
    time.sleep(0.0005)
print(n / (time.perf_counter() - t0), flush=True)
bus.shutdown()
"""


@dataclass
class Host:
    """Sends a command every 10 ms on its own thread; the test reads the status frames."""

    bus: can.BusABC
    signals: dict[str, float] = field(default_factory=lambda: {"CmdReset": 1})
    sending: bool = True
    last_sent_s: float = 0.0
    estop_sent_s: float | None = None
    max_gap_s: float = 0.0
    """Longest interval between two commands sent (a loaded machine can stall the host)."""
    stop: threading.Event = field(default_factory=threading.Event)

    def run(self) -> None:
        encoder, slot, start = FrameEncoder(), 0, time.monotonic()
        while not self.stop.is_set():
            if self.sending:
                signals = self.signals  # one dict per frame: the test swaps it whole
                frame = encoder.encode(CMD, signals)
                now = time.monotonic()  # before the send: the bench may act before it returns
                self.bus.send(frame)
                if self.last_sent_s:
                    self.max_gap_s = max(self.max_gap_s, now - self.last_sent_s)
                self.last_sent_s = now
                if signals.get("CmdEStop") and self.estop_sent_s is None:
                    self.estop_sent_s = now
            slot += 1
            self.stop.wait(max(0.0, start + slot * 0.01 - time.monotonic()))


@pytest.fixture
def bench(tmp_path: Path) -> Iterator[EmbeddedBench]:
    with embedded_bench(emulator_log=tmp_path / "emulator.log") as b:
        yield b


def _trip_clock(log: Path, words: str) -> float | None:
    """The emulator's clock at the trip whose report names ``words`` (None: not reported)."""
    for line in log.read_text().splitlines():
        match = re.search(r"\(clock ([0-9.]+)\): (.*)", line)
        if match and words in match.group(2):
            return float(match.group(1))
    return None


def _status_until(
    bus: can.BusABC, decoder: FrameDecoder, deadline_s: float, done: object
) -> tuple[float, dict[str, dict[str, float]]] | None:
    """Read status frames until ``done(latest)`` holds; (time, latest) or None at the deadline."""
    latest: dict[str, dict[str, float]] = {}
    while time.monotonic() < deadline_s:
        msg = bus.recv(timeout=0.05)
        if msg is None:
            continue
        decoded = decoder.decode(msg, 0.0)
        if decoded is None:
            continue
        latest[decoded.frame] = decoded.signals
        if decoded.frame == STATUS_MECH and done(latest):  # type: ignore[operator]
            return time.monotonic(), latest
    return None


def test_estop_and_watchdog_under_a_junk_flood(bench: EmbeddedBench, tmp_path: Path) -> None:
    estop_frame = FrameEncoder().encode(CMD, {"CmdEnable": 1, "CmdDriveTorque": 1.0})
    flood = subprocess.Popen(
        [sys.executable, "-c", FLOODER, bench.spec.channel, str(JUNK_PER_S), "6",
         bytes(estop_frame.data).hex()],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    # The host only measures: its bus accepts the status IDs alone (the python-can-remote
    # server filters for it), so its own reading never lags behind the flood.
    status_only = [{"can_id": 0x200, "can_mask": 0x7FC, "extended": False}]
    bus = open_bus(replace(bench.spec, options={"can_filters": status_only}))
    host = Host(bus)
    thread = threading.Thread(target=host.run, daemon=True)
    decoder = FrameDecoder(STATUS_FRAMES)
    try:
        assert flood.stdout is not None and flood.stdout.readline().strip() == "flooding"
        thread.start()
        time.sleep(0.3)  # reset, then run under the flood with valid commands
        host.signals = {"CmdEnable": 1, "CmdDriveTorque": 0.5}
        running = _status_until(
            bus, decoder, time.monotonic() + 3, lambda s: s[STATUS_MECH]["BenchState"] == 1
        )
        assert running is not None, "the bench never ran under the flood"
        time.sleep(1.5)
        held = _status_until(bus, decoder, time.monotonic() + 1, lambda s: True)
        assert held is not None
        elec = held[1].get(STATUS_ELEC, {})
        assert held[1][STATUS_MECH]["BenchState"] == BenchState.RUNNING
        assert elec.get("FaultWatchdog") == 0, "watchdog tripped while commands flowed"

        host.signals = {"CmdEnable": 1, "CmdEStop": 1}
        stopped = _status_until(
            bus,
            decoder,
            time.monotonic() + 2,
            lambda s: (
                s[STATUS_MECH]["BenchState"] == BenchState.FAULT
                and s.get(STATUS_ELEC, {}).get("FaultEStop") == 1
            ),
        )
        assert stopped is not None and host.estop_sent_s is not None
        seen = stopped[0] - host.estop_sent_s
        time.sleep(0.1)  # the emulator's report of the trip reaches its log
        tripped_at = _trip_clock(tmp_path / "emulator.log", "emergency stop")
        assert tripped_at is not None, "the emulator did not report the e-stop"
        effect = tripped_at - host.estop_sent_s  # both time.monotonic: one clock per machine
        print(f"e-stop in effect {1e3 * effect:.1f} ms, seen {1e3 * seen:.1f} ms after sending")
        # The emulator dates a trip at the start of its 1 ms physics step, which can begin
        # just before the frame arrived.
        assert -PHYSICS_DT_S <= effect < ESTOP_WITHIN_S
        print(f"host: longest gap between two commands {1e3 * host.max_gap_s:.1f} ms")
        if host.max_gap_s < 0.8 * DEFAULT_WATCHDOG_S:  # else the host itself went silent
            assert stopped[1][STATUS_ELEC]["FaultWatchdog"] == 0, "spurious watchdog trip"

        # Reset and run again, then go silent under the flood: the watchdog must trip.
        host.signals = {"CmdReset": 1}
        assert _status_until(
            bus, decoder, time.monotonic() + 2, lambda s: s[STATUS_MECH]["BenchState"] == 0
        )
        host.signals = {"CmdEnable": 1, "CmdDriveTorque": 0.5}
        assert _status_until(
            bus, decoder, time.monotonic() + 2, lambda s: s[STATUS_MECH]["BenchState"] == 1
        )
        host.sending = False
        time.sleep(0.002)
        silent_from = host.last_sent_s
        tripped = _status_until(
            bus,
            decoder,
            time.monotonic() + 2,
            lambda s: s.get(STATUS_ELEC, {}).get("FaultWatchdog") == 1,
        )
        assert tripped is not None, "the watchdog missed the silent host"
        after = tripped[0] - silent_from
        print(f"watchdog seen {1e3 * after:.1f} ms after the last command")
        assert after >= DEFAULT_WATCHDOG_S
        assert flood.poll() is None, "the flood ended before the test did"
    finally:
        host.stop.set()
        thread.join(2)
        flood.kill()
        flood.communicate()
        bus.shutdown()


# -- junk on the status IDs must never reach the results (issue 20, item 3) ------------------

SCALING = derive_scaling(VehicleMotorRating())
CLIENT = ClientConfig(status_timeout_s=2.0, stale_command_s=0.5)
LIMITS = StatusLimits.from_bench(DEFAULT_BENCH)
WATCHDOG_S = 0.5
"""In-process flood tests: the junk sender shares the GIL with the client's sender, so a loaded
machine can hold it up for 0.1 s; these tests are not about the watchdog."""
STATUS_IDS = {0x200: STATUS_MECH, 0x201: STATUS_ELEC, 0x202: STATUS_THERM}


@dataclass
class Junk:
    """What a junk sender put on the bus, by kind, and the forged mechanical values."""

    sent: dict[str, int] = field(default_factory=dict)
    forged: set[tuple[float, float, float]] = field(default_factory=set)

    def add(self, kind: str) -> None:
        self.sent[kind] = self.sent.get(kind, 0) + 1


def forge_mech(rng: np.random.Generator, enc: FrameEncoder) -> tuple[can.Message, tuple]:
    """A BENCH_STATUS_MECH frame encoded by cantools with a valid checksum, a random counter
    and random values over the DBC's ranges: what a sender who has the .dbc can make."""
    values = (
        float(rng.integers(-32768, 32768)) * 0.25,
        float(rng.integers(-32768, 32768)) * 0.001,
        float(rng.integers(-32768, 32768)) * 0.001,
    )
    signals = dict(zip(("ShaftSpeed", "DriveTorque", "LoadTorque"), values, strict=True))
    msg = enc.encode_raw(
        STATUS_MECH,
        {"BenchState": int(rng.integers(0, 3)), **signals},
        counter=int(rng.integers(0, 16)),
    )
    return msg, values


def junk_frames(rng: np.random.Generator, enc: FrameEncoder, junk: Junk) -> Iterator[can.Message]:
    """Forged mechanical frames, random payloads on the other status IDs, other IDs."""
    while True:
        msg, values = forge_mech(rng, enc)
        junk.forged.add(values)
        junk.add("forged_mech")
        yield msg
        for frame_id in (0x201, 0x202):
            junk.add(STATUS_IDS[frame_id])
            yield can.Message(arbitration_id=frame_id, data=rng.bytes(8), is_extended_id=False)
        other = int(rng.integers(0x300, 0x800))  # not the bench's IDs
        junk.add("other_id")
        yield can.Message(arbitration_id=other, data=rng.bytes(8), is_extended_id=False)


@contextlib.contextmanager
def virtual_bench() -> Iterator[BusSpec]:
    """The software bench in real time on a ``virtual`` channel of this process."""
    spec = BusSpec(interface="virtual", channel=f"flood-{uuid4()}")
    stop, ready = threading.Event(), threading.Event()
    thread = threading.Thread(
        target=serve, args=(spec, EmulatorConfig(watchdog_s=WATCHDOG_S), stop),
        kwargs={"on_ready": ready.set}, daemon=True,
    )  # fmt: skip
    thread.start()
    assert ready.wait(10)
    try:
        yield spec
    finally:
        stop.set()
        thread.join(5)


def _drive(client: BenchDrivetrain, n: int, rows: list[dict[str, float]]) -> None:
    for k in range(n):
        client.exchange(DrivetrainCommand(60.0 + 40.0 * math.sin(k / 20), 0.0, 0.0, 0.01))
        rows.append(client.latest_signals())


def _assert_within_the_bench(rows: list[dict[str, float]]) -> None:
    """Every recorded value inside the envelope, every speed step inside its rate limit."""
    speeds = [r["bench_shaft_speed_rpm"] for r in rows if "bench_shaft_speed_rpm" in r]
    assert speeds and max(map(abs, speeds)) <= LIMITS.max_speed_rpm
    for name in ("bench_drive_torque_nm", "bench_load_torque_nm"):
        assert max(abs(r[name]) for r in rows if name in r) <= LIMITS.max_torque_nm
    # Rows are 10 ms apart at least (an exchange waits for a fresh frame).
    steps = [abs(b - a) for a, b in itertools.pairwise(speeds)]
    assert max(steps) <= LIMITS.max_speed_step_rpm(0.01)


def test_forged_and_junk_status_frames_never_reach_the_signals_and_make_it_suspect() -> None:
    """A sender on the bench's bus forges BENCH_STATUS_MECH with valid checksums (cantools,
    random counters and values), random payloads on the other status IDs and frames on other
    IDs, about as often as the bench sends. None reaches a recorded row; every one is counted
    by reason; the run is suspect."""
    junk, rng, enc = Junk(), np.random.default_rng(20), FrameEncoder()
    rows: list[dict[str, float]] = []
    with virtual_bench() as spec, BenchDrivetrain.open(spec, SCALING, CLIENT) as client:
        _drive(client, 20, rows)  # positive control: the genuine stream is accepted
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
                _drive(client, 10, rows)
                if len(rows) > 170 and junk.sent.get("forged_mech", 0) >= 250:
                    break
        finally:
            stop.set()
            thread.join(2)
            intruder.shutdown()
        _drive(client, 10, rows)
        health = client.health()
    recorded = {
        (r["bench_shaft_speed_rpm"], r["bench_drive_torque_nm"], r["bench_load_torque_nm"])
        for r in rows
    }
    print(f"junk sent: {junk.sent}; bad frames: {health['bad_frames']}")
    assert junk.sent["forged_mech"] >= 250
    assert not recorded & junk.forged, "a forged frame reached the signals"
    _assert_within_the_bench(rows)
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
        _drive(client, 10, rows)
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
                _drive(client, 1, rows)
        finally:
            intruder.shutdown()
        _drive(client, 2, rows)
        health = client.health()
    assert health["bad_frames"]["rejected_by_reason"].get("out_of_envelope", 0) >= 1
    assert health["rejected_frames"] == SUSPECT_BAD_FRAMES + 1
    assert health["bad_frames"]["implausible"].get("ShaftSpeed", 0) >= 1
    assert suspect_reasons(health) != []
    _assert_within_the_bench(rows)


def test_a_bad_checksum_flood_on_the_command_id_trips_the_bench_saying_so() -> None:
    """Frames on 0x100 with a wrong checksum, faster than the host commands: the bench goes
    to its safe state, and the host's error says the bus was flooded and how much."""
    enc = FrameEncoder()
    with virtual_bench() as spec, BenchDrivetrain.open(spec, SCALING, CLIENT) as client:
        rows: list[dict[str, float]] = []
        _drive(client, 20, rows)  # positive control: running, no fault
        assert client.health()["faults_seen"] == []
        intruder = open_bus(spec)
        stop = threading.Event()
        bad = enc.encode_raw(CMD, {"CmdEnable": 1}, counter=0, checksum=0)
        assert bad.data[7] != frame_checksum(0x100, bytes(bad.data))

        def flood() -> None:
            while not stop.is_set():
                for _ in range(10):
                    intruder.send(bad)
                stop.wait(0.001)

        thread = threading.Thread(target=flood, daemon=True)
        thread.start()
        try:
            with pytest.raises(BenchError) as err:
                _drive(client, 300, rows)
        finally:
            stop.set()
            thread.join(2)
            intruder.shutdown()
        health = client.health()
    text = str(err.value)
    assert re.search(r"CAN bus flooded: \d+ rejected command frames in the last second", text)
    assert "bus_flood" in health["faults_seen"] and "bad_frames" in health["faults_seen"]
    # This host sees the flood too: frames on the command ID that it did not send.
    assert health["bad_frames"]["foreign_commands"]["bad"] > 0


# -- end to end: a real B1 run on the embedded bench's bus, with a junk sender on it ----------

JUNK_SENDER = """
import json, sys, time
import numpy as np, can
from hw.bus import BusSpec, open_bus
from hw.protocol import CMD, FrameEncoder
from tests.hw.test_can_flood import Junk, junk_frames

spec, rate = BusSpec(**json.loads(sys.argv[1])), float(sys.argv[2])
mode, out = sys.argv[3], sys.argv[4]
bus, enc, junk = open_bus(spec), FrameEncoder(), Junk()
if mode == "status":
    frames = junk_frames(np.random.default_rng(11), enc, junk)
else:  # the command ID with a wrong checksum
    bad = enc.encode_raw(CMD, {"CmdEnable": 1}, counter=0, checksum=0)
    frames = iter(lambda: bad, None)
print("flooding", flush=True)
t0, n = time.perf_counter(), 0
try:
    while True:
        now = time.perf_counter()
        while n < int((now - t0) * rate):
            bus.send(next(frames))
            n += 1
        time.sleep(0.002)
        if n % 200 == 0:
            with open(out, "w") as f:
                json.dump({"sent": junk.sent, "forged": sorted(junk.forged)}, f)
except KeyboardInterrupt:
    pass
finally:
    with open(out, "w") as f:
        json.dump({"sent": junk.sent, "forged": sorted(junk.forged), "n": n}, f)
    bus.shutdown()
"""


@contextlib.contextmanager
def junk_sender(bench: EmbeddedBench, mode: str, out: Path, rate: float = 880.0) -> Iterator[None]:
    """A process that floods the bench's bus (``status``: junk_frames; ``command``: bad 0x100)."""
    spec = json.dumps({**bench.spec.as_dict(), "options": bench.spec.options})
    proc = subprocess.Popen(
        [sys.executable, "-c", JUNK_SENDER, spec, str(rate), mode, str(out)],
        stdout=subprocess.PIPE, text=True, cwd=Path(__file__).parents[2],
    )  # fmt: skip
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "flooding"
        yield
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        assert proc.stdout is not None
        proc.stdout.close()


def _run_client(bench: EmbeddedBench, n: int) -> tuple[list[dict[str, float]], dict]:
    """The real bench client in real time against the embedded bench: ``n`` exchanges."""
    rows: list[dict[str, float]] = []
    with BenchDrivetrain.open(bench.spec, SCALING, CLIENT) as client:
        try:
            _drive(client, n, rows)
        finally:
            health = client.health()
    return rows, health


def test_forged_status_frames_from_another_process_never_reach_the_signals(
    tmp_path: Path,
) -> None:
    """The issue's finding, between processes: the embedded bench (python-can-remote server
    and emulator), a junk sender process on its bus, the real client here. No forged value is
    in a recorded row, every value is within the bench's envelope, the junk is counted and
    the health makes the run suspect."""
    with embedded_bench(emulator_log=tmp_path / "emulator.log", timeout_ms=500) as bench:
        clean, health = _run_client(bench, 50)  # positive control: a clean bus
        assert health["rejected_frames"] == 0 and suspect_reasons(health) == []
        with junk_sender(bench, "status", tmp_path / "junk.json"):
            rows, health = _run_client(bench, 300)
    junk = json.loads((tmp_path / "junk.json").read_text())
    print(f"junk sent: {junk['sent']}; bad frames: {health['bad_frames']}")
    assert junk["sent"]["forged_mech"] > 100
    recorded = {
        (r["bench_shaft_speed_rpm"], r["bench_drive_torque_nm"], r["bench_load_torque_nm"])
        for r in rows
    }
    assert not recorded & {tuple(v) for v in junk["forged"]}
    _assert_within_the_bench(clean + rows)
    bad = health["bad_frames"]
    assert bad["ignored"]["unknown_id"] > 100  # the junk on other IDs, counted
    assert health["rejected_frames"] > SUSPECT_BAD_FRAMES
    assert sum(health["status"][STATUS_MECH]["rejected"].values()) > 100
    assert any("bad CAN frames" in r for r in suspect_reasons(health))


def test_a_bad_checksum_flood_from_another_process_trips_the_bench_saying_so(
    tmp_path: Path,
) -> None:
    with embedded_bench(emulator_log=tmp_path / "emulator.log", timeout_ms=500) as bench:
        _run_client(bench, 20)  # positive control: no trip without the flood
        with junk_sender(bench, "command", tmp_path / "junk.json"):
            with pytest.raises(BenchError) as err:
                _run_client(bench, 500)
        time.sleep(0.2)  # the emulator's report reaches its log
    flooded = r"CAN bus flooded: \d+ rejected command frames in the last second"
    assert re.search(flooded, str(err.value)), str(err.value)
    assert re.search(flooded, (tmp_path / "emulator.log").read_text())


def test_fault_bits_from_another_sender_neither_abort_nor_count_as_the_benchs() -> None:
    """Electrical frames with the e-stop bit, a valid checksum and every counter: the few with
    a next counter get through the decoder (no check can tell them), but without the FAULT
    state the bench sends with its fault bits they abort nothing and are no fault seen."""
    enc = FrameEncoder()
    with virtual_bench() as spec, BenchDrivetrain.open(spec, SCALING, CLIENT) as client:
        rows: list[dict[str, float]] = []
        _drive(client, 10, rows)
        intruder = open_bus(spec)
        try:
            forged = [
                enc.encode_raw(STATUS_ELEC, {"FaultEStop": 1, "DcVoltage": 48}, counter=c % 16)
                for c in range(0, 80, 5)  # every counter, never one continuing the last
            ]
            for msg in forged:
                intruder.send(msg)
            _drive(client, 30, rows)  # no BenchError
        finally:
            intruder.shutdown()
        health = client.health()
    accepted = health["status"][STATUS_ELEC]["accepted"]
    # Checksum and physics passed: only the counter stopped them, so the ones that had the
    # next counter were accepted (and the bench's own went stale until theirs came round).
    assert set(health["status"][STATUS_ELEC]["rejected"]) == {"stale_counter"}
    assert accepted > 30 and health["faults_seen"] == [] and health["bench_state"] == "running"
