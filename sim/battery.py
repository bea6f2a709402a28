"""Battery pack: SOC by coulomb counting (Eq. 9), terminal voltage (Eq. 10), lumped thermal.

U_b = (OCV(SOC) − i·R_cell)·N_s with i the cell current (pack current / parallel strings)
and a constant internal resistance. Temperature: one lumped cell,
m·c_p·dT/dt = i²·R_cell − h·A·(T − T_amb), mass and surface from the cell geometry.
"""

from __future__ import annotations

import math

from sim.jit import njit
from sim.params import OCV_POINTS, BatteryParams


@njit(cache=True)
def cell_ocv(soc: float, p: BatteryParams) -> float:
    """Open-circuit voltage of one cell [V], linear between the 5 % grid points."""
    x = min(max(soc, 0.0), 1.0) * (OCV_POINTS - 1)
    i = min(int(x), OCV_POINTS - 2)
    w = x - i
    return p.ocv_v[i] + w * (p.ocv_v[i + 1] - p.ocv_v[i])


@njit(cache=True)
def pack_resistance(p: BatteryParams) -> float:
    return p.cell_resistance_ohm * p.series / p.parallel


@njit(cache=True)
def pack_capacity_as(p: BatteryParams) -> float:
    return p.cell_capacity_as * p.parallel


@njit(cache=True)
def current_for_power(power_w: float, soc: float, p: BatteryParams) -> float:
    """Pack current for terminal power ``power_w`` (> 0 discharging) [A], before limits."""
    v_oc = cell_ocv(soc, p) * p.series
    r = pack_resistance(p)
    disc = v_oc * v_oc - 4.0 * r * power_w
    if disc <= 0.0:
        return v_oc / (2.0 * r)
    return (v_oc - math.sqrt(disc)) / (2.0 * r)


@njit(cache=True)
def terminal_voltage(current_a: float, soc: float, p: BatteryParams) -> float:
    """Eq. (10): (OCV(SOC) − i·R_cell)·N_s [V]."""
    return (cell_ocv(soc, p) - current_a / p.parallel * p.cell_resistance_ohm) * p.series


@njit(cache=True)
def cell_mass_kg(p: BatteryParams) -> float:
    return p.cell_density_kgpm3 * math.pi * p.cell_radius_m**2 * p.cell_height_m


@njit(cache=True)
def cell_surface_m2(p: BatteryParams) -> float:
    r = p.cell_radius_m
    return 2.0 * math.pi * r * p.cell_height_m + 2.0 * math.pi * r * r


@njit(cache=True)
def soc_rate(current_a: float, p: BatteryParams) -> float:
    """dSOC/dt [1/s] for pack current ``current_a`` (> 0 discharging), Eq. (9)."""
    return -current_a / pack_capacity_as(p)


@njit(cache=True)
def temperature_rate(current_a: float, temp_c: float, p: BatteryParams) -> float:
    """dT/dt of the lumped cell [K/s]."""
    i_cell = current_a / p.parallel
    heat = i_cell * i_cell * p.cell_resistance_ohm
    cooling = p.convection_wpm2k * cell_surface_m2(p) * (temp_c - p.ambient_c)
    return (heat - cooling) / (cell_mass_kg(p) * p.cell_heat_capacity_jpkgk)
