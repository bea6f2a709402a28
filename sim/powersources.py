"""Module I's continuous plant: fuel cell and battery on one DC bus, stepped at 1 ms.

Per model step: the fuel cell's power command moves towards the EMS target within the ramp
rate; the stack current for it follows from the equivalent circuit; the battery takes the
rest of the bus demand within its current limits and its management's SOC cut-offs (any
shortfall is counted as unmet energy);
SOC, cell temperature, hydrogen and the energy integrals advance by ode3 with the fuel cell
current held over the step (the battery current is re-solved at every stage); the RC branch
advances exactly.
"""

from __future__ import annotations

import numpy as np

from sim import battery, fuelcell
from sim.jit import njit
from sim.params import BatteryParams, FuelCellParams
from sim.solver import C2, C3, W1, W2, W3

# State vector layout.
U_C, P_FC_CMD, SOC, TEMP_C, H2_G, E_FC_J, E_BATT_J, E_UNMET_J = range(8)
N_STATE = 8


def initial_state(fc: FuelCellParams, bat: BatteryParams) -> np.ndarray:
    """At rest: RC branch discharged, fuel cell at idle, SOC and temperature from the preset."""
    y = np.zeros(N_STATE)
    y[P_FC_CMD] = fc.min_power_w
    y[SOC] = bat.initial_soc
    y[TEMP_C] = bat.ambient_c
    return y


@njit(cache=True)
def current_limits(soc: float, bat: BatteryParams) -> tuple[float, float]:
    """(largest discharge, largest charge) pack current at ``soc`` [A]: the pack's ratings,
    and the battery management's cut-offs: nothing out of an empty pack, nothing into a full
    one (SOC stays within 0..1, to within one model step's charge)."""
    return (
        bat.max_discharge_a if soc > 0.0 else 0.0,
        bat.max_charge_a if soc < 1.0 else 0.0,
    )


@njit(cache=True)
def battery_current(power_w: float, soc: float, bat: BatteryParams) -> float:
    """Pack current for ``power_w``, within the discharge and charge limits [A]."""
    i = battery.current_for_power(power_w, soc, bat)
    high, low = current_limits(soc, bat)
    return min(max(i, low), high)


@njit(cache=True)
def outputs(
    y: np.ndarray, bus_demand_w: float, fc: FuelCellParams, bat: BatteryParams
) -> tuple[float, float, float, float, float, float]:
    """(I_fc, U_stack, P_fc, I_b, U_b, P_b) at state ``y`` for bus demand ``bus_demand_w``."""
    i_fc = fuelcell.current_for_power(y[P_FC_CMD], y[U_C], fc)
    u_fc = fc.cells * fuelcell.cell_voltage(i_fc, y[U_C], fc)
    p_fc = u_fc * i_fc
    i_b = battery_current(bus_demand_w - fc.dcdc_efficiency * p_fc, y[SOC], bat)
    u_b = battery.terminal_voltage(i_b, y[SOC], bat)
    return i_fc, u_fc, p_fc, i_b, u_b, u_b * i_b


@njit(cache=True)
def _rates(
    soc: float, temp_c: float, p_batt_w: float, bat: BatteryParams
) -> tuple[float, float, float, float]:
    """(dSOC/dt, dT/dt, battery power, unmet power) at one ode3 stage."""
    i_b = battery_current(p_batt_w, soc, bat)
    p_b = battery.terminal_voltage(i_b, soc, bat) * i_b
    return (
        battery.soc_rate(i_b, bat),
        battery.temperature_rate(i_b, temp_c, bat),
        p_b,
        p_batt_w - p_b,
    )


@njit(cache=True)
def advance(
    y: np.ndarray,
    bus_demand_w: float,
    fc_target_w: float,
    fc: FuelCellParams,
    bat: BatteryParams,
    dt: float,
    steps: int,
) -> None:
    """Advance the state ``y`` in place by ``steps`` model steps, bus demand and target held.

    The stage derivatives are scalars (the ode3 weights of ``sim.solver``), not arrays: this
    runs 1.8 million times per WLTC cycle. Hydrogen and fuel-cell energy are exact, their
    rates being constant over a step.
    """
    ramp = fc.ramp_rate_wps * dt
    w1, w2, w3 = W1, W2, W3
    for _ in range(steps):
        y[P_FC_CMD] += min(max(fc_target_w - y[P_FC_CMD], -ramp), ramp)
        i_fc = fuelcell.current_for_power(y[P_FC_CMD], y[U_C], fc)
        p_fc = fc.cells * fuelcell.cell_voltage(i_fc, y[U_C], fc) * i_fc
        p_batt = bus_demand_w - fc.dcdc_efficiency * p_fc
        soc, temp = y[SOC], y[TEMP_C]
        s1, t1, b1, u1 = _rates(soc, temp, p_batt, bat)
        s2, t2, b2, u2 = _rates(soc + C2 * dt * s1, temp + C2 * dt * t1, p_batt, bat)
        s3, t3, b3, u3 = _rates(soc + C3 * dt * s2, temp + C3 * dt * t2, p_batt, bat)
        y[SOC] = soc + dt * (w1 * s1 + w2 * s2 + w3 * s3)
        y[TEMP_C] = temp + dt * (w1 * t1 + w2 * t2 + w3 * t3)
        y[E_BATT_J] += dt * (w1 * b1 + w2 * b2 + w3 * b3)
        y[E_UNMET_J] += dt * (w1 * u1 + w2 * u2 + w3 * u3)
        y[H2_G] += dt * fuelcell.hydrogen_rate_gps(i_fc, fc)
        y[E_FC_J] += dt * p_fc
        y[U_C] = fuelcell.rc_update(y[U_C], i_fc, fc, dt)
