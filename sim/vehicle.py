"""Longitudinal vehicle dynamics, Eq. (1): T·i_g·η_T / r = m·g·f_R + ½·C_w·A·ρ·v² + δ·m·a.

The vehicle takes the drive torque at the wheels, T_tq·i_g (the drivetrain has applied the
gear ratio: the motors' torque times i_g), so i_g never appears here. Rolling resistance acts
only while the vehicle moves; at standstill resistance and brakes hold it (no creeping
backwards); speed never goes negative.
"""

from __future__ import annotations

import numpy as np

from sim.jit import njit
from sim.params import GRAVITY_MPS2, VehicleParams
from sim.solver import C2, C3, W1, W2, W3


@njit(cache=True)
def aero_force(v: float, p: VehicleParams) -> float:
    """½·C_w·A·ρ·v² [N]."""
    return 0.5 * p.drag_coeff * p.frontal_area_m2 * p.air_density_kgpm3 * v * v


@njit(cache=True)
def rolling_force(p: VehicleParams) -> float:
    """m·g·f_R [N], applied only while moving."""
    return p.mass_kg * GRAVITY_MPS2 * p.rolling_coeff


@njit(cache=True)
def road_load(v: float, p: VehicleParams) -> float:
    """Rolling plus air resistance at speed ``v`` [N]."""
    return (rolling_force(p) if v > 0.0 else 0.0) + aero_force(v, p)


@njit(cache=True)
def wheel_force(drive_torque_nm: float, p: VehicleParams) -> float:
    """Tractive force of the total drive torque at the wheels, T_tq·i_g [N].

    Driving, the transmission loses (1 − η_T) of the motor's power on the way to the wheel;
    regenerating, the wheel must supply the loss as well, so it brakes harder than T/r.
    """
    t = drive_torque_nm / p.tyre_radius_m
    return t * p.transmission_efficiency if t >= 0.0 else t / p.transmission_efficiency


@njit(cache=True)
def acceleration(v: float, traction_n: float, brake_n: float, p: VehicleParams) -> float:
    """dv/dt [m/s²] from tractive force and friction-brake force (≥ 0)."""
    m_eff = p.rotating_mass_factor * p.mass_kg
    if v > 0.0:
        return (traction_n - rolling_force(p) - aero_force(v, p) - brake_n) / m_eff
    # At standstill resistance and brake hold the car up to their full value.
    net = traction_n - rolling_force(p) - brake_n
    return net / m_eff if net > 0.0 else 0.0


@njit(cache=True)
def advance(
    y: np.ndarray, drive_torque_nm: float, brake_n: float, p: VehicleParams, dt: float, steps: int
) -> None:
    """Integrate ``y = [v, x, W_traction, W_road, W_brake]`` in place over ``steps`` ode3 steps,
    with the drive torque at the wheels T_tq·i_g and the friction-brake force held.

    W are the work of the tractive force at the wheels, against rolling and air resistance,
    and of the friction brakes [J]: they let a test close the energy balance.
    """
    w1, w2, w3 = W1, W2, W3
    traction_n = wheel_force(drive_torque_nm, p)
    for _ in range(steps):
        v = y[0]
        a1 = acceleration(v, traction_n, brake_n, p)
        v2 = max(v + C2 * dt * a1, 0.0)
        a2 = acceleration(v2, traction_n, brake_n, p)
        v3 = max(v + C3 * dt * a2, 0.0)
        a3 = acceleration(v3, traction_n, brake_n, p)
        y[0] = max(v + dt * (w1 * a1 + w2 * a2 + w3 * a3), 0.0)
        y[1] += dt * (w1 * v + w2 * v2 + w3 * v3)
        y[2] += dt * traction_n * (w1 * v + w2 * v2 + w3 * v3)
        y[3] += dt * (
            w1 * road_load(v, p) * v + w2 * road_load(v2, p) * v2 + w3 * road_load(v3, p) * v3
        )
        y[4] += dt * brake_n * (w1 * v + w2 * v2 + w3 * v3)
