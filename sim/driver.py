"""Driver: a speed-tracking PI controller with feed-forward of the cycle's acceleration.

A discrete controller at the exchange rate (10 ms, like an ECU task). The feed-forward is the
force Eq. (1) needs to follow the reference exactly; the PI part corrects what the model,
delays and limits leave over. Anti-windup clamps the integral part; at standstill with a zero
reference the integral is cleared so the car does not creep.
"""

from __future__ import annotations

from numba import njit

from sim.params import DriverParams, VehicleParams
from sim.vehicle import road_load


@njit(cache=True)
def force_demand(
    v_ref: float,
    a_ref: float,
    v: float,
    integral: float,
    dt: float,
    p: DriverParams,
    veh: VehicleParams,
) -> tuple[float, float]:
    """(tractive force demand [N], new integral of the speed error [m])."""
    if v_ref <= 0.0 and v < 0.1:
        return 0.0, 0.0
    error = v_ref - v
    integral += error * dt
    limit = p.integral_limit_n / p.ki_n_per_m
    integral = min(max(integral, -limit), limit)
    feed_forward = veh.rotating_mass_factor * veh.mass_kg * a_ref + road_load(v_ref, veh)
    return feed_forward + p.kp_n_per_mps * error + p.ki_n_per_m * integral, integral
