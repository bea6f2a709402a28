"""Driver: a human-like speed tracker — PI on the speed error, feed-forward from a nominal
vehicle model read from the trace ahead, and a reaction lag on the pedal.

A discrete controller at the exchange rate (10 ms, like an ECU task)::

    F_cmd = F_nom(v_p, a_p) + K_p·e + K_i·∫e dt,            e = v_ref(t) − v(t)
    F_nom = m_nom·a_p + F0_nom·[v_p > 0] + F2_nom·v_p²       the driver's idea of the car
    F(k+1) = F(k) + (1 − exp(−dt/τ_r))·(F_cmd − F(k))        the foot: a first-order lag

``v_p, a_p`` are the reference speed and acceleration ``preview_s`` ahead (the driver's aid
shows the coming trace, and a driver acts ahead of it to make up for his own reaction). The
nominal model is what a driver or a driver robot can know: the car's nominal mass and road
load, not the test load, the rotating inertia or the day's air density; so the feed-forward
is close, never exact, and the PI part corrects what it, the lag, delays and limits leave
over. The lag ``reaction_s`` stands for the driver's reaction and the pedal's response; it
acts on the whole demand. Anti-windup clamps the integral part; at standstill with a zero
reference now and ahead, integral and pedal are cleared so the car does not creep.
"""

from __future__ import annotations

import math

from sim.jit import njit
from sim.params import DriverParams


@njit(cache=True)
def nominal_force(v: float, a: float, p: DriverParams) -> float:
    """Tractive force the driver's nominal model expects for speed ``v`` and accel ``a`` [N]."""
    rolling = p.nominal_f0_n if v > 0.0 else 0.0
    return p.nominal_mass_kg * a + rolling + p.nominal_f2_n_s2pm2 * v * v


@njit(cache=True)
def force_demand(
    v_ref: float,
    v_preview: float,
    a_preview: float,
    v: float,
    integral: float,
    pedal: float,
    dt: float,
    p: DriverParams,
) -> tuple[float, float]:
    """(applied tractive force demand [N], new integral of the speed error [m]).

    ``pedal`` is the demand applied at the previous exchange (the lag's state; the caller
    keeps the returned force as the next ``pedal``)."""
    if v_ref <= 0.0 and v_preview <= 0.0 and v < 0.1:
        return 0.0, 0.0
    error = v_ref - v
    integral += error * dt
    limit = p.integral_limit_n / p.ki_n_per_m
    integral = min(max(integral, -limit), limit)
    command = (
        nominal_force(v_preview, a_preview, p) + p.kp_n_per_mps * error + p.ki_n_per_m * integral
    )
    alpha = 1.0 - math.exp(-dt / p.reaction_s)
    return pedal + alpha * (command - pedal), integral
