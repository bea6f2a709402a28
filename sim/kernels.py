"""The compiled kernels of Module I and Module II: one exchange, or many, per call.

From Python each numba call costs microseconds, the models run 180,001 exchanges per cycle, so
the modules hand a kernel flat arrays (state, accumulators, the sample row, the packed
parameters, ``sim.params.pack``) and the kernel does a whole exchange — or a whole batch of the
direct coupling — in one call, with the same operations in the same order as the per-exchange
path (results identical to the last bit, ``tests/sim/test_direct_batch.py``). The batch
kernels release the GIL (``nogil``): they touch only their arrays, and a console drawing the
run, or a node's receiving threads, then use the other core instead of waiting for the batch.
"""

from __future__ import annotations

import numpy as np

from sim import driver, ecu, ems, fuelcell, motor, powersources, vehicle
from sim.jit import njit
from sim.params import unpack
from sim.units import EXCHANGE_DT, MODEL_DT, RPM_PER_RADPS, STEPS_PER_EXCHANGE


@njit(cache=True)
def motor_operate(torque_cmd: float, omega: float, packed: np.ndarray) -> tuple[float, float]:
    return motor.operate(torque_cmd, omega, unpack(packed)[1])


@njit(cache=True)
def road_load(v: float, packed: np.ndarray) -> float:
    return vehicle.road_load(v, unpack(packed)[0])


@njit(cache=True)
def vehicle_advance(y: np.ndarray, drive_nm: float, brake_n: float, packed: np.ndarray) -> None:
    vehicle.advance(y, drive_nm, brake_n, unpack(packed)[0], MODEL_DT, STEPS_PER_EXCHANGE)


# Module II's accumulators (``ModuleII._acc``): last motor power and the two energy integrals.
POWER_W, MOTOR_ENERGY_J, MOTOR_MECH_J = range(3)


@njit(cache=True)
def module_ii_model_exchange(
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
    order) and updates ``acc`` (``POWER_W``, ``MOTOR_ENERGY_J``, ``MOTOR_MECH_J``).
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
    acc[POWER_W] = electrical
    total = wheel_torque / veh.gear_ratio
    row[0], row[1], row[2] = v, y[1], total / mot.n_motors
    row[3], row[4] = total, omega_m * RPM_PER_RADPS
    row[5], row[6] = electrical, road
    acc[MOTOR_ENERGY_J] += electrical * EXCHANGE_DT
    acc[MOTOR_MECH_J] += wheel_torque * omega * EXCHANGE_DT
    vehicle.advance(y, wheel_torque, brake_force_n, veh, MODEL_DT, STEPS_PER_EXCHANGE)


# Module I's controller state (``ModuleI._ctrl``): the driver's integral of the speed error
# [m], the motor energy drawn from the bus [J], the driver's applied force demand [N].
CTRL_INTEGRAL, CTRL_MOTOR_J, CTRL_PEDAL = range(3)
N_CTRL = 3


@njit(cache=True)
def module_i_exchange(
    y: np.ndarray,
    ctrl: np.ndarray,
    row: np.ndarray,
    v_ref: float,
    v_preview: float,
    a_preview: float,
    v: float,
    motor_power_w: float,
    packed: np.ndarray,
) -> tuple[float, float]:
    """One exchange of Module I: controllers at the start, then the plant over the interval.

    One compiled call per exchange, parameters as one packed vector (``sim.params.pack``):
    each call from Python costs far more than the work, and this runs 180,001 times per
    cycle. ``v_preview``, ``a_preview``: the reference the driver's preview time ahead.
    Writes the sample into ``row`` (``ModuleI.SIGNALS`` order) and returns (drive torque,
    brake force); ``ctrl`` holds the driver's integral, the motor energy and the pedal.
    """
    veh, mot, fc, bat, drv, em = unpack(packed)
    force, ctrl[CTRL_INTEGRAL] = driver.force_demand(
        v_ref, v_preview, a_preview, v, ctrl[CTRL_INTEGRAL], ctrl[CTRL_PEDAL], EXCHANGE_DT, drv
    )
    ctrl[CTRL_PEDAL] = force
    bus_demand = motor_power_w + em.auxiliary_power_w
    i_fc, u_fc, p_fc, i_b, u_b, p_b = powersources.outputs(y, bus_demand, fc, bat)
    soc = y[powersources.SOC]
    i_high, i_low = powersources.current_limits(soc, bat)
    drive, brake = ecu.command(
        force, v, u_b, fc.dcdc_efficiency * p_fc, em.auxiliary_power_w, veh, mot, i_high, i_low
    )
    target = ems.fuel_cell_target(bus_demand, soc, em, fc)
    row[0], row[1], row[2], row[3] = v_ref, drive, brake, bus_demand
    row[4], row[5], row[6], row[7] = p_fc, target, i_fc, u_fc
    row[8] = u_fc / fc.cells / fuelcell.LHV_VOLTAGE_V if i_fc > 0.0 else 0.0
    row[9], row[10], row[11], row[12] = y[powersources.H2_G], p_b, i_b, u_b
    row[13], row[14] = soc * 100.0, y[powersources.TEMP_C]
    powersources.advance(y, bus_demand, target, fc, bat, MODEL_DT, STEPS_PER_EXCHANGE)
    ctrl[CTRL_MOTOR_J] += motor_power_w * EXCHANGE_DT
    return drive, brake


@njit(cache=True, nogil=True)
def direct_exchanges(
    y1: np.ndarray,
    ctrl: np.ndarray,
    row1: np.ndarray,
    v_ref: np.ndarray,
    v_preview: np.ndarray,
    a_preview: np.ndarray,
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
    Row ``k`` of ``data`` gets both samples after column 0 (``link.runs.direct.SIGNALS`` order);
    Module I's exchange count starts at ``k1``.
    """
    last = len(v_ref) - 1
    n1 = len(row1)
    n2 = len(row2)
    for k in range(start, stop):
        i = min(k1 + k - start, last)
        drive, brake = module_i_exchange(
            y1, ctrl, row1, v_ref[i], v_preview[i], a_preview[i], y2[0], acc2[POWER_W], packed1
        )
        module_ii_model_exchange(y2, acc2, row2, drive, brake, packed2)
        for j in range(n1):
            data[k, 1 + j] = row1[j]
        for j in range(n2):
            data[k, 1 + n1 + j] = row2[j]


@njit(cache=True, nogil=True)
def module_i_exchanges(
    y: np.ndarray,
    ctrl: np.ndarray,
    row: np.ndarray,
    v_ref: np.ndarray,
    v_preview: np.ndarray,
    a_preview: np.ndarray,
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
        drive_out[j], brake_out[j] = module_i_exchange(
            y, ctrl, row, v_ref[i], v_preview[i], a_preview[i], speed[j], motor_power[j], packed
        )
        rows[j, :] = row


@njit(cache=True, nogil=True)
def module_ii_model_exchanges(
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
        module_ii_model_exchange(y, acc, row, torque[j], brake[j], packed)
        speed_out[j], power_out[j] = y[0], acc[POWER_W]
        rows[j, :] = row
