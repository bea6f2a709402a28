"""Model parameters: one immutable, typed record per component, each field with its unit.

They are ``NamedTuple`` rather than dataclasses because the models are compiled with numba,
which takes named tuples as arguments directly (frozen and typed all the same). A ``Preset``
bundles them; ``sim.presets`` loads one from TOML and validates every key.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from sim.jit import njit

GRAVITY_MPS2 = 9.81
FARADAY_C_PER_MOL = 96485.33212
H2_MOLAR_MASS_G_PER_MOL = 2.01588
H2_LHV_J_PER_G = 119_960.0
"""Lower heating value of hydrogen, 119.96 MJ/kg."""
OCV_POINTS = 21
"""The battery's OCV curve is given on a uniform 5 % SOC grid."""


class VehicleParams(NamedTuple):
    """Longitudinal vehicle, Eq. (1) and Table 1."""

    mass_kg: float
    """Vehicle mass m_v [kg]."""
    gear_ratio: float
    """Transmission ratio i_g [-] (1: in-wheel motors drive the wheels directly)."""
    transmission_efficiency: float
    """η_T [-]."""
    tyre_radius_m: float
    """r_t [m]."""
    rolling_coeff: float
    """f_R [-]."""
    drag_coeff: float
    """C_w [-]."""
    frontal_area_m2: float
    """A [m²]."""
    air_density_kgpm3: float
    """ρ_a [kg/m³] (Table 1 gives the unit N·s²·m⁻⁴, the same thing)."""
    rotating_mass_factor: float
    """δ [-]."""


class MotorParams(NamedTuple):
    """One in-wheel motor (there are four), quasi-steady, Table 6 and a Figure-7-like map."""

    n_motors: int
    """Number of in-wheel motors [-]."""
    rated_power_w: float
    """Continuous power of one motor [W]."""
    peak_power_w: float
    """Peak power of one motor [W]; above base speed torque is limited to P/ω."""
    peak_torque_nm: float
    """Peak torque of one motor [N·m] (below base speed)."""
    max_speed_rpm: float
    """Maximum motor speed [r/min]."""
    copper_loss_coeff: float
    """k_c in P_loss = k_c·T² + k_i·ω + k_w·ω³ + C₀ [W/(N·m)²]."""
    iron_loss_coeff: float
    """k_i [W·s/rad]."""
    windage_loss_coeff: float
    """k_w [W·s³/rad³]."""
    constant_loss_w: float
    """C₀ [W], drawn whenever the motor is energised (torque ≠ 0)."""


class FuelCellParams(NamedTuple):
    """PEMFC equivalent circuit, Eqs. (5)–(8) and Table 3 (per single cell, n in series)."""

    cells: int
    """Cells in series n [-] (the preset file shows how it follows from the power ratings)."""
    emf_v: float
    """Single-cell electromotive force / open-circuit voltage E [V]."""
    internal_resistance_ohm: float
    """R_int [Ω]."""
    equivalent_resistance_ohm: float
    """R_a [Ω] of the RC branch."""
    equivalent_capacitance_f: float
    """C [F] of the RC branch."""
    rated_power_w: float
    """Rated (continuous) stack power [W]; the EMS's limit in normal operation."""
    peak_power_w: float
    """Peak stack power [W]; the EMS asks for it only to recharge below the SOC window."""
    min_power_w: float
    """Idle power while the system runs [W]."""
    ramp_rate_wps: float
    """Largest change of stack power per second [W/s] (membrane and air-supply protection)."""
    dcdc_efficiency: float
    """η of the fuel cell DC/DC converter, Eqs. (11)–(12) [-]."""


class BatteryParams(NamedTuple):
    """Ternary lithium pack, Eqs. (9)–(10) and Table 5."""

    series: int
    """Cells in series N_s [-]."""
    parallel: int
    """Cells in parallel [-]."""
    cell_capacity_as: float
    """Q_c of one cell [A·s]."""
    cell_resistance_ohm: float
    """Constant internal resistance of one cell [Ω]."""
    max_discharge_a: float
    """Largest pack discharge current [A]."""
    max_charge_a: float
    """Largest pack charge current [A], negative."""
    ocv_v: tuple[float, ...]
    """Cell open-circuit voltage at SOC = 0, 0.05, …, 1 (``OCV_POINTS`` values) [V]. A fixed
    grid in a tuple, not arrays: numba handles a record holding arrays ten times slower."""
    cell_radius_m: float
    """Cell radius [m] (thermal model geometry)."""
    cell_height_m: float
    """Cell height [m]."""
    cell_density_kgpm3: float
    """Mean cell density [kg/m³] (mass = density × volume)."""
    cell_heat_capacity_jpkgk: float
    """Specific heat capacity [J/(kg·K)]."""
    convection_wpm2k: float
    """Heat transfer coefficient cell surface → air [W/(m²·K)]."""
    ambient_c: float
    """Ambient and initial temperature [°C]."""
    initial_soc: float
    """SOC at the start of a run [-], 0..1."""


class DriverParams(NamedTuple):
    """Speed-tracking driver (``sim.driver``): PI, nominal-model feed-forward, reaction lag."""

    kp_n_per_mps: float
    """Proportional gain [N per m/s of speed error]."""
    ki_n_per_m: float
    """Integral gain [N per m of integrated speed error]."""
    integral_limit_n: float
    """Anti-windup clamp of the integral part [N]."""
    nominal_mass_kg: float
    """Mass of the driver's nominal vehicle model, rotating parts included [kg]."""
    nominal_f0_n: float
    """Constant road-load term of the nominal model (rolling resistance) [N]."""
    nominal_f2_n_s2pm2: float
    """Quadratic road-load term of the nominal model (air resistance) [N·s²/m²]."""
    preview_s: float
    """How far ahead on the trace the feed-forward reads the reference [s]."""
    reaction_s: float
    """Time constant of the first-order lag between intended and applied demand [s]."""


class EmsParams(NamedTuple):
    """Power-following energy management and ECU limits, Eqs. (11)–(12)."""

    soc_low: float
    """Lower SOC bound of the window [-]: below it the fuel cell also charges."""
    soc_high: float
    """Upper SOC bound [-]: above it the fuel cell idles."""
    soc_target: float
    """SOC the fuel cell steers towards inside the window [-]."""
    soc_gain_w: float
    """Extra fuel-cell power per unit of SOC error [W]."""
    auxiliary_power_w: float
    """Constant auxiliary load on the DC bus [W]."""


@dataclass(frozen=True)
class Preset:
    """A complete, validated parameter set."""

    name: str
    source: str
    """File it was loaded from."""
    notes: str
    """Why this preset differs from the paper, in the preset file's words."""
    vehicle: VehicleParams
    motor: MotorParams
    fuel_cell: FuelCellParams
    battery: BatteryParams
    driver: DriverParams
    ems: EmsParams

    def checksum(self) -> str:
        """sha256 of the name and every value (not the file it came from, which differs
        between sites): two sites with equal checksums run the same parameters."""
        values = {k: v for k, v in self.as_dict().items() if k not in ("source", "notes")}
        text = json.dumps(values, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def as_dict(self) -> dict[str, object]:
        """JSON-ready values (for run.json)."""
        out: dict[str, object] = {"name": self.name, "source": self.source, "notes": self.notes}
        for section in ("vehicle", "motor", "fuel_cell", "battery", "driver", "ems"):
            values = getattr(self, section)._asdict()
            out[section] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in values.items()}
        return out


# Flat parameter vectors for the compiled models. From Python, numba takes a float array in
# half a microsecond but a tuple of these records in fourteen (it inspects every field on
# every call); the models run 180,001 exchanges per cycle, so each module hands its kernel
# one array and the kernel rebuilds the records (``unpack``).
_RECORDS = (VehicleParams, MotorParams, FuelCellParams, BatteryParams, DriverParams, EmsParams)


def pack(preset: Preset) -> np.ndarray:
    """All records of ``preset`` as one float vector, in ``unpack``'s order."""
    values: list[float] = []
    for record in (
        preset.vehicle,
        preset.motor,
        preset.fuel_cell,
        preset.battery,
        preset.driver,
        preset.ems,
    ):
        for v in record:
            values.extend(v if isinstance(v, tuple) else (v,))
    return np.asarray(values, dtype=np.float64)


@njit(cache=True)
def unpack(
    a: np.ndarray,
) -> tuple[VehicleParams, MotorParams, FuelCellParams, BatteryParams, DriverParams, EmsParams]:
    """Rebuild the records from ``pack``'s vector (field order of each class above)."""
    veh = VehicleParams(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8])
    mot = MotorParams(int(a[9]), a[10], a[11], a[12], a[13], a[14], a[15], a[16], a[17])
    fc = FuelCellParams(int(a[18]), a[19], a[20], a[21], a[22], a[23], a[24], a[25], a[26], a[27])
    o = 34  # first OCV value
    ocv = (
        a[o],
        a[o + 1],
        a[o + 2],
        a[o + 3],
        a[o + 4],
        a[o + 5],
        a[o + 6],
        a[o + 7],
        a[o + 8],
        a[o + 9],
        a[o + 10],
        a[o + 11],
        a[o + 12],
        a[o + 13],
        a[o + 14],
        a[o + 15],
        a[o + 16],
        a[o + 17],
        a[o + 18],
        a[o + 19],
        a[o + 20],
    )
    b = o + OCV_POINTS
    bat = BatteryParams(
        int(a[28]),
        int(a[29]),
        a[30],
        a[31],
        a[32],
        a[33],
        ocv,
        a[b],
        a[b + 1],
        a[b + 2],
        a[b + 3],
        a[b + 4],
        a[b + 5],
        a[b + 6],
    )
    d = b + 7
    drv = DriverParams(a[d], a[d + 1], a[d + 2], a[d + 3], a[d + 4], a[d + 5], a[d + 6], a[d + 7])
    e = d + 8
    em = EmsParams(a[e], a[e + 1], a[e + 2], a[e + 3], a[e + 4])
    return veh, mot, fc, bat, drv, em
