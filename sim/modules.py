"""Module I and Module II: the two halves of the powertrain, joined only by coupling signals.

Module I (site A): driver, ECU, energy management, fuel cell, battery. Module II (site B):
drivetrain (the in-wheel motor model, or the MiniHiL bench through the same protocol) and the
vehicle. They exchange ``TorqueDemand`` and ``VehicleFeedback`` every ``EXCHANGE_DT``; between
exchanges each integrates its own plant at ``MODEL_DT`` with the last received signals held.

Exchange ``k`` covers [k·EXCHANGE_DT, (k+1)·EXCHANGE_DT). ``advance`` records the sample at
the start of the interval (``sample()`` / ``signals()`` return it) and integrates to its end.
Time is always ``k · EXCHANGE_DT`` from the integer exchange count, never a running sum.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from sim import driver, ecu, ems, fuelcell, motor, powersources, vehicle
from sim.coupling import (
    Drivetrain,
    DrivetrainCommand,
    DrivetrainState,
    TorqueDemand,
    VehicleFeedback,
)
from sim.cycles import DriveCycle
from sim.params import Preset, pack, unpack
from sim.units import EXCHANGE_DT, MODEL_DT, RPM_PER_RADPS, STEPS_PER_EXCHANGE


@njit(cache=True)
def _motor_operate(torque_cmd: float, omega: float, packed: np.ndarray) -> tuple[float, float]:
    return motor.operate(torque_cmd, omega, unpack(packed)[1])


@njit(cache=True)
def _road_load(v: float, packed: np.ndarray) -> float:
    return vehicle.road_load(v, unpack(packed)[0])


@njit(cache=True)
def _vehicle_advance(y: np.ndarray, drive_nm: float, brake_n: float, packed: np.ndarray) -> None:
    vehicle.advance(y, drive_nm, brake_n, unpack(packed)[0], MODEL_DT, STEPS_PER_EXCHANGE)


# Module II's accumulators (``ModuleII._acc``): last motor power and the two energy integrals.
_POWER_W, _MOTOR_ENERGY_J, _MOTOR_MECH_J = range(3)


@njit(cache=True)
def _module_ii_model_exchange(
    y: np.ndarray,
    acc: np.ndarray,
    row: np.ndarray,
    wheel_torque_nm: float,
    brake_force_n: float,
    packed: np.ndarray,
) -> None:
    """One exchange of Module II with the motor model as its drivetrain, in one compiled call.

    The same operations in the same order as ``ModuleII.advance`` on ``ModelDrivetrain``
    (results identical to the last bit); writes the sample into ``row`` (``ModuleII.SIGNALS``
    order) and updates ``acc`` (``_POWER_W``, ``_MOTOR_ENERGY_J``, ``_MOTOR_MECH_J``).
    """
    veh, mot, _, _, _, _ = unpack(packed)
    v = y[0]
    omega = v / veh.tyre_radius_m
    road = vehicle.road_load(v, veh)
    # ModelDrivetrain.exchange
    omega_m = omega * veh.gear_ratio
    torque, power = motor.operate(wheel_torque_nm / (veh.gear_ratio * mot.n_motors), omega_m, mot)
    wheel_torque = torque * mot.n_motors * veh.gear_ratio
    electrical = mot.n_motors * power
    acc[_POWER_W] = electrical
    row[0], row[1], row[2] = v, y[1], wheel_torque / veh.gear_ratio
    row[3], row[4], row[5] = omega_m * motor.RPM_PER_RADPS, electrical, road
    acc[_MOTOR_ENERGY_J] += electrical * EXCHANGE_DT
    acc[_MOTOR_MECH_J] += wheel_torque * omega * EXCHANGE_DT
    vehicle.advance(y, wheel_torque, brake_force_n, veh, MODEL_DT, STEPS_PER_EXCHANGE)


class ModelDrivetrain:
    """The four in-wheel motors as a quasi-steady model (implements ``Drivetrain``)."""

    def __init__(self, preset: Preset) -> None:
        self.motor = preset.motor
        self.gear_ratio = preset.vehicle.gear_ratio
        self._packed = pack(preset)

    def exchange(self, command: DrivetrainCommand) -> DrivetrainState:
        p = self.motor
        omega = command.wheel_speed_radps * self.gear_ratio
        torque, power = _motor_operate(
            command.wheel_torque_nm / (self.gear_ratio * p.n_motors), omega, self._packed
        )
        return DrivetrainState(
            wheel_torque_nm=torque * p.n_motors * self.gear_ratio,
            electrical_power_w=p.n_motors * power,
            motor_speed_rpm=omega * RPM_PER_RADPS,
        )

    def close(self) -> None:
        """A model has nothing to make safe."""


@njit(cache=True)
def _module_i_exchange(
    y: np.ndarray,
    ctrl: np.ndarray,
    row: np.ndarray,
    v_ref: float,
    a_ref: float,
    v: float,
    motor_power_w: float,
    packed: np.ndarray,
) -> tuple[float, float]:
    """One exchange of Module I: controllers at the start, then the plant over the interval.

    One compiled call per exchange, parameters as one packed vector (``sim.params.pack``):
    each call from Python costs far more than the work, and this runs 180,001 times per
    cycle. Writes the sample into ``row`` (``ModuleI.SIGNALS`` order) and returns
    (drive torque, brake force).
    """
    veh, mot, fc, bat, drv, em = unpack(packed)
    force, ctrl[0] = driver.force_demand(v_ref, a_ref, v, ctrl[0], EXCHANGE_DT, drv, veh)
    bus_demand = motor_power_w + em.auxiliary_power_w
    i_fc, u_fc, p_fc, i_b, u_b, p_b = powersources.outputs(y, bus_demand, fc, bat)
    drive, brake = ecu.command(
        force, v, u_b, fc.dcdc_efficiency * p_fc, em.auxiliary_power_w, veh, mot, bat
    )
    soc = y[powersources.SOC]
    target = ems.fuel_cell_target(bus_demand, soc, em, fc)
    row[0], row[1], row[2], row[3] = v_ref, drive, brake, bus_demand
    row[4], row[5], row[6], row[7] = p_fc, target, i_fc, u_fc
    row[8] = u_fc / fc.cells / fuelcell.LHV_VOLTAGE_V if i_fc > 0.0 else 0.0
    row[9], row[10], row[11], row[12] = y[powersources.H2_G], p_b, i_b, u_b
    row[13], row[14] = soc * 100.0, y[powersources.TEMP_C]
    powersources.advance(y, bus_demand, target, fc, bat, MODEL_DT, STEPS_PER_EXCHANGE)
    ctrl[1] += motor_power_w * EXCHANGE_DT
    return drive, brake


@njit(cache=True)
def _direct_exchanges(
    y1: np.ndarray,
    ctrl: np.ndarray,
    row1: np.ndarray,
    v_ref: np.ndarray,
    a_ref: np.ndarray,
    k1: int,
    y2: np.ndarray,
    acc2: np.ndarray,
    row2: np.ndarray,
    data: np.ndarray,
    start: int,
    stop: int,
    packed1: np.ndarray,
    packed2: np.ndarray,
) -> None:
    """Exchanges ``start..stop-1`` of Module I and Module II (motor model) coupled directly.

    What ``ModuleI.advance`` and ``ModuleII.advance`` do per exchange, in one compiled call
    for a whole batch: Module I gets Module II's last feedback, Module II its torque demand.
    Row ``k`` of ``data`` gets both samples after column 0 (``link.direct.SIGNALS`` order);
    Module I's exchange count starts at ``k1``.
    """
    last = len(v_ref) - 1
    n1 = len(row1)
    n2 = len(row2)
    for k in range(start, stop):
        i = min(k1 + k - start, last)
        drive, brake = _module_i_exchange(
            y1, ctrl, row1, v_ref[i], a_ref[i], y2[0], acc2[_POWER_W], packed1
        )
        _module_ii_model_exchange(y2, acc2, row2, drive, brake, packed2)
        for j in range(n1):
            data[k, 1 + j] = row1[j]
        for j in range(n2):
            data[k, 1 + n1 + j] = row2[j]


@njit(cache=True)
def _module_i_exchanges(
    y: np.ndarray,
    ctrl: np.ndarray,
    row: np.ndarray,
    v_ref: np.ndarray,
    a_ref: np.ndarray,
    k0: int,
    speed: np.ndarray,
    motor_power: np.ndarray,
    drive_out: np.ndarray,
    brake_out: np.ndarray,
    rows: np.ndarray,
    packed: np.ndarray,
) -> None:
    """``len(speed)`` exchanges of Module I from exchange ``k0``, one feedback each."""
    last = len(v_ref) - 1
    for j in range(len(speed)):
        i = min(k0 + j, last)
        drive_out[j], brake_out[j] = _module_i_exchange(
            y, ctrl, row, v_ref[i], a_ref[i], speed[j], motor_power[j], packed
        )
        rows[j, :] = row


@njit(cache=True)
def _module_ii_model_exchanges(
    y: np.ndarray,
    acc: np.ndarray,
    row: np.ndarray,
    torque: np.ndarray,
    brake: np.ndarray,
    speed_out: np.ndarray,
    power_out: np.ndarray,
    rows: np.ndarray,
    packed: np.ndarray,
) -> None:
    """``len(torque)`` exchanges of Module II (motor model), one demand each."""
    for j in range(len(torque)):
        _module_ii_model_exchange(y, acc, row, torque[j], brake[j], packed)
        speed_out[j], power_out[j] = y[0], acc[_POWER_W]
        rows[j, :] = row


class ModuleI:
    """Driver, ECU, EMS, fuel cell and battery."""

    SIGNALS = (
        "vehicle_speed_ref_mps",
        "torque_demand_nm",
        "brake_force_n",
        "bus_demand_w",
        "fc_power_w",
        "fc_power_target_w",
        "fc_current_a",
        "fc_voltage_v",
        "fc_efficiency",
        "h2_consumed_g",
        "battery_power_w",
        "battery_current_a",
        "battery_voltage_v",
        "battery_soc_pct",
        "battery_temp_c",
    )

    def __init__(self, preset: Preset, cycle: DriveCycle, duration_s: float | None = None) -> None:
        self.preset = preset
        self.cycle = cycle
        duration = cycle.duration_s if duration_s is None else duration_s
        times = np.arange(round(duration / EXCHANGE_DT) + 2) * EXCHANGE_DT
        self._v_ref = cycle.speed_at(times)
        self._a_ref = cycle.accel_at(times)
        self._a_ref[times >= cycle.duration_s] = 0.0
        self.k = 0
        self.y = powersources.initial_state(preset.fuel_cell, preset.battery)
        self._ctrl = np.zeros(2)  # driver integral [m], motor energy drawn from the bus [J]
        self._row = np.zeros(len(self.SIGNALS))
        self._params = pack(preset)

    @property
    def time_s(self) -> float:
        return self.k * EXCHANGE_DT

    def advance(self, feedback: VehicleFeedback) -> TorqueDemand:
        k = min(self.k, len(self._v_ref) - 1)
        drive, brake = _module_i_exchange(
            self.y,
            self._ctrl,
            self._row,
            self._v_ref[k],
            self._a_ref[k],
            feedback.vehicle_speed_mps,
            feedback.motor_power_w,
            self._params,
        )
        self.k += 1
        return TorqueDemand(wheel_torque_nm=drive, brake_force_n=brake)

    def advance_many(
        self, speed_mps: np.ndarray, motor_power_w: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``len(speed_mps)`` exchanges in one compiled call, one feedback per exchange.

        The same as calling ``advance`` with ``VehicleFeedback(speed_mps[j],
        motor_power_w[j])`` for each j, to the last bit; returns the torque demands, the
        brake forces and the samples (one row per exchange, ``SIGNALS`` order). For a node
        that has the peer's feedback for several exchanges at once (accelerated mode).
        """
        speed = np.ascontiguousarray(speed_mps, dtype=np.float64)
        power = np.ascontiguousarray(motor_power_w, dtype=np.float64)
        n = len(speed)
        drive, brake = np.empty(n), np.empty(n)
        rows = np.empty((n, len(self.SIGNALS)))
        if n:
            _module_i_exchanges(
                self.y,
                self._ctrl,
                self._row,
                self._v_ref,
                self._a_ref,
                self.k,
                speed,
                power,
                drive,
                brake,
                rows,
                self._params,
            )
        self.k += n
        return drive, brake, rows

    def sample(self) -> np.ndarray:
        """The last recorded sample, in ``SIGNALS`` order (a view: copy to keep it)."""
        return self._row

    def signals(self) -> dict[str, float]:
        return dict(zip(self.SIGNALS, self._row.tolist(), strict=True))

    def energy(self) -> dict[str, float]:
        """Energy integrals since the start [J] (for the run's energy balance)."""
        y, p = self.y, self.preset
        e_fc = float(y[powersources.E_FC_J])
        return {
            "fc_stack_j": e_fc,
            "battery_j": float(y[powersources.E_BATT_J]),
            "dcdc_loss_j": (1.0 - p.fuel_cell.dcdc_efficiency) * e_fc,
            "auxiliary_j": p.ems.auxiliary_power_w * self.time_s,
            "unmet_j": float(y[powersources.E_UNMET_J]),
            "motor_bus_j": float(self._ctrl[1]),
            "h2_g": float(y[powersources.H2_G]),
        }


class ModuleII:
    """The drivetrain (model or bench) and the vehicle's longitudinal dynamics."""

    SIGNALS = (
        "vehicle_speed_mps",
        "distance_m",
        "motor_torque_nm",
        "motor_speed_rpm",
        "motor_power_w",
        "road_load_n",
    )

    def __init__(self, preset: Preset, drivetrain: Drivetrain | None = None) -> None:
        self.preset = preset
        self.drivetrain: Drivetrain = drivetrain or ModelDrivetrain(preset)
        self._packed = pack(preset)
        self.k = 0
        self.y = np.zeros(5)  # v, x, W_traction, W_road, W_brake (see sim.vehicle.advance)
        self._acc = np.zeros(3)  # last motor power, motor energy drawn, mechanical energy
        self._row = np.zeros(len(self.SIGNALS))

    @property
    def time_s(self) -> float:
        return self.k * EXCHANGE_DT

    @property
    def has_model_drivetrain(self) -> bool:
        """The drivetrain is the motor model: an exchange is one compiled call."""
        return type(self.drivetrain) is ModelDrivetrain

    def feedback(self) -> VehicleFeedback:
        return VehicleFeedback(
            vehicle_speed_mps=float(self.y[0]), motor_power_w=float(self._acc[_POWER_W])
        )

    def advance(self, demand: TorqueDemand) -> VehicleFeedback:
        if self.has_model_drivetrain:
            _module_ii_model_exchange(
                self.y,
                self._acc,
                self._row,
                demand.wheel_torque_nm,
                demand.brake_force_n,
                self._packed,
            )
            self.k += 1
            return self.feedback()
        veh = self.preset.vehicle
        v = float(self.y[0])
        omega = v / veh.tyre_radius_m
        road = _road_load(v, self._packed)
        state = self.drivetrain.exchange(
            DrivetrainCommand(
                wheel_torque_nm=demand.wheel_torque_nm,
                wheel_speed_radps=omega,
                road_load_nm=road * veh.tyre_radius_m,
                interval_s=EXCHANGE_DT,
            )
        )
        acc, row = self._acc, self._row
        acc[_POWER_W] = state.electrical_power_w
        row[0], row[1], row[2] = v, self.y[1], state.wheel_torque_nm / veh.gear_ratio
        row[3], row[4], row[5] = state.motor_speed_rpm, state.electrical_power_w, road
        acc[_MOTOR_ENERGY_J] += state.electrical_power_w * EXCHANGE_DT
        acc[_MOTOR_MECH_J] += state.wheel_torque_nm * omega * EXCHANGE_DT
        _vehicle_advance(self.y, state.wheel_torque_nm, demand.brake_force_n, self._packed)
        self.k += 1
        return self.feedback()

    def advance_many(
        self, torque_nm: np.ndarray, brake_n: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``len(torque_nm)`` exchanges, one torque demand each: (speeds, motor powers, rows).

        The same as calling ``advance`` with ``TorqueDemand(torque_nm[j], brake_n[j])`` for
        each j, to the last bit: with the motor model one compiled call, with a bench one
        exchange after the other. The speeds and powers are the feedback after each exchange;
        rows are the samples (``SIGNALS`` order).
        """
        torque = np.ascontiguousarray(torque_nm, dtype=np.float64)
        brake = np.ascontiguousarray(brake_n, dtype=np.float64)
        n = len(torque)
        speed, power = np.empty(n), np.empty(n)
        rows = np.empty((n, len(self.SIGNALS)))
        if not self.has_model_drivetrain:
            for j in range(n):
                fb = self.advance(TorqueDemand(float(torque[j]), float(brake[j])))
                speed[j], power[j] = fb.vehicle_speed_mps, fb.motor_power_w
                rows[j] = self._row
            return speed, power, rows
        if n:
            _module_ii_model_exchanges(
                self.y, self._acc, self._row, torque, brake, speed, power, rows, self._packed
            )
        self.k += n
        return speed, power, rows

    def sample(self) -> np.ndarray:
        """The last recorded sample, in ``SIGNALS`` order (a view: copy to keep it)."""
        return self._row

    def signals(self) -> dict[str, float]:
        return dict(zip(self.SIGNALS, self._row.tolist(), strict=True))

    def energy(self) -> dict[str, float]:
        veh = self.preset.vehicle
        v = float(self.y[0])
        return {
            "motor_electrical_j": float(self._acc[_MOTOR_ENERGY_J]),
            "motor_mechanical_j": float(self._acc[_MOTOR_MECH_J]),
            "traction_wheel_j": float(self.y[2]),
            "road_load_j": float(self.y[3]),
            "brake_j": float(self.y[4]),
            "kinetic_j": 0.5 * veh.rotating_mass_factor * veh.mass_kg * v * v,
        }


def exchange_direct(m1: ModuleI, m2: ModuleII, data: np.ndarray, start: int, stop: int) -> None:
    """Exchanges ``start..stop-1`` of ``m1`` and ``m2`` coupled directly (zero delay).

    The same as ``m2.advance(m1.advance(m2.feedback()))`` per exchange with both samples
    written into ``data[k, 1:]``, bit for bit; with the motor model as drivetrain the whole
    batch is one compiled call, otherwise (a bench) it goes exchange by exchange.
    """
    if m2.has_model_drivetrain:
        _direct_exchanges(
            m1.y,
            m1._ctrl,
            m1._row,
            m1._v_ref,
            m1._a_ref,
            m1.k,
            m2.y,
            m2._acc,
            m2._row,
            data,
            start,
            stop,
            m1._params,
            m2._packed,
        )
        m1.k += stop - start
        m2.k += stop - start
        return
    i1 = 1 + len(m1.SIGNALS)
    i2 = i1 + len(m2.SIGNALS)
    feedback = m2.feedback()
    for k in range(start, stop):
        feedback = m2.advance(m1.advance(feedback))
        data[k, 1:i1] = m1.sample()
        data[k, i1:i2] = m2.sample()
