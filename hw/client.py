"""The bench client: the MiniHiL standing in for the in-wheel motor model (``Drivetrain``).

``BenchDrivetrain.exchange(command)`` turns the vehicle's demand into bench setpoints and the
bench's measurements back into vehicle quantities (``hw.scaling``):

* drive motor, torque control: the scaled torque demand of one in-wheel motor, limited to the
  Table 7 envelope at the present shaft speed;
* load motor, torque control: the scaled road load as the shaft feels it, including the
  part of the drive torque that on the vehicle accelerates the car (``hw.load_law`` says why
  and how). The command's ``road_load_nm``, scaled, is kept as ``bench_road_load_nm`` in
  ``latest_signals()`` to compare with.

The CAN side is ``hw.bench_link`` (real time) or ``hw.lockstep_link`` (lock step). In real
time the command goes out every 10 ms from its own thread whatever the caller does, and falls
back to zero torque with enable off when ``exchange`` has not been called for
``stale_command_s`` (Module II stopped, the link between the sites was lost, the run was
stopped); the client also commands zero torque after a CAN
error (a send or receive failure, bus-off, more than ``ERROR_FRAMES_PER_S`` error frames in a
second) or a bench fault and on ``close()``, and the bench's own watchdog covers the case where
this process dies. In lock step (``ClientConfig.lockstep``, the software bench in virtual time)
each ``exchange`` sends one command frame and returns the bench's answer to it: no threads, no
clock, the same run for the same seed. Faults and bus errors reach the caller as
``BenchError`` in plain words.

A status frame is taken only from the bench's ID with the right checksum, the next counter
(or the one after: one frame missed) and plausible physics (``hw.plausibility``: envelope, speed
rate, torques between zero and what this host commanded); every other frame is counted by
reason in ``health()["bad_frames"]`` and the last good value is held. Fault bits count only with
the FAULT state the bench sends with them. Frame rates, counters and the faults seen are
``hw.telemetry``; ``health()`` is its report.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can

from hw.bench_columns import signals_row
from hw.bench_link import BenchLink
from hw.bench_physics import DEFAULT_BENCH, BenchParams
from hw.bus import BusSpec, TrafficLog, open_bus
from hw.can_side import Setpoint
from hw.decoder import FrameDecoder, reported_faults
from hw.load_law import target_acceleration_radps2, torque_setpoints
from hw.lockstep_link import LOCKSTEP_ANSWER_TIMEOUT_S, LockstepLink
from hw.plausibility import StatusCheck, StatusLimits
from hw.protocol import (
    CMD,
    STATUS_COUNTER_STEP,
    STATUS_ELEC,
    STATUS_FRAMES,
    STATUS_MECH,
    BenchState,
    Fault,
    cycle_time_s,
    describe_faults,
)
from hw.scaling import BenchScaling
from hw.telemetry import BenchTelemetry
from sim.coupling import Drivetrain, DrivetrainCommand, DrivetrainState
from sim.errors import BenchError
from sim.units import RPM_PER_RADPS


@dataclass(frozen=True)
class ClientConfig:
    """Timing and control of the bench client."""

    status_timeout_s: float = 0.2
    """No status frame for this long means the bench is lost [s]."""
    connect_timeout_s: float = 5.0
    """How long ``start()`` waits for the bench to answer and leave the fault state [s]."""
    stale_command_s: float = 0.05
    """``exchange`` not called for this long: command zero torque and enable off [s]."""
    speed_follow_hz: float = 5.0
    """Bandwidth of the load motor's speed-follow term [Hz]."""
    wait_for_fresh_status: bool = True
    """``exchange`` waits for a status frame newer than the one it returned last, which paces
    a loop that has no clock of its own to the bench's 10 ms cycle. A loop paced by its own
    real-time clock (the Module II node) sets False: ``exchange`` then returns the newest
    measurement at once (at most one status cycle old) and never eats into the loop's budget.
    """
    lockstep: bool = False
    """Virtual time with the software bench in lock step (``hw.service --lockstep``): every
    ``exchange`` is one command frame and the status frames that answer it. A real bench (or
    a bench emulator on the wall clock) would not answer that way; ``hw.launch`` only sets it
    for the software bench it starts itself."""


DEFAULT_CLIENT = ClientConfig()


class BenchDrivetrain:
    """The MiniHiL over CAN, implementing ``sim.coupling.Drivetrain``."""

    def __init__(
        self,
        bus: can.BusABC,
        scaling: BenchScaling,
        config: ClientConfig = DEFAULT_CLIENT,
        *,
        spec: BusSpec | None = None,
        bench: BenchParams = DEFAULT_BENCH,
        log: TrafficLog | None = None,
        owns_bus: bool = False,
        clock: Callable[[], float] = time.monotonic,
        pump: Callable[[], None] | None = None,
    ) -> None:
        """``pump``: lock step with a bench in this process, called after each send."""
        self.scaling = scaling
        self.config = config
        self.spec = spec or BusSpec(interface=type(bus).__name__, channel=str(bus.channel_info))
        self._bench = bench
        self._clock = clock
        self.cycle_s = cycle_time_s(CMD)
        # A status frame counts only if its ID, checksum, counter (the next, or one missed)
        # and physics are right; the rest is counted, never recorded.
        self.check = StatusCheck(StatusLimits.from_bench(bench), bench)
        decoder = FrameDecoder(
            STATUS_FRAMES, max_counter_step=STATUS_COUNTER_STEP, check=self.check.check
        )
        self._telemetry = BenchTelemetry(decoder, self.cycle_s)
        self._link: BenchLink | LockstepLink
        shared = (bus, self.spec, self._telemetry, decoder)
        if config.lockstep:
            self._link = LockstepLink(*shared, log=log, owns_bus=owns_bus, clock=clock, pump=pump)
        else:
            self._link = BenchLink(
                *shared,
                stale_command_s=config.stale_command_s,
                log=log,
                owns_bus=owns_bus,
                clock=clock,
            )
        self._link.on_sent = self.check.command_sent
        self._started = False
        self._closed = False
        self._returned_seq = 0
        """``mech_seq`` of the measurement ``exchange`` returned last."""
        self._prev_target_radps: float | None = None
        self._road_load_bench_nm = 0.0

    # -- life cycle ---------------------------------------------------------------------

    @classmethod
    def open(
        cls,
        spec: BusSpec,
        scaling: BenchScaling,
        config: ClientConfig = DEFAULT_CLIENT,
        *,
        log_path: Path | str | None = None,
        bench: BenchParams = DEFAULT_BENCH,
        pump: Callable[[], None] | None = None,
        bus: can.BusABC | None = None,
    ) -> BenchDrivetrain:
        """Open ``spec``'s bus (or take ``bus``, open on it), connect to the bench (reset,
        standby) and return the client; it closes the bus."""
        bus = open_bus(spec) if bus is None else bus
        log = TrafficLog(log_path) if log_path is not None else None
        client = cls(
            bus, scaling, config, spec=spec, bench=bench, log=log, owns_bus=True, pump=pump
        )
        try:
            client.start()
        except BaseException:
            client.close()
            raise
        return client

    def start(self) -> None:
        """Start the threads, clear latched bench faults (reset) and wait for standby."""
        if self._started:
            return
        self._started = True
        self._telemetry.start(self._now())
        self._link.start()
        self.reset()

    def reset(self) -> None:
        """Clear the bench's latched faults (reset with enable off) and wait for standby.

        Raises ``BenchError`` if the bench does not answer or a fault's cause persists.
        """
        link = self._link
        with link.fresh:
            link.estop_latched = False
            link.setpoint = Setpoint(reset=True, time_s=math.inf)
        deadline = self._clock() + self.config.connect_timeout_s
        if isinstance(link, LockstepLink):
            link.exchange(deadline)
        with link.fresh:
            _wait_for_standby(link, deadline, self.config.connect_timeout_s, self._clock)
            link.setpoint = Setpoint()
            self._telemetry.forget_faults()
            self._returned_seq = link.mech_seq

    def close(self) -> None:
        """Command zero torque with enable off, stop the threads and release the bus."""
        if self._closed:
            return
        self._closed = True
        self._telemetry.safe_stop("close")
        self._link.stop()

    def __enter__(self) -> BenchDrivetrain:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the Drivetrain protocol --------------------------------------------------------

    def exchange(self, command: DrivetrainCommand) -> DrivetrainState:
        """Send the setpoints for ``command`` and return the bench's next measurement, scaled."""
        if not self._started or self._closed:
            raise BenchError(f"bench client on {self.spec.describe()} is not running")
        link = self._link
        deadline = self._clock() + self.config.status_timeout_s
        with link.fresh:
            link.raise_on_error()
            link.raise_on_fault()
            mech = link.latest.get(STATUS_MECH)
            speed_radps = (mech.signals["ShaftSpeed"] / RPM_PER_RADPS) if mech else 0.0
            link.setpoint = self._setpoint_for(command, speed_radps)
            if isinstance(link, LockstepLink):
                answered = link.exchange(self._clock() + LOCKSTEP_ANSWER_TIMEOUT_S)
            else:
                # Wait for a measurement this exchange has not returned yet (paces a loop that
                # runs faster than the bench's 10 ms status cycle), or, in a self-paced loop,
                # only when the newest one is more than two cycles old.
                mech_age = self._clock() - mech.time_s if mech else math.inf
                must_wait = self.config.wait_for_fresh_status or mech_age > self.cycle_s * 2
                if must_wait and not self.config.wait_for_fresh_status:
                    self._returned_seq = link.mech_seq  # too old to return: wait for a new one
                answered = not must_wait or link.wait_for_status(self._returned_seq, deadline)
            if not answered:
                link.setpoint = Setpoint(time_s=self._clock())
                self._telemetry.safe_stop("bench_lost")
                if isinstance(link, LockstepLink):
                    raise BenchError(
                        f"bench on {self.spec.describe()} lost: no answer to command frame "
                        f"{link.commands} (lock step)"
                    )
                raise BenchError(
                    f"bench on {self.spec.describe()} lost: no status frame for "
                    f"{self.config.status_timeout_s * 1000:.0f} ms"
                )
            link.raise_on_error()
            link.raise_on_fault()
            self._returned_seq = link.mech_seq
            mech = link.latest[STATUS_MECH]
            elec = link.latest.get(STATUS_ELEC)
        bench_torque = float(mech.signals["DriveTorque"])
        bench_power = float(elec.signals["DcPower"]) if elec else 0.0
        return DrivetrainState(
            wheel_torque_nm=self.scaling.wheel_torque_nm(bench_torque),
            electrical_power_w=self.scaling.vehicle_power_w(bench_power),
            motor_speed_rpm=self.scaling.motor_speed_rpm(float(mech.signals["ShaftSpeed"])),
        )

    def _now(self) -> float:
        """The client's time [s]: the bench's virtual time in lock step, else the clock."""
        link = self._link
        return link.virtual_s if isinstance(link, LockstepLink) else self._clock()

    def _setpoint_for(self, command: DrivetrainCommand, speed_radps: float) -> Setpoint:
        target = self.scaling.bench_speed_radps(command.wheel_speed_radps)
        interval = command.interval_s if command.interval_s > 0 else self.cycle_s
        accel = target_acceleration_radps2(self._prev_target_radps, target, interval)
        self._prev_target_radps = target
        self._road_load_bench_nm = self.scaling.bench_torque_nm(command.road_load_nm)
        # The setpoint holds one command cycle (lock step), or until the sender's next slot and
        # the cycle after it (real time); the envelope is the one of the fastest shaft in it.
        hold = self.cycle_s if self.config.lockstep else 2 * self.cycle_s
        setpoints = torque_setpoints(
            self.scaling.bench_torque_nm(command.wheel_torque_nm),
            speed_radps,
            target,
            accel,
            self._bench,
            self.config.speed_follow_hz,
            hold_s=hold,
        )
        if setpoints.limited:
            self._telemetry.setpoint_limited()
        return Setpoint(
            drive_torque_nm=setpoints.drive_torque_nm,
            load_torque_nm=setpoints.load_torque_nm,
            enable=True,
            time_s=self._clock(),
        )

    def estop(self) -> None:
        """Command an emergency stop (the bench latches it until a reset)."""
        link = self._link
        with link.fresh:
            link.estop_latched = True  # latched here too: later exchanges must not undo it
        self._telemetry.safe_stop("estop")
        if isinstance(link, LockstepLink) and not link.errors:
            link.exchange(self._clock() + self.config.status_timeout_s)  # at once, not later

    # -- measurements and health --------------------------------------------------------

    def latest_signals(self) -> dict[str, float]:
        """The newest bench measurements with units (for ``signals.parquet``)."""
        with self._link.fresh:
            latest = dict(self._link.latest)
            setpoint = self._link.setpoint
        return signals_row(latest, setpoint, self._road_load_bench_nm)

    def health(self) -> dict[str, Any]:
        """Bench health for ``run.json``: frame rates, missed frames, faults, errors."""
        with self._link.fresh:
            latest = dict(self._link.latest)
            errors = list(self._link.errors)
        health = self._telemetry.health(
            now_s=self._now(),
            bus=self.spec.as_dict(),
            latest=latest,
            errors=errors,
            scaling=self.scaling.as_dict(),
        )
        # Lock step: rates and periods are in the bench's virtual time.
        return {**health, "timing": "lockstep" if self.config.lockstep else "realtime"}


def _wait_for_standby(
    link: BenchLink | LockstepLink,
    deadline: float,
    connect_timeout_s: float,
    clock: Callable[[], float],
) -> None:
    """With ``link.fresh`` held: wait until the bench reports standby without faults after a
    reset; ``BenchError`` when it does not answer or stays in fault by ``deadline``."""
    while True:
        link.raise_on_error()
        mech = link.latest.get(STATUS_MECH)
        elec = link.latest.get(STATUS_ELEC)
        if (
            mech is not None
            and elec is not None
            and mech.signals["BenchState"] != BenchState.FAULT
            and reported_faults(elec) == Fault.NONE
        ):
            return
        left = deadline - clock()
        if left <= 0:
            if mech is None:
                raise BenchError(
                    f"bench on {link.spec.describe()} does not answer: no status frame "
                    f"within {connect_timeout_s:g} s"
                )
            faults = reported_faults(elec) if elec else Fault.NONE
            raise BenchError(
                f"bench on {link.spec.describe()} stays in fault after reset: "
                f"{describe_faults(faults)}"
            )
        if isinstance(link, LockstepLink):
            link.exchange(clock() + left)  # the reset frame, and its answer
        else:
            link.fresh.wait(timeout=min(left, 0.05))


def _is_a_drivetrain(client: BenchDrivetrain) -> Drivetrain:
    """Never called: makes mypy check ``BenchDrivetrain`` against the ``Drivetrain`` protocol."""
    return client
