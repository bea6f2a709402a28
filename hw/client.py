"""The bench client: the MiniHiL standing in for the in-wheel motor model (``Drivetrain``).

``BenchDrivetrain.exchange(command)`` turns the vehicle's demand into bench setpoints and the
bench's measurements back into vehicle quantities (``hw.scaling``):

* drive motor, torque control: the scaled torque demand of one in-wheel motor, limited to the
  Table 7 envelope at the present shaft speed;
* load motor, torque control: the scaled road load as the shaft feels it, including the
  part of the drive torque that on the vehicle accelerates the car (``hw.load_law`` says why
  and how). The command's ``road_load_nm``, scaled, is kept as ``bench_road_load_nm`` in
  ``latest_signals()`` to compare with.

A background thread sends the command frame every cycle (10 ms, from the DBC) with the rolling
counter and checksum, whatever the caller does. It sends zero torque with enable off when
``exchange`` has not been called for ``stale_command_s`` (Module II stopped, the link between
the sites was lost, the run was stopped), after a CAN error or a bench fault, and on
``close()``; the bench's own watchdog covers the case where this process dies.
Faults and bus errors reach the caller as ``BenchError`` in plain words.
"""

from __future__ import annotations

import math
import threading
import time
from array import array
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can

from hw.bench_physics import DEFAULT_BENCH, RPM_PER_RADPS, BenchParams
from hw.bus import BusSpec, TrafficLog, open_bus
from hw.load_law import target_acceleration_radps2, torque_setpoints
from hw.protocol import (
    CMD,
    FAULT_SIGNALS,
    STATUS_ELEC,
    STATUS_FRAMES,
    STATUS_MECH,
    STATUS_THERM,
    BenchState,
    Decoded,
    Fault,
    FrameDecoder,
    FrameEncoder,
    cycle_time_s,
    describe_faults,
    fault_names,
)
from hw.scaling import BenchScaling
from sim.coupling import Drivetrain, DrivetrainCommand, DrivetrainState
from sim.errors import BenchError

CAN_ERR_BUSOFF = 0x40
"""Bus-off class bit in the ID of a SocketCAN error frame (linux/can/error.h)."""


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


DEFAULT_CLIENT = ClientConfig()


@dataclass
class _Setpoint:
    drive_torque_nm: float = 0.0
    load_torque_nm: float = 0.0
    enable: bool = False
    reset: bool = False
    estop: bool = False
    time_s: float = -math.inf


def _percentiles(values: array[float]) -> tuple[float | None, float | None]:
    """(p50, p99) with linear interpolation, in plain Python: numpy's first ``percentile``
    call takes about 0.1 s of lazy set-up with the GIL held, long enough to starve the sender
    thread into the bench's watchdog."""
    if len(values) == 0:
        return None, None
    data = sorted(values)

    def pick(q: float) -> float:
        pos = q * (len(data) - 1)
        lo = math.floor(pos)
        hi = min(lo + 1, len(data) - 1)
        return data[lo] + (data[hi] - data[lo]) * (pos - lo)

    return pick(0.50), pick(0.99)


def _rate(count: int, first_s: float | None, last_s: float | None) -> float:
    """Frames per second between the first and the last of ``count`` frames [Hz]."""
    if count < 2 or first_s is None or last_s is None or last_s <= first_s:
        return 0.0
    return (count - 1) / (last_s - first_s)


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
    ) -> None:
        self._bus = bus
        self.scaling = scaling
        self.config = config
        self.spec = spec or BusSpec(interface=type(bus).__name__, channel=str(bus.channel_info))
        self._bench = bench
        self._log = log
        self._owns_bus = owns_bus
        self._clock = clock
        self.cycle_s = cycle_time_s(CMD)
        self._encoder = FrameEncoder()
        self._decoder = FrameDecoder(STATUS_FRAMES)
        self._lock = threading.Lock()
        self._fresh = threading.Condition(self._lock)
        self._setpoint = _Setpoint()
        self._latest: dict[str, Decoded] = {}
        self._mech_seq = 0
        self._returned_seq = 0
        self._faults_seen = Fault.NONE
        self._fault_events: list[tuple[float, Fault]] = []
        self._errors: list[str] = []
        self._error_frames = 0
        self._stop = threading.Event()
        self._estop = False
        self._started = False
        self._closed = False
        self._sent = 0
        self._late_cycles = 0
        self._limited = 0
        self._safe_stops: dict[str, int] = {}
        self._tx_periods: array[float] = array("d")
        self._rx_periods: dict[str, array[float]] = {n: array("d") for n in STATUS_FRAMES}
        self._rx_last: dict[str, float] = {}
        self._t_start: float | None = None
        self._prev_target_radps: float | None = None
        self._road_load_bench_nm = 0.0
        self._threads: list[threading.Thread] = []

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
    ) -> BenchDrivetrain:
        """Open ``spec``'s bus, connect to the bench (reset, standby) and return the client."""
        bus = open_bus(spec)
        log = TrafficLog(log_path) if log_path is not None else None
        client = cls(bus, scaling, config, spec=spec, bench=bench, log=log, owns_bus=True)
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
        self._t_start = self._clock()
        for target, name in ((self._rx_loop, "bench-rx"), (self._tx_loop, "bench-tx")):
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)
        self.reset()

    def reset(self) -> None:
        """Clear the bench's latched faults (reset with enable off) and wait for standby.

        Raises ``BenchError`` if the bench does not answer or a fault's cause persists.
        """
        with self._lock:
            self._estop = False
            self._setpoint = _Setpoint(reset=True, time_s=math.inf)
        deadline = self._clock() + self.config.connect_timeout_s
        with self._fresh:
            while True:
                self._raise_bus_error()
                mech = self._latest.get(STATUS_MECH)
                elec = self._latest.get(STATUS_ELEC)
                if (
                    mech is not None
                    and elec is not None
                    and mech.signals["BenchState"] != BenchState.FAULT
                    and self._faults_of(elec) == Fault.NONE
                ):
                    break
                left = deadline - self._clock()
                if left <= 0:
                    if mech is None:
                        raise BenchError(
                            f"bench on {self.spec.describe()} does not answer: no status frame "
                            f"within {self.config.connect_timeout_s:g} s"
                        )
                    faults = self._faults_of(elec) if elec else Fault.NONE
                    raise BenchError(
                        f"bench on {self.spec.describe()} stays in fault after reset: "
                        f"{describe_faults(faults)}"
                    )
                self._fresh.wait(timeout=min(left, 0.05))
            self._setpoint = _Setpoint()
            self._faults_seen = Fault.NONE
            self._fault_events.clear()
            self._returned_seq = self._mech_seq

    def close(self) -> None:
        """Command zero torque with enable off, stop the threads and release the bus."""
        if self._closed:
            return
        self._closed = True
        self._count_safe_stop("close")
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=1.0)
        # The sender is gone: send the safe command a few times from here so that the bench
        # goes to standby now rather than through its watchdog.
        for _ in range(3):
            try:
                self._send(_Setpoint())
            except BenchError:
                break
            time.sleep(self.cycle_s)
        if self._log is not None:
            self._log.close()
        if self._owns_bus:
            try:
                self._bus.shutdown()
            except Exception as err:  # the bus may already be broken; closing must not fail
                self._errors.append(f"shutdown: {err}")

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
        deadline = self._clock() + self.config.status_timeout_s
        with self._fresh:
            self._raise_bus_error()
            self._raise_fault()
            mech = self._latest.get(STATUS_MECH)
            speed_radps = (mech.signals["ShaftSpeed"] / RPM_PER_RADPS) if mech else 0.0
            self._setpoint = self._setpoints_for(command, speed_radps)
            # Wait for a measurement this exchange has not returned yet (paces a loop that
            # runs faster than the bench's 10 ms status cycle), or, in a self-paced loop, only
            # when the newest one is more than two cycles old.
            mech_age = self._clock() - mech.time_s if mech else math.inf
            must_wait = self.config.wait_for_fresh_status or mech_age > self.cycle_s * 2
            if must_wait and not self.config.wait_for_fresh_status:
                self._returned_seq = self._mech_seq  # too old to return: wait for a new one
            while must_wait and self._mech_seq <= self._returned_seq:
                left = deadline - self._clock()
                if left <= 0:
                    self._setpoint = _Setpoint(time_s=self._clock())
                    self._count_safe_stop("bench_lost")
                    raise BenchError(
                        f"bench on {self.spec.describe()} lost: no status frame for "
                        f"{self.config.status_timeout_s * 1000:.0f} ms"
                    )
                self._fresh.wait(timeout=left)
                self._raise_bus_error()
            self._raise_fault()
            self._returned_seq = self._mech_seq
            mech = self._latest[STATUS_MECH]
            elec = self._latest.get(STATUS_ELEC)
        bench_torque = float(mech.signals["DriveTorque"])
        bench_power = float(elec.signals["DcPower"]) if elec else 0.0
        return DrivetrainState(
            wheel_torque_nm=self.scaling.wheel_torque_nm(bench_torque),
            electrical_power_w=self.scaling.vehicle_power_w(bench_power),
            motor_speed_rpm=self.scaling.motor_speed_rpm(float(mech.signals["ShaftSpeed"])),
        )

    def _setpoints_for(self, command: DrivetrainCommand, speed_radps: float) -> _Setpoint:
        target = self.scaling.bench_speed_radps(command.wheel_speed_radps)
        interval = command.interval_s if command.interval_s > 0 else self.cycle_s
        accel = target_acceleration_radps2(self._prev_target_radps, target, interval)
        self._prev_target_radps = target
        self._road_load_bench_nm = self.scaling.bench_torque_nm(command.road_load_nm)
        setpoints = torque_setpoints(
            self.scaling.bench_torque_nm(command.wheel_torque_nm),
            speed_radps,
            target,
            accel,
            self._bench,
            self.config.speed_follow_hz,
        )
        if setpoints.limited:
            self._limited += 1
        return _Setpoint(
            drive_torque_nm=setpoints.drive_torque_nm,
            load_torque_nm=setpoints.load_torque_nm,
            enable=True,
            time_s=self._clock(),
        )

    def estop(self) -> None:
        """Command an emergency stop (the bench latches it until a reset)."""
        with self._lock:
            self._estop = True  # latched here too: later exchanges must not undo it
        self._count_safe_stop("estop")

    # -- faults and errors --------------------------------------------------------------

    @staticmethod
    def _faults_of(elec: Decoded) -> Fault:
        bits = Fault.NONE
        for bit, sig in FAULT_SIGNALS.items():
            if elec.signals.get(sig):
                bits |= bit
        return bits

    def _raise_fault(self) -> None:
        mech = self._latest.get(STATUS_MECH)
        elec = self._latest.get(STATUS_ELEC)
        faults = self._faults_of(elec) if elec else Fault.NONE
        if faults or (mech is not None and mech.signals["BenchState"] == BenchState.FAULT):
            self._setpoint = _Setpoint(time_s=self._clock())
            raise BenchError(
                f"bench on {self.spec.describe()} in safe state (zero torque): "
                f"{describe_faults(faults) if faults else 'fault, cause not reported yet'}"
            )

    def _raise_bus_error(self) -> None:
        if self._errors:
            raise BenchError(f"{self.spec.describe()}: {self._errors[0]}")

    def _count_safe_stop(self, why: str) -> None:
        self._safe_stops[why] = self._safe_stops.get(why, 0) + 1

    def _record_error(self, text: str) -> None:
        with self._fresh:
            if not self._errors:
                self._count_safe_stop("can_error")
            self._errors.append(text)
            self._setpoint = _Setpoint(time_s=math.inf)
            self._fresh.notify_all()

    # -- threads ------------------------------------------------------------------------

    def _send(self, setpoint: _Setpoint) -> None:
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
        self._sent += 1
        if self._log is not None:
            self._log.log(msg)

    def _tx_loop(self) -> None:
        period = self.cycle_s
        start = time.monotonic()
        k = 0
        last_sent: float | None = None
        while not self._stop.is_set():
            now = self._clock()
            with self._lock:
                setpoint = self._setpoint
                if setpoint.enable and now - setpoint.time_s > self.config.stale_command_s:
                    # The caller stopped exchanging: Module II or the site link is gone.
                    self._setpoint = setpoint = _Setpoint(time_s=now)
                    self._count_safe_stop("stale_command")
                if self._estop:
                    setpoint = _Setpoint(estop=True)
            try:
                self._send(setpoint)
            except BenchError as err:
                self._record_error(str(err))
                return
            t = time.monotonic()
            if last_sent is not None:
                self._tx_periods.append(t - last_sent)
            last_sent = t
            k += 1
            deadline = start + k * period
            wait = deadline - time.monotonic()
            if wait < 0:
                # Late by more than a cycle: keep the grid, skip the missed slots.
                missed = math.floor(-wait / period)
                self._late_cycles += missed
                k += missed
                wait = start + k * period - time.monotonic()
            if wait > 0:
                self._stop.wait(wait)

    def _rx_loop(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self._bus.recv(timeout=0.02)
            except Exception as err:  # drivers raise CanError, OSError or their own types
                if not self._stop.is_set():
                    self._record_error(f"receive failed: {err}")
                return
            if msg is None:
                continue
            now = self._clock()
            if self._log is not None:
                self._log.log(msg)
            if msg.is_error_frame:
                self._error_frames += 1
                if msg.arbitration_id & CAN_ERR_BUSOFF:
                    self._record_error("bus off (CAN controller stopped after too many errors)")
                    return
                continue
            decoded = self._decoder.decode(msg, now)
            if decoded is None:
                continue
            last = self._rx_last.get(decoded.frame)
            if last is not None:
                self._rx_periods[decoded.frame].append(now - last)
            self._rx_last[decoded.frame] = now
            with self._fresh:
                self._latest[decoded.frame] = decoded
                if decoded.frame == STATUS_ELEC:
                    bits = self._faults_of(decoded)
                    if bits & ~self._faults_seen:
                        self._fault_events.append((now - (self._t_start or now), bits))
                    self._faults_seen |= bits
                if decoded.frame == STATUS_MECH:
                    self._mech_seq += 1
                    self._fresh.notify_all()

    # -- health -------------------------------------------------------------------------

    def latest_signals(self) -> dict[str, float]:
        """The newest bench measurements with units (for ``signals.parquet``)."""
        with self._lock:
            mech = self._latest.get(STATUS_MECH)
            elec = self._latest.get(STATUS_ELEC)
            therm = self._latest.get(STATUS_THERM)
            sp = self._setpoint
        out: dict[str, float] = {
            "bench_drive_torque_cmd_nm": sp.drive_torque_nm,
            "bench_load_torque_cmd_nm": sp.load_torque_nm,
            "bench_road_load_nm": self._road_load_bench_nm,
        }
        if mech:
            out["bench_shaft_speed_rpm"] = float(mech.signals["ShaftSpeed"])
            out["bench_drive_torque_nm"] = float(mech.signals["DriveTorque"])
            out["bench_load_torque_nm"] = float(mech.signals["LoadTorque"])
        if elec:
            out["bench_phase_current_a"] = float(elec.signals["PhaseCurrent"])
            out["bench_dc_power_w"] = float(elec.signals["DcPower"])
        if therm:
            out["bench_drive_winding_c"] = float(therm.signals["DriveWindingTemp"])
            out["bench_load_winding_c"] = float(therm.signals["LoadWindingTemp"])
        return out

    def health(self) -> dict[str, Any]:
        """Bench health for ``run.json``: frame rates, missed frames, faults, errors.

        Copies under the lock and computes outside it: the sender thread takes the same lock
        every cycle, and a slow ``health()`` once starved it into the bench's watchdog.
        """
        with self._lock:
            elapsed = (self._clock() - self._t_start) if self._t_start is not None else 0.0
            tx_periods = array("d", self._tx_periods)
            rx_periods = {name: array("d", a) for name, a in self._rx_periods.items()}
            stats = {name: self._decoder.stats[name].as_dict() for name in STATUS_FRAMES}
            times = {
                name: (
                    self._decoder.stats[name].first_time_s,
                    self._decoder.stats[name].last_time_s,
                )
                for name in STATUS_FRAMES
            }
            mech = self._latest.get(STATUS_MECH)
            elec = self._latest.get(STATUS_ELEC)
            faults_seen = self._faults_seen
            fault_events = list(self._fault_events)
            counters = (self._sent, self._late_cycles, self._limited, self._error_frames)
            safe_stops = dict(self._safe_stops)
            errors = list(self._errors)
            rejected = self._decoder.rejected_total()
        sent, late, limited, error_frames = counters
        tx50, tx99 = _percentiles(tx_periods)
        status: dict[str, Any] = {}
        for name in STATUS_FRAMES:
            p50, p99 = _percentiles(rx_periods[name])
            status[name] = {
                **stats[name],
                "nominal_hz": 1.0 / cycle_time_s(name),
                "rate_hz": _rate(stats[name]["accepted"], *times[name]),
                "period_p50_s": p50,
                "period_p99_s": p99,
            }
        faults_now = self._faults_of(elec) if elec else Fault.NONE
        return {
            "bus": self.spec.as_dict(),
            "elapsed_s": elapsed,
            "command": {
                "sent": sent,
                "nominal_hz": 1.0 / self.cycle_s,
                "rate_hz": _rate(len(tx_periods) + 1, 0.0, sum(tx_periods)),
                "period_p50_s": tx50,
                "period_p99_s": tx99,
                "late_cycles": late,
                "limited": limited,
            },
            "status": status,
            "missed_frames": sum(s["missed"] for s in status.values()),
            "rejected_frames": rejected,
            "error_frames": error_frames,
            "bench_state": (
                BenchState(int(mech.signals["BenchState"])).name.lower() if mech else None
            ),
            "faults_now": fault_names(faults_now),
            "faults_seen": fault_names(faults_seen),
            "fault_text": describe_faults(faults_seen),
            "fault_events": [
                {"time_s": round(t, 3), "faults": fault_names(bits)} for t, bits in fault_events
            ],
            "safe_stops": safe_stops,
            "errors": errors,
            "scaling": self.scaling.as_dict(),
        }


def _is_a_drivetrain(client: BenchDrivetrain) -> Drivetrain:
    """Never called: makes mypy check ``BenchDrivetrain`` against the ``Drivetrain`` protocol."""
    return client
