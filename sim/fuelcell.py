"""PEMFC equivalent circuit, Eqs. (5)–(8), Table 3.

One cell: electromotive force E, ohmic resistance R_int, and an R_a‖C branch whose voltage
U_C rises as I·R_a·(1 − e^(−t/(R_a·C))) after a current step (Eq. 5). Cell voltage
U_m = E − I·R_int − U_C (Eq. 6), stack U = n·U_m (Eq. 7), power P = U·I (Eq. 8).

The RC branch is integrated exactly over each 1 ms step with the current held (Eq. 5's own
exponential), so its time constant R_a·C = 1.8 ms is reproduced at every step size.

Efficiency (Figure 5): the paper's curve is not given as data, so it is derived from this
circuit: the stack efficiency on the lower heating value is U_m / U_LHV, with
U_LHV = LHV·M_H2 / (2F) = 1.253 V, and hydrogen flows at n·I·M_H2 / (2F) (Faraday).
"""

from __future__ import annotations

import math

import numpy as np

from sim.jit import njit
from sim.params import FARADAY_C_PER_MOL, H2_LHV_J_PER_G, H2_MOLAR_MASS_G_PER_MOL, FuelCellParams

LHV_VOLTAGE_V = H2_LHV_J_PER_G * H2_MOLAR_MASS_G_PER_MOL / (2.0 * FARADAY_C_PER_MOL)
"""Cell voltage that would convert hydrogen's lower heating value completely [V]."""


@njit(cache=True)
def current_for_power(power_w: float, u_c: float, p: FuelCellParams) -> float:
    """Stack current that delivers ``power_w`` with the RC branch at ``u_c`` [A].

    Solves n·(E − U_C)·I − n·R_int·I² = P for the smaller root; a demand beyond the
    maximum-power point gets the current of that point.
    """
    if power_w <= 0.0:
        return 0.0
    head = p.emf_v - u_c
    disc = head * head - 4.0 * p.internal_resistance_ohm * power_w / p.cells
    if disc <= 0.0:
        return head / (2.0 * p.internal_resistance_ohm)
    return (head - math.sqrt(disc)) / (2.0 * p.internal_resistance_ohm)


@njit(cache=True)
def cell_voltage(current_a: float, u_c: float, p: FuelCellParams) -> float:
    """U_m = E − I·R_int − U_C [V], Eq. (6)."""
    return p.emf_v - current_a * p.internal_resistance_ohm - u_c


@njit(cache=True)
def rc_update(u_c: float, current_a: float, p: FuelCellParams, h: float) -> float:
    """U_C after ``h`` seconds at constant current: I·R_a + (U_C − I·R_a)·e^(−h/(R_a·C))."""
    target = current_a * p.equivalent_resistance_ohm
    tau = p.equivalent_resistance_ohm * p.equivalent_capacitance_f
    return target + (u_c - target) * math.exp(-h / tau)


@njit(cache=True)
def hydrogen_rate_gps(current_a: float, p: FuelCellParams) -> float:
    """Hydrogen consumed by the stack [g/s]: n·I·M_H2 / (2F)."""
    return p.cells * current_a * H2_MOLAR_MASS_G_PER_MOL / (2.0 * FARADAY_C_PER_MOL)


def steady_state_curve(p: FuelCellParams, currents_a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(stack power [W], LHV efficiency [-]) in steady state (U_C = I·R_a): Figure 5's curve."""
    u_m = p.emf_v - currents_a * (p.internal_resistance_ohm + p.equivalent_resistance_ohm)
    return p.cells * u_m * currents_a, u_m / LHV_VOLTAGE_V
