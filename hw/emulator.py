"""The CAN edge of the software MiniHiL: commands in, status frames out, watchdog and faults.

``BenchEmulator`` holds no clock and no bus. Two ways to drive it:

* real time: the caller passes the time ``now`` [s] with the frames it drained from its
  receive queue (``receive_many``; ``receive`` for one) and whenever it wants the bench brought
  up to date (``advance``); both return the status frames that became due. Of the commands
  drained at once only the newest is applied (the older ones are stale: the bench is never
  more than one command period behind, however much traffic queued up), but an e-stop in any
  of them trips the bench;
* lock step (virtual time, ``exchange_step``): each valid command frame is applied at the
  bench's own time and the physics runs exactly one exchange (10 ms, the command cycle of the
  DBC); the answer is the status frames that became due in it. No clock at all: the same
  command frames give the same status frames, bit for bit, for a seed.

The physics advances in fixed 1 ms steps counted from the start (``t = start + k·dt``) and
status frames are due on a grid of whole steps, so a test drives it with an injected time
and gets the same answer on any machine. Frames that are not a standard-ID ``BENCH_CMD``
(error and remote frames, 29-bit IDs, other IDs) are counted by kind and change nothing.
``hw.service`` is the loop around it on a python-can bus.

Safe state: both torque setpoints zero, ``BenchState.FAULT`` and the cause's fault bit, when
* no valid command frame arrived for longer than ``watchdog_s`` while enabled,
* a command has the e-stop bit set,
* a setpoint is beyond Table 7 (|torque| > 10.3 N·m, |speed| > 6000 r/min),
* the shaft over-speeds or a winding over-heats,
* five command frames in a row were malformed while enabled (``FaultBadFrames``; with
  ``FaultBusFlood`` if they came within ``FLOOD_WITHIN_S``, faster than the host sends: someone
  flooded the command ID). The thermal frame carries the rejected command frames of the last second
  (``CmdRejectedPerS``), and a flood trip sends it at once, before the fault bits.
In real time a trip sends the electrical and mechanical status at once rather than at their
next 10 ms slot, so the host sees it one transport delay later. Faults latch; only a command
with the reset bit (and enable off) clears them, and only once
their cause is gone.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Sequence
from dataclasses import dataclass

import can
import numpy as np

from hw import bench_kernels as kernels
from hw import bench_physics as phys
from hw.decoder import FrameDecoder
from hw.protocol import (
    CMD,
    STATUS_ELEC,
    STATUS_FRAMES,
    STATUS_MECH,
    STATUS_THERM,
    BenchState,
    Fault,
    FrameEncoder,
    cycle_time_s,
    describe_faults,
)
from hw.status_frames import beyond_table7, encode_status

PHYSICS_DT_S = kernels.PHYSICS_DT
"""Physics step of the software bench [s] (the loop's 1 ms model step)."""
DEFAULT_WATCHDOG_S = 0.05
"""Command timeout after which the bench goes to the safe state [s]."""
BAD_FRAMES_IN_A_ROW = 5
"""Consecutive malformed command frames (while enabled) that trip the bench."""
FLOOD_WITHIN_S = 0.5 * (BAD_FRAMES_IN_A_ROW - 1) * cycle_time_s(CMD)
"""Malformed commands in a row that came within this time (20 ms) are not the host's own: it
sends one every 10 ms, so five of its own take 40 ms. The bus was flooded."""
REJECT_WINDOW_S = 1.0
"""The rejected command frames of this last stretch are reported (``CmdRejectedPerS``)."""
SEND_ORDER = (STATUS_ELEC, STATUS_THERM, STATUS_MECH)
"""Frames due at the same instant go out in this order: the mechanical frame last, so that a
receiver that acts on it already has the fault bits of the same instant."""
STEPS_PER_EXCHANGE = round(cycle_time_s(CMD) / PHYSICS_DT_S)
"""Physics steps per command frame in lock step (10 ms / 1 ms)."""
USE_REFERENCE_PHYSICS = False
"""Step ``bench_physics.step`` once per call instead of ``hw.bench_kernels.run_steps``: the
reference the kernel test compares with, and the baseline of the lock-step benchmark. Read
when an emulator is made."""
OVERTEMP_HYSTERESIS_C = 10.0
"""A winding must cool this far below the trip temperature before a reset clears it [°C]."""


@dataclass(frozen=True)
class EmulatorConfig:
    """How the software bench behaves at its CAN edge."""

    params: phys.BenchParams = phys.DEFAULT_BENCH
    """Physics of the bench."""
    watchdog_s: float = DEFAULT_WATCHDOG_S
    """Command timeout [s]."""
    seed: int = 0
    """Seed of the measurement noise."""


class BenchEmulator:
    """The software MiniHiL's state machine, driven by received frames and an injected time."""

    def __init__(self, config: EmulatorConfig = EmulatorConfig(), start_s: float = 0.0) -> None:
        self.config = config
        self.params = config.params
        self._rng = np.random.default_rng(config.seed)
        self._start_s = start_s
        self._step = 0
        self.shaft = phys.initial_state(self.params)
        self._kernel = None if USE_REFERENCE_PHYSICS else kernels.constants(self.params)
        self.inputs = phys.ShaftInputs()
        self.state = BenchState.STANDBY
        self.faults = Fault.NONE
        self._last_command_s: float | None = None
        self._bad_in_a_row = 0
        self._bad_run_start_s = 0.0
        self._reject_times: collections.deque[float] = collections.deque()
        self.flood_rejected_per_s: int | None = None
        """Rejected command frames in the last second when a flood tripped the bench."""
        self.decoder = FrameDecoder((CMD,))
        self.encoder = FrameEncoder()
        self._periods = {name: round(cycle_time_s(name) / PHYSICS_DT_S) for name in STATUS_FRAMES}
        """Status frame periods in physics steps."""
        self._next_due = dict(self._periods)
        """Step at which each status frame is next due."""
        self.stale_commands = 0
        """Valid commands not applied because a newer one was drained with them."""
        self._trips_sent = 0
        """``fault_log`` entries whose status went out at once (``_trip_frames``)."""
        self.fault_log: list[tuple[float, Fault]] = []
        """(time [s], bits) of every trip, for tests and the operator."""

    @property
    def start_s(self) -> float:
        """Time the bench started [s] (on the caller's clock)."""
        return self._start_s

    @property
    def time_s(self) -> float:
        """Time of the physics state [s] (start + steps·dt)."""
        return self._start_s + self._step * PHYSICS_DT_S

    def next_due_s(self) -> float:
        """Time of the next status frame [s] (a real-time loop sleeps at most until then)."""
        return self._start_s + min(self._next_due.values()) * PHYSICS_DT_S

    # -- faults -------------------------------------------------------------------------

    def _trip(self, bits: Fault, at_s: float) -> None:
        new = bits & ~self.faults
        self.faults |= bits
        self.state = BenchState.FAULT
        self.inputs = phys.ShaftInputs()  # zero torque, inverters off
        if new:
            self.fault_log.append((at_s, Fault(new)))

    def _check_physics_limits(self, at_s: float) -> None:
        overspeed, overtemp = phys.over_limits(self.shaft, self.params)
        bits = Fault.NONE
        if overspeed:
            bits |= Fault.OVERSPEED
        if overtemp:
            bits |= Fault.OVERTEMP
        if bits:
            self._trip(bits, at_s)

    def _causes_gone(self) -> bool:
        overspeed, _ = phys.over_limits(self.shaft, self.params)
        # Temperature needs a margin, or a reset at the trip point would trip again at once.
        hottest = max(self.shaft.drive_winding_c, self.shaft.load_winding_c)
        return not overspeed and hottest <= self.params.overtemp_c - OVERTEMP_HYSTERESIS_C

    # -- time ---------------------------------------------------------------------------

    def advance(self, now: float, *, watchdog: bool = True) -> list[can.Message]:
        """Run the physics up to ``now`` [s]; return the status frames due by then.

        ``watchdog=False`` when catching up to a frame that has just arrived: the frame proves
        the host alive, and a late bench loop (its own stall) must not read as host silence.
        """
        target = math.floor((now - self._start_s) / PHYSICS_DT_S + 1e-9)
        out = self._run_to(target, watchdog)
        return out + self._trip_frames()

    def _trip_frames(self) -> list[can.Message]:
        """Real time: after a trip the electrical and mechanical status at once (the host learns
        of it a transport delay later), their cycle restarted. Lock step: one answer only."""
        if len(self.fault_log) == self._trips_sent:
            return []
        flood = any(bits & Fault.BUS_FLOOD for _, bits in self.fault_log[self._trips_sent :])
        self._trips_sent = len(self.fault_log)
        measurement = phys.measure(self.shaft, self.params, self._rng)
        out = []
        # A flood's count goes first, so the host has it when it reads the fault bit.
        names = (STATUS_THERM, STATUS_ELEC, STATUS_MECH) if flood else (STATUS_ELEC, STATUS_MECH)
        for name in names:
            self._next_due[name] = self._step + self._periods[name]
            out.append(self._status_frame(name, measurement))
        return out

    def _run_to(self, target: int, watchdog: bool) -> list[can.Message]:
        if self._kernel is not None:  # (below, the reference: one Python step at a time)
            return _run_compiled(self, target, watchdog, self._kernel)
        out: list[can.Message] = []
        while self._step < target:
            step_start_s = self.time_s
            if (
                watchdog
                and self.state is BenchState.RUNNING
                and self._last_command_s is not None
                and step_start_s - self._last_command_s > self.config.watchdog_s
            ):
                self._trip(Fault.WATCHDOG, step_start_s)
            self.shaft = phys.step(self.shaft, self.inputs, self.params, PHYSICS_DT_S)
            self._step += 1
            self._check_physics_limits(self.time_s)
            out.extend(self._due_frames())
        return out

    def _due_frames(self) -> list[can.Message]:
        out: list[can.Message] = []
        measurement: phys.Measurement | None = None
        step = self._step
        for name in SEND_ORDER:
            if step < self._next_due[name]:
                continue
            # The nominal grid of whole steps; one advance never runs past a due step.
            self._next_due[name] += self._periods[name]
            if measurement is None:
                measurement = phys.measure(self.shaft, self.params, self._rng)
            out.append(self._status_frame(name, measurement))
        return out

    def _status_frame(self, name: str, measurement: phys.Measurement) -> can.Message:
        # The reject count is read (and its window moved on) for the thermal frame only.
        rejected = self.rejected_last_s(self.time_s) if name == STATUS_THERM else 0
        return encode_status(self.encoder, name, measurement, self.state, self.faults, rejected)

    def rejected_last_s(self, now: float) -> int:
        """Command frames rejected within ``REJECT_WINDOW_S`` before ``now``."""
        times = self._reject_times
        while times and now - times[0] > REJECT_WINDOW_S:
            times.popleft()
        return len(times)

    def describe(self, bits: Fault) -> str:
        """A trip's faults in plain words, a flood's with its count."""
        return describe_faults(bits, self.flood_rejected_per_s)

    # -- commands -----------------------------------------------------------------------

    def receive(self, msg: can.Message, now: float) -> list[can.Message]:
        """Handle one received frame at ``now`` [s]; return the status frames due by then."""
        return self.receive_many((msg,), now)

    def receive_many(self, msgs: Sequence[can.Message], now: float) -> list[can.Message]:
        """Handle the frames drained from the receive queue at ``now`` [s], oldest first.

        Every frame is validated and counted in order (so counters and the bad-frame run stay
        right), but only the newest valid command is applied: the others are stale. An e-stop
        in any of them trips the bench. Returns the status frames due by ``now``.
        """
        out = self.advance(now, watchdog=False)
        newest: dict[str, float] | None = None
        estop = False
        for msg in msgs:
            signals = self._accept(msg, now)
            if signals is None:
                continue
            if newest is not None:
                self.stale_commands += 1
            newest = signals
            estop = estop or bool(signals["CmdEStop"])
        if newest is not None:
            self._last_command_s = now
            if estop:
                self._trip(Fault.ESTOP, now)
            self._apply(newest, now)
        return out + self._trip_frames()

    def exchange_step(self, msg: can.Message) -> list[can.Message]:
        """Lock step: a valid command is applied now and the physics runs one exchange.

        Returns the status frames due within it (mechanical and electrical every exchange,
        thermal every tenth). Any other frame is counted and returns nothing: time stands
        still until the next command, so there is no host silence for the watchdog to see.
        """
        now = self.time_s
        signals = self._accept(msg, now)
        if signals is None:
            return []
        self._last_command_s = now
        self._apply(signals, now)
        out = self._run_to(self._step + STEPS_PER_EXCHANGE, watchdog=True)
        self._trips_sent = len(self.fault_log)  # its answer carries the trip already
        return out

    def _accept(self, msg: can.Message, now: float) -> dict[str, float] | None:
        """The command's signals, or None (ignored or rejected, counted; five malformed
        commands in a row while running trip the bench)."""
        if self.decoder.ignored_kind(msg) is not None:
            self.decoder.decode(msg, now)  # counts it by kind
            return None
        decoded = self.decoder.decode(msg, now)
        if decoded is None:
            self._rejected(now)
            return None
        self._bad_in_a_row = 0
        return decoded.signals

    def _rejected(self, now: float) -> None:
        """A malformed command: counted; five in a row while running trip the bench."""
        self._reject_times.append(now)
        if self._bad_in_a_row == 0:
            self._bad_run_start_s = now
        self._bad_in_a_row += 1
        if self.state is not BenchState.RUNNING or self._bad_in_a_row < BAD_FRAMES_IN_A_ROW:
            return
        bits = Fault.BAD_FRAMES
        if now - self._bad_run_start_s < FLOOD_WITHIN_S:
            self.flood_rejected_per_s = self.rejected_last_s(now)
            bits |= Fault.BUS_FLOOD  # and says so: a flood, not the host's own frames
        self._trip(bits, now)

    def _apply(self, signals: dict[str, float], now: float) -> None:
        enable = bool(signals["CmdEnable"])
        if signals["CmdEStop"]:
            self._trip(Fault.ESTOP, now)
            return
        if self.state is BenchState.FAULT:
            if signals["CmdReset"] and not enable and self._causes_gone():
                self.faults = Fault.NONE
                self.state = BenchState.STANDBY
            return
        if not enable or signals["CmdReset"]:
            self.state = BenchState.STANDBY
            self.inputs = phys.ShaftInputs()
            return
        if beyond_table7(signals, self.params.motor):
            self._trip(Fault.SETPOINT_LIMIT, now)
            return
        self.state = BenchState.RUNNING
        self.inputs = phys.ShaftInputs(
            enabled=True,
            speed_mode=bool(signals["CmdDriveMode"]),
            drive_torque_nm=float(signals["CmdDriveTorque"]),
            drive_speed_rpm=float(signals["CmdDriveSpeed"]),
            load_torque_nm=float(signals["CmdLoadTorque"]),
        )


def _run_compiled(
    em: BenchEmulator, target: int, watchdog: bool, k: np.ndarray
) -> list[can.Message]:
    """``_run_to`` in compiled runs from one event to the next (a frame due, a limit, the
    watchdog), each event handled as ``_run_to`` handles it."""
    out: list[can.Message] = []
    while em._step < target:
        last = em._last_command_s
        watch = watchdog and em.state is BenchState.RUNNING and last is not None
        em.shaft, ran, event = kernels.advance(
            em.shaft, em.inputs, k, min(target, *em._next_due.values()) - em._step,
            watch=watch, start_s=em._start_s, step=em._step,
            last_command_s=0.0 if last is None else last, watchdog_s=em.config.watchdog_s,
        )  # fmt: skip
        em._step += ran
        if event == kernels.EVENT_WATCHDOG:
            em._trip(Fault.WATCHDOG, em.time_s)  # then that step, with torque off
            continue
        if event == kernels.EVENT_LIMIT:
            em._check_physics_limits(em.time_s)
        out.extend(em._due_frames())
    return out
