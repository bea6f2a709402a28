"""The software bench under a flood of junk frames, on the real bus between processes.

The embedded bench (its bridge and the emulator, two processes on a private Unix socket) in
real time; a third process floods the bus with 20,000 frames/s of what the bench must ignore
(29-bit 0x100 with a valid command payload, remote and error frames, unknown IDs). The test is
the host: it commands the bench every 10 ms and reads its status frames on the same bus.
Measured: the e-stop takes effect at the bench (its trip time on the machine's monotonic
clock, from the emulator's report) within the issue's 20 ms of the host sending it, and shows
in the bench's status soon after; the watchdog does not trip while valid commands flow, and
trips when they stop. A bad-checksum flood on the command ID trips the bench, which says so.
"""

from __future__ import annotations

import re
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import can
import pytest

from hw.bus import open_bus
from hw.client import BenchDrivetrain
from hw.decoder import FrameDecoder
from hw.emulator import DEFAULT_WATCHDOG_S, PHYSICS_DT_S
from hw.launch import EmbeddedBench, embedded_bench
from hw.protocol import (
    CMD,
    STATUS_ELEC,
    STATUS_FRAMES,
    STATUS_MECH,
    BenchState,
    FrameEncoder,
    frame_checksum,
)
from sim.errors import BenchError
from tests.hw.can_junk import CLIENT, SCALING, drive, junk_sender, run_client, virtual_bench

pytestmark = pytest.mark.slow

JUNK_PER_S = 20_000
ESTOP_WITHIN_S = 0.020
"""Under the flood an e-stop takes effect within 20 ms."""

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

        _assert_the_estop_takes_effect_in_time(host, bus, decoder, tmp_path / "emulator.log")
        _assert_the_watchdog_trips_when_the_host_goes_silent(host, bus, decoder)
        assert flood.poll() is None, "the flood ended before the test did"
    finally:
        host.stop.set()
        thread.join(2)
        flood.kill()
        flood.communicate()
        bus.shutdown()


def _assert_the_estop_takes_effect_in_time(
    host: Host, bus: can.BusABC, decoder: FrameDecoder, emulator_log: Path
) -> None:
    """Under the flood: the e-stop trips the bench within ``ESTOP_WITHIN_S`` of its send."""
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
    tripped_at = _trip_clock(emulator_log, "emergency stop")
    assert tripped_at is not None, "the emulator did not report the e-stop"
    effect = tripped_at - host.estop_sent_s  # both time.monotonic: one clock per machine
    print(f"e-stop in effect {1e3 * effect:.1f} ms, seen {1e3 * seen:.1f} ms after sending")
    # The emulator dates a trip at the start of its 1 ms physics step, which can begin
    # just before the frame arrived.
    assert -PHYSICS_DT_S <= effect < ESTOP_WITHIN_S
    print(f"host: longest gap between two commands {1e3 * host.max_gap_s:.1f} ms")
    if host.max_gap_s < 0.8 * DEFAULT_WATCHDOG_S:  # else the host itself went silent
        assert stopped[1][STATUS_ELEC]["FaultWatchdog"] == 0, "spurious watchdog trip"


def _assert_the_watchdog_trips_when_the_host_goes_silent(
    host: Host, bus: can.BusABC, decoder: FrameDecoder
) -> None:
    """Reset and run again, then go silent under the flood: the watchdog must trip."""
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


# -- a flood of malformed commands on the command ID trips the bench -----------------------


def test_a_bad_checksum_flood_on_the_command_id_trips_the_bench_saying_so() -> None:
    """Frames on 0x100 with a wrong checksum, faster than the host commands: the bench goes
    to its safe state, and the host's error says the bus was flooded and how much."""
    enc = FrameEncoder()
    with virtual_bench() as spec, BenchDrivetrain.open(spec, SCALING, CLIENT) as client:
        rows: list[dict[str, float]] = []
        drive(client, 20, rows)  # positive control: running, no fault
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
                drive(client, 300, rows)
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


def test_a_bad_checksum_flood_from_another_process_trips_the_bench_saying_so(
    tmp_path: Path,
) -> None:
    with embedded_bench(emulator_log=tmp_path / "emulator.log", timeout_ms=500) as bench:
        run_client(bench, 20)  # positive control: no trip without the flood
        with junk_sender(bench, "command", tmp_path / "junk.json"):
            with pytest.raises(BenchError) as err:
                run_client(bench, 500)
        time.sleep(0.2)  # the emulator's report reaches its log
    flooded = r"CAN bus flooded: \d+ rejected command frames in the last second"
    assert re.search(flooded, str(err.value)), str(err.value)
    assert re.search(flooded, (tmp_path / "emulator.log").read_text())
