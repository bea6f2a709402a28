"""PEMFC equivalent circuit, Eqs. (5)–(8), and the cell count derived from the ratings."""

import math

import numpy as np
import pytest

from sim import fuelcell
from sim.params import FARADAY_C_PER_MOL, H2_MOLAR_MASS_G_PER_MOL
from sim.presets import load_preset

FC = load_preset("paper").fuel_cell


def test_rc_step_response_time_constant_and_steady_voltage() -> None:
    current = 300.0
    dt = 1e-4
    u_c, trace = 0.0, []
    for _ in range(500):  # 50 ms, about 28 time constants
        u_c = fuelcell.rc_update(u_c, current, FC, dt)
        trace.append(u_c)
    trace_arr = np.array(trace)
    t = np.arange(1, 501) * dt
    final = current * FC.equivalent_resistance_ohm
    # Eq. (5): U_C = I·R_a·(1 − e^(−t/(R_a·C)))
    assert np.allclose(
        trace_arr,
        final * (1 - np.exp(-t / (FC.equivalent_resistance_ohm * FC.equivalent_capacitance_f))),
    )
    tau = np.interp(final * (1 - math.exp(-1)), trace_arr, t)
    assert tau == pytest.approx(0.0018, rel=0.01)  # R_a·C = 0.0006 Ω × 3 F
    u_m = fuelcell.cell_voltage(current, trace_arr[-1], FC)
    assert u_m == pytest.approx(
        FC.emf_v - current * (FC.internal_resistance_ohm + FC.equivalent_resistance_ohm), abs=1e-6
    )


def test_cell_count_meets_rated_and_peak_power() -> None:
    currents = np.linspace(0, 1000, 100001)
    power, eff = fuelcell.steady_state_curve(FC, currents)
    assert FC.cells == 22
    assert power.max() >= FC.peak_power_w  # 6.5 kW reachable
    assert (FC.cells - 1) * power.max() / FC.cells < FC.peak_power_w  # one cell fewer is not enough
    rated_i = currents[np.argmin(np.abs(power - FC.rated_power_w))]
    assert rated_i == pytest.approx(406.2, abs=0.5)
    assert eff[0] == pytest.approx(FC.emf_v / fuelcell.LHV_VOLTAGE_V)
    assert np.all(np.diff(eff) < 0)  # Figure 5's falling part: efficiency drops with load


def test_current_for_power_inverts_eq_8() -> None:
    for p in (300.0, 3000.0, 6000.0, 6500.0):
        for u_c in (0.0, 0.1, 0.2):
            i = fuelcell.current_for_power(p, u_c, FC)
            assert FC.cells * fuelcell.cell_voltage(i, u_c, FC) * i == pytest.approx(p, rel=1e-9)


def test_hydrogen_from_faraday() -> None:
    # 22 cells × 100 A for one second: n·I·t / (2F) mol of H2
    expected = 22 * 100.0 / (2 * FARADAY_C_PER_MOL) * H2_MOLAR_MASS_G_PER_MOL
    assert fuelcell.hydrogen_rate_gps(100.0, FC) == pytest.approx(expected)
    assert expected == pytest.approx(0.02298, rel=1e-3)
