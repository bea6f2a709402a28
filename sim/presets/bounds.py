"""Physical bounds of every preset value, each with its reason, and the checks between values.

A preset outside these bounds describes no vehicle that exists; inside them the models stay
finite (no division by zero, no overflow) and the run means something. The bounds are
checked when a preset is loaded, before a run folder exists. ``BOUNDS`` names every field of
every record (a test keeps it so); ``ocv_v`` is bounded point by point.
"""

from __future__ import annotations

import math

from sim.errors import ConfigError
from sim.params import Preset

AH = 3600.0
"""A·s in one A·h."""
MAX_DISCHARGE_C = 50.0
"""The fastest discharge of a power-optimised Li-ion cell, 50 C for seconds (pulse ratings of
high-power LFP and NMC cells are 30-50 C); more is no cell."""
MAX_CHARGE_C = 20.0
"""The fastest charge (regeneration pulses) of a Li-ion cell; fast-charge cells take 6-10 C."""

BOUNDS: dict[str, tuple[float, float]] = {
    # Road vehicles: a light quadricycle (a few hundred kg) to a laden 40 t truck, with margin.
    "vehicle.mass_kg": (50.0, 60_000.0),
    # Direct drive (1) to the reduction gears of fast motors (about 10-20).
    "vehicle.gear_ratio": (0.1, 50.0),
    # A gear train loses a few per cent; below half it is a brake, not a transmission.
    "vehicle.transmission_efficiency": (0.5, 1.0),
    # Wheels that exist: a scooter's 5 cm to a mining truck's 2 m.
    "vehicle.tyre_radius_m": (0.05, 2.0),
    # Steel on rails (0.001) to car tyres on loose sand (0.3).
    "vehicle.rolling_coeff": (0.0, 0.3),
    # Streamliners (0.1) to a flat plate across the flow (about 2).
    "vehicle.drag_coeff": (0.0, 2.0),
    # A single-seat car (0.3 m²) to a bus or truck front (about 10 m²).
    "vehicle.frontal_area_m2": (0.3, 15.0),
    # Air from 5,000 m altitude (0.7) to -40 °C at sea level (1.5), ISO 2533.
    "vehicle.air_density_kgpm3": (0.5, 1.6),
    # 1 is no rotating inertia; low gears of heavy vehicles reach 1.5-2.
    "vehicle.rotating_mass_factor": (1.0, 3.0),
    # One central motor to one per wheel on a four-axle vehicle (0 would divide by zero).
    "motor.n_motors": (1, 8),
    # A hub motor of a light vehicle (100 W) to the largest traction machines (1 MW).
    "motor.rated_power_w": (100.0, 1e6),
    "motor.peak_power_w": (100.0, 1e6),
    # A small hub motor (1 N·m) to the direct drives of buses and trucks (a few kN·m).
    "motor.peak_torque_nm": (1.0, 10_000.0),
    # Direct in-wheel drives (about 1,500 r/min) to high-speed machines (about 20,000).
    "motor.max_speed_rpm": (100.0, 30_000.0),
    # Loss coefficients: each loss is also bounded by the motor's power (check_relations);
    # these keep the products finite.
    "motor.copper_loss_coeff": (0.0, 100.0),
    "motor.iron_loss_coeff": (0.0, 1e4),
    "motor.windage_loss_coeff": (0.0, 1.0),
    "motor.constant_loss_w": (0.0, 1e5),
    # Automotive stacks have 300-450 cells; up to twice that, and a single test cell.
    "fuel_cell.cells": (1, 1000),
    # A PEM cell's open-circuit voltage is 0.9-1.05 V, never above the reversible 1.229 V
    # (25 °C, 1 bar); below 0.5 V it delivers nothing useful.
    "fuel_cell.emf_v": (0.5, 1.23),
    # Area resistance 0.05-0.5 Ω·cm² over 50-500 cm² active areas: 0.1-10 mΩ per cell, with a
    # decade of margin each way (0 would divide by zero in the current solution).
    "fuel_cell.internal_resistance_ohm": (1e-5, 0.1),
    "fuel_cell.equivalent_resistance_ohm": (1e-5, 0.1),
    # Double-layer capacitance 20-100 mF/cm² over those areas: about 1-50 F per cell.
    "fuel_cell.equivalent_capacitance_f": (0.01, 1000.0),
    # A 100 W test stack to the 1 MW stacks of heavy vehicles and ships.
    "fuel_cell.rated_power_w": (100.0, 1e6),
    "fuel_cell.peak_power_w": (100.0, 1e6),
    "fuel_cell.min_power_w": (0.0, 1e6),
    # Stacks ramp 10-100 % of their rated power per second; 1 W/s is a stack held still.
    "fuel_cell.ramp_rate_wps": (1.0, 1e7),
    # DC/DC converters convert 90-98 %; below half it is a heater.
    "fuel_cell.dcdc_efficiency": (0.5, 1.0),
    # A single cell to a 1,000-cell string (4 kV of NMC cells).
    "battery.series": (1, 1000),
    "battery.parallel": (1, 1000),
    # Li-ion cells of 0.1 A·h (small cylindrical) to 1,000 A·h (the largest prismatic).
    "battery.cell_capacity_as": (0.1 * AH, 1000.0 * AH),
    # DC resistance of automotive Li-ion cells: 0.1 mΩ (large prismatic) to 1 Ω (tiny cells).
    "battery.cell_resistance_ohm": (1e-4, 1.0),
    # Pack currents, also bounded by the cells' C-rates (check_relations).
    "battery.max_discharge_a": (0.01, 1e5),
    "battery.max_charge_a": (-1e5, -0.01),
    # Cell geometry of cylindrical cells (18650: r = 9 mm; 4680: r = 23 mm), prismatic and pouch
    # cells as the cylinder of their volume; a blade cell is about 1 m long.
    "battery.cell_radius_m": (0.003, 0.1),
    "battery.cell_height_m": (0.01, 1.0),
    # Li-ion cells weigh 2,000-3,000 kg/m³ of their volume.
    "battery.cell_density_kgpm3": (1000.0, 5000.0),
    # Li-ion cells store 800-1,100 J/(kg·K).
    "battery.cell_heat_capacity_jpkgk": (300.0, 3000.0),
    # 0 is adiabatic, natural convection 5-25, liquid cooling up to about 1,000 W/(m²·K).
    "battery.convection_wpm2k": (0.0, 1000.0),
    # The automotive operating range (ISO 16750-4: -40 to +85 °C; cells stop charging at 60).
    "battery.ambient_c": (-40.0, 60.0),
    "battery.initial_soc": (0.0, 1.0),
    # Open-circuit voltage of Li-ion chemistries: LTO empty (1.5 V) to NMC/NCA full (4.4 V).
    "battery.ocv_v": (1.5, 4.5),
    # Driver gains: a speed loop of up to 10 rad/s on the heaviest vehicle (check_relations
    # bounds it on the actual one); the clamp at the largest tractive force of any vehicle.
    "driver.kp_n_per_mps": (0.0, 1e6),
    "driver.ki_n_per_m": (1e-3, 1e6),
    "driver.integral_limit_n": (0.0, 1e6),
    "driver.nominal_mass_kg": (50.0, 60_000.0),
    # The road load of a vehicle within the bounds above: m·g·f_R at most 60 t · 9.81 · 0.3,
    # ½·C_w·A·ρ at most ½ · 2 · 15 · 1.6.
    "driver.nominal_f0_n": (0.0, 2e5),
    "driver.nominal_f2_n_s2pm2": (0.0, 25.0),
    # A driver looks at most a few seconds ahead on the trace.
    "driver.preview_s": (0.0, 5.0),
    # A lag of 10 ms is one exchange: anything shorter is no lag at this rate; above 5 s the
    # pedal is no longer a driver's.
    "driver.reaction_s": (0.01, 5.0),
    # The SOC window lies within an empty and a full pack.
    "ems.soc_low": (0.0, 1.0),
    "ems.soc_high": (0.0, 1.0),
    "ems.soc_target": (0.0, 1.0),
    # Watts per unit of SOC error; the EMS clamps its target to the stack's range anyway, so
    # the bound only keeps it a gain (a negative one would steer away from the target).
    "ems.soc_gain_w": (0.0, 1e8),
    # Auxiliaries: the 12 V loads of a car (300 W) to the heating and air of a bus (50 kW).
    "ems.auxiliary_power_w": (0.0, 5e4),
}


def _within(source: str, key: str, shown: str, value: float) -> None:
    low, high = BOUNDS[key]
    if not low <= value <= high:
        raise ConfigError(f"{source}: {shown} must be in [{low:g}, {high:g}], got {value}")


def check_bounds(source: str, p: Preset) -> None:
    """Every value within ``BOUNDS``; the first one outside is named with its bound."""
    for section in ("vehicle", "motor", "fuel_cell", "battery", "driver", "ems"):
        for name, value in getattr(p, section)._asdict().items():
            key = f"{section}.{name}"
            points = value if isinstance(value, tuple) else (value,)
            for k, v in enumerate(points):
                _within(source, key, f"{key}[{k}]" if isinstance(value, tuple) else key, v)


def check_relations(source: str, p: Preset) -> None:
    """Values that bound each other: a motor's losses below its power, a battery's currents
    within its cells' C-rates and maximum-power point, a stack that reaches its peak."""
    m = p.motor
    omega_max = m.max_speed_rpm * 2.0 * math.pi / 60.0
    needs = (
        (m.rated_power_w <= m.peak_power_w, "motor.rated_power_w <= motor.peak_power_w"),
        # Losses at their own worst point below the power they would cost: a motor that
        # burns its rated power standing still (C₀) never moves the vehicle.
        (m.constant_loss_w < m.rated_power_w, "motor.constant_loss_w < motor.rated_power_w"),
        (
            m.copper_loss_coeff * m.peak_torque_nm**2 < m.peak_power_w,
            "motor.copper_loss_coeff * motor.peak_torque_nm² < motor.peak_power_w",
        ),
        (
            m.iron_loss_coeff * omega_max < m.rated_power_w,
            "motor.iron_loss_coeff * (motor.max_speed_rpm in rad/s) < motor.rated_power_w",
        ),
        (
            m.windage_loss_coeff * omega_max**3 < m.rated_power_w,
            "motor.windage_loss_coeff * (motor.max_speed_rpm in rad/s)³ < motor.rated_power_w",
        ),
    )
    for ok, what in needs:
        if not ok:
            raise ConfigError(f"{source}: need {what}")
    _battery_relations(source, p)
    _fuel_cell_relations(source, p)
    # A speed loop faster than 10 rad/s is no driver and, sampled at 100 Hz behind the
    # pedal's lag, no longer stable.
    bandwidth = p.driver.kp_n_per_mps / (p.vehicle.rotating_mass_factor * p.vehicle.mass_kg)
    if bandwidth > 10.0:
        raise ConfigError(
            f"{source}: need driver.kp_n_per_mps / (vehicle.rotating_mass_factor * "
            f"vehicle.mass_kg) <= 10 rad/s, got {bandwidth:.3g}"
        )


def _battery_relations(source: str, p: Preset) -> None:
    b = p.battery
    pack_ah = b.parallel * b.cell_capacity_as / AH
    if b.max_discharge_a > MAX_DISCHARGE_C * pack_ah:
        raise ConfigError(
            f"{source}: battery.max_discharge_a {b.max_discharge_a:g} A is above "
            f"{MAX_DISCHARGE_C:g} C of the pack ({MAX_DISCHARGE_C * pack_ah:g} A)"
        )
    if -b.max_charge_a > MAX_CHARGE_C * pack_ah:
        raise ConfigError(
            f"{source}: battery.max_charge_a {b.max_charge_a:g} A is beyond "
            f"{MAX_CHARGE_C:g} C of the pack ({-MAX_CHARGE_C * pack_ah:g} A)"
        )
    # Past the maximum-power point (half the open-circuit voltage across the resistance) more
    # current gives less power: no pack is rated there.
    drop = b.max_discharge_a / b.parallel * b.cell_resistance_ohm
    if drop > b.ocv_v[0] / 2:
        raise ConfigError(
            f"{source}: battery.max_discharge_a {b.max_discharge_a:g} A drops "
            f"{drop:.3g} V per cell, more than half the empty cell's OCV ({b.ocv_v[0]:g} V)"
        )


def _fuel_cell_relations(source: str, p: Preset) -> None:
    fc = p.fuel_cell
    # Steady state P(I) = n·(E·I − (R_int + R_a)·I²) peaks at n·E²/(4·(R_int + R_a)).
    resistance = fc.internal_resistance_ohm + fc.equivalent_resistance_ohm
    most = fc.cells * fc.emf_v**2 / (4.0 * resistance)
    if fc.peak_power_w > most:
        raise ConfigError(
            f"{source}: fuel_cell.peak_power_w {fc.peak_power_w:g} W is above what "
            f"{fc.cells} cells deliver at their maximum-power point ({most:.4g} W)"
        )
