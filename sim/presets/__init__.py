"""Parameter presets: TOML files validated into ``sim.params.Preset``.

Every key is checked at load time: a missing, unknown (misspelled) or mistyped key is a
``ConfigError`` that names the file and the key. A preset may ``extends = "<name>"`` another
shipped preset and list only what it changes.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from sim.errors import ConfigError
from sim.params import (
    OCV_POINTS,
    BatteryParams,
    DriverParams,
    EmsParams,
    FuelCellParams,
    MotorParams,
    Preset,
    VehicleParams,
)
from sim.presets.bounds import check_bounds, check_relations
from sim.textfile import decode_text, read_limited

SECTIONS: dict[str, Any] = {
    "vehicle": VehicleParams,
    "motor": MotorParams,
    "fuel_cell": FuelCellParams,
    "battery": BatteryParams,
    "driver": DriverParams,
    "ems": EmsParams,
}
_TOP_KEYS = {"name", "notes", "extends", *SECTIONS}


def shipped_presets() -> list[str]:
    return sorted(
        p.name.removesuffix(".toml")
        for p in resources.files("sim.presets").iterdir()
        if p.name.endswith(".toml")
    )


MAX_PRESET_BYTES = 1 << 20
"""Largest preset file read: the shipped ones are 6 kB of values and comments."""


def _read(ref: str) -> tuple[str, dict[str, Any]]:
    """(source name, raw table) for a shipped preset name or a file path."""
    if ref in shipped_presets():
        source = f"sim/presets/{ref}.toml"
        data = resources.files("sim.presets").joinpath(f"{ref}.toml").read_bytes()
    else:
        path = Path(ref)
        if path.suffix != ".toml" and not path.exists():
            known = ", ".join(shipped_presets())
            raise ConfigError(f"unknown preset {ref!r}; shipped: {known}, or give a .toml file")
        source = str(path)
        data = read_limited(path, MAX_PRESET_BYTES, "preset")
    text = decode_text(source, data)
    try:
        return source, tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{source}: {err}") from err
    except RecursionError as err:  # arrays nested thousands deep
        raise ConfigError(f"{source}: values nested too deeply") from err


def _resolve(ref: str, seen: tuple[str, ...] = ()) -> tuple[str, dict[str, Any]]:
    source, table = _read(ref)
    unknown = sorted(set(table) - _TOP_KEYS)
    if unknown:
        raise ConfigError(f"{source}: unknown key {unknown[0]!r}")
    base_ref = table.pop("extends", None)
    if base_ref is None:
        return source, table
    if not isinstance(base_ref, str) or base_ref in seen:
        raise ConfigError(f"{source}: 'extends' must name another preset (no cycles)")
    _, merged = _resolve(base_ref, (*seen, ref))
    for key, value in table.items():
        if key in SECTIONS:
            if not isinstance(value, dict):
                raise ConfigError(f"{source}: [{key}] must be a table")
            merged[key] = {**merged.get(key, {}), **value}
        else:
            merged[key] = value
    return source, merged


def _field_value(source: str, key: str, value: Any, kind: Any) -> Any:
    if kind == tuple[float, ...]:
        ok = isinstance(value, list) and all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in value
        )
        ok = ok and all(_finite(v) for v in value)
        if not ok or len(value) != OCV_POINTS:
            raise ConfigError(f"{source}: {key} must be a list of {OCV_POINTS} finite numbers")
        return tuple(float(v) for v in value)
    if kind is int:
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(f"{source}: {key} must be an integer, got {_shown(value)}")
        return value
    if not isinstance(value, int | float) or isinstance(value, bool):
        raise ConfigError(f"{source}: {key} must be a number, got {_shown(value)}")
    if not _finite(value):
        raise ConfigError(f"{source}: {key} must be a finite number, got {_shown(value)}")
    return float(value)


def _finite(value: float) -> bool:
    """Finite as a float: TOML integers have no size limit (10**400 overflows a float)."""
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def _shown(value: object) -> str:
    """A value as an error line shows it: at most 40 characters."""
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:37]}..."


def _section(source: str, name: str, raw: Any, cls: Any) -> Any:
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: missing section [{name}]")
    hints = typing.get_type_hints(cls)
    unknown = sorted(set(raw) - set(hints))
    if unknown:
        raise ConfigError(f"{source}: unknown key {name}.{unknown[0]}")
    values = {}
    for field, kind in hints.items():
        if field not in raw:
            raise ConfigError(f"{source}: missing key {name}.{field}")
        values[field] = _field_value(source, f"{name}.{field}", raw[field], kind)
    return cls(**values)


def _check_ranges(source: str, p: Preset) -> None:
    positive = {
        "vehicle.mass_kg": p.vehicle.mass_kg,
        "vehicle.tyre_radius_m": p.vehicle.tyre_radius_m,
        "motor.peak_power_w": p.motor.peak_power_w,
        "motor.peak_torque_nm": p.motor.peak_torque_nm,
        "fuel_cell.cells": p.fuel_cell.cells,
        "fuel_cell.equivalent_capacitance_f": p.fuel_cell.equivalent_capacitance_f,
        "battery.series": p.battery.series,
        "battery.parallel": p.battery.parallel,
        "battery.cell_capacity_as": p.battery.cell_capacity_as,
        "driver.ki_n_per_m": p.driver.ki_n_per_m,
    }
    for key, value in positive.items():
        if value <= 0:
            raise ConfigError(f"{source}: {key} must be > 0, got {value}")
    # Coefficients and losses that only a sign error makes negative.
    non_negative = {
        "vehicle.rolling_coeff": p.vehicle.rolling_coeff,
        "vehicle.drag_coeff": p.vehicle.drag_coeff,
        "motor.copper_loss_coeff": p.motor.copper_loss_coeff,
        "motor.iron_loss_coeff": p.motor.iron_loss_coeff,
        "motor.windage_loss_coeff": p.motor.windage_loss_coeff,
        "motor.constant_loss_w": p.motor.constant_loss_w,
        "fuel_cell.internal_resistance_ohm": p.fuel_cell.internal_resistance_ohm,
        "fuel_cell.equivalent_resistance_ohm": p.fuel_cell.equivalent_resistance_ohm,
        "battery.cell_resistance_ohm": p.battery.cell_resistance_ohm,
        "ems.auxiliary_power_w": p.ems.auxiliary_power_w,
        "driver.kp_n_per_mps": p.driver.kp_n_per_mps,
        "driver.integral_limit_n": p.driver.integral_limit_n,
        "driver.nominal_f0_n": p.driver.nominal_f0_n,
        "driver.nominal_f2_n_s2pm2": p.driver.nominal_f2_n_s2pm2,
    }
    for key, value in non_negative.items():
        if value < 0:
            raise ConfigError(f"{source}: {key} must be >= 0, got {value}")
    fractions = {
        "vehicle.transmission_efficiency": p.vehicle.transmission_efficiency,
        "fuel_cell.dcdc_efficiency": p.fuel_cell.dcdc_efficiency,
        "battery.initial_soc": p.battery.initial_soc,
    }
    for key, value in fractions.items():
        if not 0 < value <= 1:
            raise ConfigError(f"{source}: {key} must be in (0, 1], got {value}")
    if np.any(np.diff(p.battery.ocv_v) <= 0):
        raise ConfigError(f"{source}: battery.ocv_v must increase with SOC")
    if p.battery.max_charge_a >= 0:
        raise ConfigError(f"{source}: battery.max_charge_a must be negative (charging)")
    fc = p.fuel_cell
    if not fc.min_power_w <= fc.rated_power_w <= fc.peak_power_w:
        raise ConfigError(
            f"{source}: need fuel_cell.min_power_w <= fuel_cell.rated_power_w <= "
            "fuel_cell.peak_power_w"
        )
    if not p.ems.soc_low < p.ems.soc_target < p.ems.soc_high:
        raise ConfigError(f"{source}: need ems.soc_low < ems.soc_target < ems.soc_high")
    check_bounds(source, p)
    check_relations(source, p)


def load_preset(ref: str = "default") -> Preset:
    """Load a shipped preset by name, or a TOML file by path."""
    source, raw = _resolve(ref)
    return _build(source, raw, Path(ref).stem)


def preset_from_values(values: dict[str, Any], where: str = "run plan: preset") -> Preset:
    """A preset from ``Preset.as_dict`` values (sent by another site), checked like a file."""
    if not isinstance(values, dict):
        raise ConfigError(f"{where} must be an object")
    unknown = sorted(set(values) - {"name", "source", "notes", *SECTIONS})
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r}")
    raw = {k: v for k, v in values.items() if k != "source"}
    preset = _build(where, raw, "preset")
    return dataclasses.replace(preset, source=str(values.get("source", where)))


def _build(source: str, raw: dict[str, Any], default_name: str) -> Preset:
    for key in ("name", "notes"):
        if not isinstance(raw.get(key, ""), str):
            raise ConfigError(f"{source}: {key} must be a string")
    sections = {name: _section(source, name, raw.get(name), cls) for name, cls in SECTIONS.items()}
    preset = Preset(
        name=str(raw.get("name", default_name)),
        source=source,
        notes=str(raw.get("notes", "")),
        **sections,
    )
    _check_ranges(source, preset)
    return preset
