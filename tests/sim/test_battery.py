"""Battery pack: SOC by coulomb counting, Eq. (10), limits, and the lumped thermal model."""

import math

import numpy as np
import pytest

from sim import battery, powersources
from sim.presets import load_preset

PRESET = load_preset("paper")
BAT, FC = PRESET.battery, PRESET.fuel_cell


def test_soc_equals_the_integrated_current() -> None:
    y = powersources.initial_state(FC, BAT)
    soc0 = y[powersources.SOC]
    charge = 0.0
    for _ in range(6000):  # 60 s at a 20 kW bus demand
        i_b = powersources.outputs(y, 20_000.0, FC, BAT)[3]
        powersources.advance(y, 20_000.0, FC.min_power_w, FC, BAT, 0.001, 10)
        i_end = powersources.outputs(y, 20_000.0, FC, BAT)[3]
        charge += 0.5 * (i_b + i_end) * 0.01
    capacity = BAT.cell_capacity_as * BAT.parallel
    assert soc0 - y[powersources.SOC] == pytest.approx(charge / capacity, rel=1e-4)
    assert charge > 2000  # about 50 A for a minute: the check is not vacuous


def test_terminal_voltage_eq_10() -> None:
    soc, i_pack = 0.6, 100.0
    ocv = float(np.interp(soc, np.linspace(0, 1, 21), BAT.ocv_v))
    expected = (ocv - i_pack / BAT.parallel * BAT.cell_resistance_ohm) * BAT.series
    assert battery.terminal_voltage(i_pack, soc, BAT) == pytest.approx(expected)
    i = battery.current_for_power(30_000.0, soc, BAT)
    assert battery.terminal_voltage(i, soc, BAT) * i == pytest.approx(30_000.0)


def test_current_limits_of_table_5() -> None:
    assert powersources.battery_current(1e6, 0.6, BAT) == BAT.max_discharge_a == 500.0
    assert powersources.battery_current(-1e6, 0.6, BAT) == BAT.max_charge_a == -45.0


def test_thermal_steady_state_from_geometry() -> None:
    mass = battery.cell_mass_kg(BAT)
    area = battery.cell_surface_m2(BAT)
    assert mass == pytest.approx(2500 * math.pi * 0.013**2 * 0.065)
    current = 100.0  # pack, 5 A per cell
    rise = (current / BAT.parallel) ** 2 * BAT.cell_resistance_ohm / (BAT.convection_wpm2k * area)
    temp, dt = BAT.ambient_c, 1.0
    for _ in range(100_000):
        temp += dt * battery.temperature_rate(current, temp, BAT)
    assert temp - BAT.ambient_c == pytest.approx(rise, rel=1e-3)


def test_an_empty_pack_gives_nothing_and_a_full_one_takes_nothing() -> None:
    """The battery management's cut-offs: SOC stays within 0..1 (a bounded preset with a
    small pack and a small stack drained it to -403 % before)."""
    assert powersources.battery_current(1e6, 0.0, BAT) == 0.0
    assert powersources.battery_current(-1e6, 0.0, BAT) == BAT.max_charge_a
    assert powersources.battery_current(-1e6, 1.0, BAT) == 0.0
    assert powersources.battery_current(1e6, 1.0, BAT) == BAT.max_discharge_a


def test_a_small_pack_runs_empty_and_stays_at_empty() -> None:
    import dataclasses

    from sim.cycles import load_cycle
    from tests.sim.simrun import simulate

    p = load_preset("default")
    small = dataclasses.replace(
        p,
        battery=p.battery._replace(
            parallel=1, cell_capacity_as=360.0, max_discharge_a=5.0, max_charge_a=-2.0
        ),
        fuel_cell=p.fuel_cell._replace(rated_power_w=100.0, peak_power_w=100.0, min_power_w=0.0),
    )
    signals, _ = simulate(small, load_cycle("wltc-class3b"), 600.0)
    soc = signals["battery_soc_pct"]
    assert soc.min() == pytest.approx(0.0, abs=0.01) and soc.min() >= -0.01
    assert soc[-1] < 1.0  # it did run empty
    assert signals["vehicle_speed_mps"].max() < 5.0  # on 100 W and an empty pack, slowly
