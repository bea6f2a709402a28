"""What the bench client's two CAN links share (``CanSide``), and the command they send.

``hw.bench_link.BenchLink`` runs it in real time (a sender and a receiver thread),
``hw.lockstep_link.LockstepLink`` in lock step with the software bench (virtual time). Both
stop commanding torque (zero torque, ``errors``) on a send or receive failure, on bus-off,
and when the bus reports more than ``ERROR_FRAMES_PER_S`` error frames within one second; a
single error frame is CAN's own recovery (the frame is repeated) and is only counted.
``hw.client`` turns an error into a ``BenchError`` for its caller.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import can

from hw.bus import BusSpec, TrafficLog
from hw.decoder import Decoded, FrameDecoder, reported_faults
from hw.protocol import (
    CMD,
    STATUS_ELEC,
    STATUS_MECH,
    STATUS_THERM,
    BenchState,
    Fault,
    FrameEncoder,
    cycle_time_s,
    describe_faults,
    frame_checksum,
    load_database,
)
from hw.telemetry import BenchTelemetry
from sim.errors import BenchError

CAN_ERR_BUSOFF = 0x40
"""Bus-off class bit in the ID of a SocketCAN error frame (linux/can/error.h)."""
SAFE_SENDS_ON_STOP = 3
"""Safe commands sent after the sender has stopped, so the bench goes to standby at once
rather than through its watchdog."""
ERROR_FRAMES_PER_S = 20
"""More error frames than this within one second stop the client (zero torque): a bus that
keeps destroying frames is not one to drive a motor on. Fewer are counted only."""
HOST_STALL_CYCLES = 3
"""Beside a watchdog trip: a gap of more than this many command cycles between this host's own
command frames means the host stalled (its load, or a virtual machine's steal time)."""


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


class CanSide:
    """What both links share: the bus, the encoder (one sender at a time), the state the
    client reads, and the handling of received frames.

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
        log: TrafficLog | None = None,
        owns_bus: bool = False,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._bus = bus
        self.spec = spec
        self._telemetry = telemetry
        self._decoder = decoder
        self._log = log
        self._owns_bus = owns_bus
        self._clock = clock
        self.cycle_s = cycle_time_s(CMD)
        self._command_id = load_database().get_message_by_name(CMD).frame_id
        self._encoder = FrameEncoder()
        self._send_lock = threading.Lock()
        """The encoder's counters are not thread-safe: one frame is encoded and sent at a time."""
        self.fresh = threading.Condition()
        self.setpoint = Setpoint()
        self.latest: dict[str, Decoded] = {}
        self.mech_seq = 0
        """Mechanical status frames received so far (a waiter compares it with its last)."""
        self.errors: list[str] = []
        self.estop_latched = False
        self.on_sent: Callable[[float, float], None] | None = None
        """Told the torque setpoints of every command frame sent (the host's status check)."""
        self._error_times: collections.deque[float] = collections.deque()

    def send(self, setpoint: Setpoint, *, lock_timeout_s: float = -1) -> None:
        """Encode and send one command frame (``BenchError`` on failure, or when the send
        lock is not had within ``lock_timeout_s``; -1 waits)."""
        if not self._send_lock.acquire(timeout=lock_timeout_s):
            raise BenchError("send failed: the sender is stuck in the CAN driver")
        try:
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
        finally:
            self._send_lock.release()
        self._telemetry.command_sent()
        if self.on_sent is not None:
            self.on_sent(setpoint.drive_torque_nm, setpoint.load_torque_nm)
        if self._log is not None:
            self._log.log(msg)

    def _close_bus(self) -> None:
        if self._log is not None:
            self._log.close()
        if self._owns_bus:
            try:
                self._bus.shutdown()
            except Exception as err:  # the bus may already be broken; closing must not fail
                self.errors.append(f"shutdown: {err}")

    # -- called with ``fresh`` held ------------------------------------------------------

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
        # The bench sets its fault bits and its FAULT state together and sends the mechanical
        # frame right after the electrical one: bits without that state are not the bench's
        # (an electrical frame from another sender), or its state is a frame away.
        if mech is not None and mech.signals["BenchState"] == BenchState.FAULT:
            self.setpoint = Setpoint(time_s=self._clock())
            therm = self.latest.get(STATUS_THERM)
            # A flood trip sends its count (the thermal frame) just before its fault bit.
            rejected = int(therm.signals.get("CmdRejectedPerS", 0)) if therm else None
            cause = describe_faults(faults, rejected) if faults else "fault, cause not reported yet"
            if faults & Fault.WATCHDOG:
                cause += self._command_gap_note()
            raise BenchError(
                f"bench on {self.spec.describe()} in safe state (zero torque): {cause}"
            )

    def _command_gap_note(self) -> str:
        """Beside a watchdog trip, which side went quiet: this host (its own command frames
        stopped) or the way to the bench (they went out on time)."""
        gap = self._telemetry.command_gap_s(time.monotonic())
        if gap is None:  # lock step: no sender of its own, the bench's time is virtual
            return ""
        ms, nominal = f"{1e3 * gap:.0f} ms", f"{1e3 * self.cycle_s:.0f} ms"
        if gap > HOST_STALL_CYCLES * self.cycle_s:
            return (
                f"; this host sent no command frame for {ms} (nominal {nominal}): it stalled "
                "itself (its load, or a virtual machine's steal time), not the bench"
            )
        return (
            f"; this host sent its command frames on time (at most {ms} apart): they were "
            "lost or delayed on the way to the bench"
        )

    # -- any thread ----------------------------------------------------------------------

    def record_error(self, text: str) -> None:
        """A bus failure: keep it for the caller and command zero torque from now on."""
        with self.fresh:
            if not self.errors:
                self._telemetry.safe_stop("can_error")
            self.errors.append(text)
            self.setpoint = Setpoint(time_s=math.inf)
            self.fresh.notify_all()

    def _take(self, msg: can.Message, now: float) -> Decoded | None:
        """One received frame: logged, error frames judged, status frames kept.

        Returns the decoded status frame, or None; after an error that stops the client
        (bus-off, too many error frames) ``errors`` is set.
        """
        if self._log is not None:
            self._log.log(msg)
        if msg.is_error_frame:
            self._telemetry.error_frame()
            self._decoder.decode(msg, now)  # counted as ignored by kind
            if msg.arbitration_id & CAN_ERR_BUSOFF:
                self.record_error("bus off (CAN controller stopped after too many errors)")
                return None
            wall = time.monotonic()
            times = self._error_times
            times.append(wall)
            while times and wall - times[0] > 1.0:
                times.popleft()
            if len(times) > ERROR_FRAMES_PER_S:
                self.record_error(
                    f"more than {ERROR_FRAMES_PER_S} CAN error frames within 1 s "
                    "(the bus keeps destroying frames)"
                )
            return None
        if self._is_foreign_command(msg):
            self._telemetry.foreign_command(
                msg.dlc == 8 and msg.data[7] == frame_checksum(msg.arbitration_id, bytes(msg.data))
            )
        decoded = self._decoder.decode(msg, now)
        if decoded is None:
            return None
        self._telemetry.status_received(decoded.frame, now)
        with self.fresh:
            self.latest[decoded.frame] = decoded
            elec = self.latest.get(STATUS_ELEC)
            if decoded.frame == STATUS_MECH and elec is not None:
                if decoded.signals["BenchState"] == BenchState.FAULT:  # (see raise_on_fault)
                    self._telemetry.faults_reported(reported_faults(elec), now)
            if decoded.frame == STATUS_MECH:
                self.mech_seq += 1
                self.fresh.notify_all()
        return decoded

    def _is_foreign_command(self, msg: can.Message) -> bool:
        """A frame on the bench's command ID that this host did not send: on the bench's own
        bus, someone else commanding the motors (or a flood on that ID)."""
        return (
            msg.arbitration_id == self._command_id
            and not msg.is_extended_id
            and not msg.is_remote_frame
            and msg.is_rx
        )
