"""ECU: from the driver's force demand to a drive torque for the motors and a brake force.

Driving, the drive torque T_tq·i_g = F·r/η_T is limited by the motors' torque envelope at the
present speed and by what the DC bus can supply (fuel cell through its DC/DC plus the battery
at its discharge limit). Braking, regeneration takes as much as the motors and the battery's
charge limit allow (fading out below walking speed, where a motor cannot brake to a stop);
friction brakes take the rest.
"""

from __future__ import annotations

from sim import motor, vehicle
from sim.jit import njit
from sim.params import MotorParams, VehicleParams

REGEN_FADE_MPS = 1.5
"""Below this speed regeneration fades linearly to zero."""


@njit(cache=True)
def command(
    force_n: float,
    v: float,
    bus_voltage_v: float,
    fc_bus_power_w: float,
    aux_power_w: float,
    veh: VehicleParams,
    mot: MotorParams,
    max_discharge_a: float,
    max_charge_a: float,
) -> tuple[float, float]:
    """(drive torque T_tq·i_g at the wheels [N·m], friction-brake force [N]); the battery's
    current limits are those at the present SOC (``sim.powersources.current_limits``)."""
    omega = v / veh.tyre_radius_m * veh.gear_ratio
    per_motor = mot.n_motors * veh.gear_ratio
    t_max = motor.torque_limit(omega, mot) * per_motor
    if force_n >= 0.0:
        drive = min(force_n * veh.tyre_radius_m / veh.transmission_efficiency, t_max)
        available = fc_bus_power_w + max_discharge_a * bus_voltage_v - aux_power_w
        need = mot.n_motors * motor.electrical_power(drive / per_motor, omega, mot)
        if need > available and need > 0.0:  # nothing available (an empty pack): no drive
            drive *= max(available, 0.0) / need
        return drive, 0.0
    regen = force_n * veh.tyre_radius_m * veh.transmission_efficiency  # < 0
    regen = max(regen, -t_max)
    if v < REGEN_FADE_MPS:
        regen *= v / REGEN_FADE_MPS
    # Power the bus can take: the battery's charge limit plus what the fuel cell pushes in.
    absorbable = -max_charge_a * bus_voltage_v + fc_bus_power_w - aux_power_w
    back = -mot.n_motors * motor.electrical_power(regen / per_motor, omega, mot)
    if back > absorbable:
        regen *= max(absorbable, 0.0) / back
    # The (negative) force of ``regen`` at the wheel; it is a wheel torque, the gear is in it.
    regen_force = vehicle.wheel_force(regen, veh)
    return regen, max(-force_n + regen_force, 0.0)
