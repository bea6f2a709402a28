"""The bench client's CAN side: a command sender and a status receiver, one thread each.

The sender puts the current ``Setpoint`` on the bus every command cycle (10 ms, from the DBC)
with the rolling counter and checksum, whatever the caller does, and falls back to zero torque
with enable off by itself when the setpoint has not been renewed for ``stale_command_s``
(Module II stopped, the site link was lost, the run was stopped). The receiver keeps the
newest decoded status frame of each kind and wakes waiters on every mechanical frame. A send
or receive failure, or bus-off, is recorded as an error and leaves the sender commanding zero
torque; ``hw.client`` turns it into a ``BenchError`` for its caller.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import can

from hw.bus import BusSpec, TrafficLog
from hw.protocol import (
    CMD,
    STATUS_ELEC,
    STATUS_MECH,
    BenchState,
    Decoded,
    Fault,
    FrameDecoder,
    FrameEncoder,
    cycle_time_s,
    describe_faults,
    reported_faults,
)
from hw.telemetry import BenchTelemetry
from sim.errors import BenchError

CAN_ERR_BUSOFF = 0x40
"""Bus-off class bit in the ID of a SocketCAN error frame (linux/can/error.h)."""
SAFE_SENDS_ON_STOP = 3
"""Safe commands sent after the sender has stopped, so the bench goes to standby at once
rather than through its watchdog."""


@dataclass(frozen=True)
class Setpoint:
    """One command frame's content; the default is the safe command (zero torque, enable off)."""

    drive_torque_nm: float = 0.0
    load_torque_nm: float = 0.0
    enable: bool = False
    reset: bool = False
    estop: bool = False
    time_s: float = -math.inf
    """When the caller set it [s], for the stale-command fallback; ``inf`` never goes stale."""


class BenchLink:
    """The bus, the sender and receiver threads, and the state they share with the client.

    ``fresh`` guards ``setpoint``, ``latest``, ``mech_seq``, ``errors`` and
    ``estop_latched``; it is notified on every mechanical status frame and on every error.
    """

    def __init__(
        self,
        bus: can.BusABC,
        spec: BusSpec,
        telemetry: BenchTelemetry,
        decoder: FrameDecoder,
        *,
        stale_command_s: float,
        log: TrafficLog | None = None,
        owns_bus: bool = False,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._bus = bus
        self.spec = spec
        self._telemetry = telemetry
        self._decoder = decoder
        self._stale_command_s = stale_command_s
        self._log = log
        self._owns_bus = owns_bus
        self._clock = clock
        self.cycle_s = cycle_time_s(CMD)
        self._encoder = FrameEncoder()
        self.fresh = threading.Condition()
        self.setpoint = Setpoint()
        self.latest: dict[str, Decoded] = {}
        self.mech_seq = 0
        """Mechanical status frames received so far (a waiter compares it with its last)."""
        self.errors: list[str] = []
        self.estop_latched = False
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    def start(self) -> None:
        for target, name in ((self._receive_loop, "bench-rx"), (self._send_loop, "bench-tx")):
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)

    def stop(self) -> None:
        """Stop the threads, send the safe command, close the log and release the bus."""
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=1.0)
        for _ in range(SAFE_SENDS_ON_STOP):
            try:
                self.send(Setpoint())
            except BenchError:
                break
            time.sleep(self.cycle_s)
        if self._log is not None:
            self._log.close()
        if self._owns_bus:
            try:
                self._bus.shutdown()
            except Exception as err:  # the bus may already be broken; closing must not fail
                self.errors.append(f"shutdown: {err}")

    def send(self, setpoint: Setpoint) -> None:
        msg = self._encoder.encode(
            CMD,
            {
                "CmdEnable": int(setpoint.enable),
                "CmdEStop": int(setpoint.estop),
                "CmdReset": int(setpoint.reset),
                "CmdDriveMode": 0,
                "CmdDriveTorque": setpoint.drive_torque_nm,
                "CmdDriveSpeed": 0.0,
                "CmdLoadTorque": setpoint.load_torque_nm,
            },
        )
        # Wall time, the base python-can gives received frames: one time base in the log.
        msg.timestamp = time.time()
        try:
            self._bus.send(msg)
        except (can.CanError, OSError) as err:
            raise BenchError(f"send failed: {err}") from err
        self._telemetry.command_sent()
        if self._log is not None:
            self._log.log(msg)

    # -- called with ``fresh`` held ------------------------------------------------------

    def wait_for_status(self, after_seq: int, deadline_s: float) -> bool:
        """Wait for a mechanical frame newer than ``after_seq`` or an error; False at the
        deadline."""
        while self.mech_seq <= after_seq and not self.errors:
            left = deadline_s - self._clock()
            if left <= 0:
                return False
            self.fresh.wait(timeout=left)
        return True

    def raise_on_error(self) -> None:
        """The first bus error as a ``BenchError`` (the sender already commands zero torque)."""
        if self.errors:
            raise BenchError(f"{self.spec.describe()}: {self.errors[0]}")

    def raise_on_fault(self) -> None:
        """A bench in fault as a ``BenchError``; the sender commands zero torque with enable
        off from then on, so nothing is asked of the bench until the caller resets it."""
        mech = self.latest.get(STATUS_MECH)
        elec = self.latest.get(STATUS_ELEC)
        faults = reported_faults(elec) if elec else Fault.NONE
        if faults or (mech is not None and mech.signals["BenchState"] == BenchState.FAULT):
            self.setpoint = Setpoint(time_s=self._clock())
            raise BenchError(
                f"bench on {self.spec.describe()} in safe state (zero torque): "
                f"{describe_faults(faults) if faults else 'fault, cause not reported yet'}"
            )

    def record_error(self, text: str) -> None:
        """A bus failure: keep it for the caller and command zero torque from now on."""
        with self.fresh:
            if not self.errors:
                self._telemetry.safe_stop("can_error")
            self.errors.append(text)
            self.setpoint = Setpoint(time_s=math.inf)
            self.fresh.notify_all()

    def _send_loop(self) -> None:
        period = self.cycle_s
        # Cycles are scheduled on a fixed grid from the start, so one late wake-up does not
        # shift every later frame.
        start = time.monotonic()
        slot = 0
        while not self._stop.is_set():
            now = self._clock()
            with self.fresh:
                setpoint = self.setpoint
                if setpoint.enable and now - setpoint.time_s > self._stale_command_s:
                    # The caller stopped exchanging: Module II or the site link is gone.
                    self.setpoint = setpoint = Setpoint(time_s=now)
                    self._telemetry.safe_stop("stale_command")
                if self.estop_latched:
                    setpoint = Setpoint(estop=True)
            try:
                self.send(setpoint)
            except BenchError as err:
                self.record_error(str(err))
                return
            self._telemetry.command_cycle(time.monotonic())
            slot += 1
            wait = start + slot * period - time.monotonic()
            if wait < 0:
                # Late by more than a cycle: keep the grid, skip the missed slots.
                missed = math.floor(-wait / period)
                self._telemetry.cycles_late(missed)
                slot += missed
                wait = start + slot * period - time.monotonic()
            if wait > 0:
                self._stop.wait(wait)

    def _receive_loop(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self._bus.recv(timeout=0.02)
            except Exception as err:  # drivers raise CanError, OSError or their own types
                if not self._stop.is_set():
                    self.record_error(f"receive failed: {err}")
                return
            if msg is None:
                continue
            now = self._clock()
            if self._log is not None:
                self._log.log(msg)
            if msg.is_error_frame:
                self._telemetry.error_frame()
                if msg.arbitration_id & CAN_ERR_BUSOFF:
                    self.record_error("bus off (CAN controller stopped after too many errors)")
                    return
                continue
            decoded = self._decoder.decode(msg, now)
            if decoded is None:
                continue
            self._telemetry.status_received(decoded.frame, now)
            with self.fresh:
                self.latest[decoded.frame] = decoded
                if decoded.frame == STATUS_ELEC:
                    self._telemetry.faults_reported(reported_faults(decoded), now)
                if decoded.frame == STATUS_MECH:
                    self.mech_seq += 1
                    self.fresh.notify_all()
