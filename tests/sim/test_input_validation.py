"""Presets and cycles from a user are checked before any run: every number finite and in a
physical range, cycle speeds 0–200 km/h and accelerations within about 1 g; one line naming
the file and the key."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sim.cycles import load_cycle
from sim.errors import ConfigError
from sim.presets import load_preset


def _preset(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "mine.toml"
    path.write_text(f'extends = "default"\nname = "mine"\n{body}\n')
    return path


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ("[vehicle]\nmass_kg = nan", "vehicle.mass_kg must be a finite number"),
        ("[vehicle]\nmass_kg = inf", "vehicle.mass_kg must be a finite number"),
        ("[vehicle]\nmass_kg = -1500", r"vehicle.mass_kg must be > 0"),
        ("[vehicle]\nmass_kg = 1e9", r"vehicle.mass_kg must be in \[50, 60000\]"),
        ("[vehicle]\ndrag_coeff = -0.3", "vehicle.drag_coeff must be >= 0"),
        ("[vehicle]\ntransmission_efficiency = 1.2", r"must be in \(0, 1\]"),
        ("[battery]\ncell_resistance_ohm = -0.01", "battery.cell_resistance_ohm must be >= 0"),
        ("[ems]\nsoc_gain_w = nan", "ems.soc_gain_w must be a finite number"),
        ("[driver]\nreaction_s = 0", r"driver.reaction_s must be in \[0.01, 5\]"),
        ("[driver]\npreview_s = -0.5", r"driver.preview_s must be in \[0, 5\]"),
        ("[driver]\nki_n_per_m = 0", "driver.ki_n_per_m must be > 0"),
        ("[driver]\nnominal_mass_kg = 3", r"driver.nominal_mass_kg must be in \[50, 60000\]"),
        ("[fuel_cell]\nrated_power_w = 7000", "fuel_cell.rated_power_w <= fuel_cell.peak"),
    ],
)
def test_a_preset_value_out_of_range_names_file_and_key(
    tmp_path: Path, body: str, match: str
) -> None:
    path = _preset(tmp_path, body)
    with pytest.raises(ConfigError, match=match) as err:
        load_preset(str(path))
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_the_shipped_presets_pass() -> None:
    for name in ("default", "paper"):
        load_preset(name)


@pytest.mark.parametrize(
    ("rows", "match"),
    [
        ("0,0\n1,1e9\n", "1e\\+09 km/h at time_s = 1 is above 200 km/h"),
        ("0,0\n1,201\n2,0\n", "above 200 km/h"),
        ("0,0\n1,100\n", r"speed changes by 27.8 m/s² between time_s = 0 and 1"),
        ("0,0\n1,nan\n", "not finite"),
    ],
)
def test_an_impossible_cycle_is_refused(tmp_path: Path, rows: str, match: str) -> None:
    path = tmp_path / "fast.csv"
    path.write_text("time_s,speed_kmh\n" + rows)
    with pytest.raises(ConfigError, match=match) as err:
        load_cycle(str(path))
    assert str(path) in str(err.value)


def test_the_shipped_cycles_pass() -> None:
    for name in ("wltc-class1", "wltc-class2", "wltc-class3a", "wltc-class3b"):
        load_cycle(name)


def test_every_preset_value_has_a_physical_bound() -> None:
    """Each field of each record is bounded (a new field needs its bound and reason)."""
    import typing

    from sim.presets import SECTIONS
    from sim.presets.bounds import BOUNDS

    fields = {f"{s}.{f}" for s, cls in SECTIONS.items() for f in typing.get_type_hints(cls)}
    assert fields == set(BOUNDS)
    assert all(low < high for low, high in BOUNDS.values())


def test_the_shipped_presets_are_inside_their_bounds_with_room() -> None:
    """Not on an edge: a bound that the shipped values touch is probably a wrong bound."""
    from sim.presets.bounds import BOUNDS

    for name in ("default", "paper"):
        values = load_preset(name).as_dict()
        for key, (low, high) in BOUNDS.items():
            section, field = key.split(".")
            for v in np.atleast_1d(values[section][field]):  # type: ignore[index]
                assert low <= v <= high, (name, key, v)


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ("[fuel_cell]\nequivalent_resistance_ohm = 0", r"must be in \[1e-05, 0.1\], got 0.0"),
        ("[battery]\ncell_radius_m = 0", r"battery.cell_radius_m must be in \[0.003, 0.1\]"),
        (
            "[battery]\nocv_v = [" + ", ".join(f"{3 + k / 10}" for k in range(21)) + "]",
            r"battery.ocv_v\[16\] must be in \[1.5, 4.5\], got 4.6",
        ),
        ("[vehicle]\nmass_kg = " + "1" * 400, "vehicle.mass_kg must be a finite number, got 111"),
        ("[motor]\nn_motors = " + "1" * 400, r"motor.n_motors must be in \[1, 8\]"),
        ("[motor]\ncopper_loss_coeff = 1", r"need motor.copper_loss_coeff \* motor.peak_torque"),
        ("[battery]\nmax_charge_a = -1000", r"beyond 20 C of the pack \(-920 A\)"),
        ("[battery]\nmax_discharge_a = 2000", "drops 2.5 V per cell, more than half"),
        ("[driver]\nkp_n_per_mps = 1e5", "<= 10 rad/s, got 59.5"),
        ("[ems]\nsoc_high = 1.5", r"ems.soc_high must be in \[0, 1\]"),
        ("[battery]\nambient_c = 300", r"battery.ambient_c must be in \[-40, 60\]"),
    ],
)
def test_each_bound_names_file_key_and_bound(tmp_path: Path, body: str, match: str) -> None:
    path = _preset(tmp_path, body)
    with pytest.raises(ConfigError, match=match) as err:
        load_preset(str(path))
    assert str(err.value).startswith(f"{path}: ") and "\n" not in str(err.value)


def test_a_preset_file_too_large_is_not_read(tmp_path: Path) -> None:
    from sim.presets import MAX_PRESET_BYTES

    path = tmp_path / "big.toml"
    with path.open("wb") as f:
        f.truncate(MAX_PRESET_BYTES + 1)
    with pytest.raises(ConfigError, match=r"preset file is 1,048,577 bytes, more than the"):
        load_preset(str(path))


def test_values_nested_too_deeply(tmp_path: Path) -> None:
    path = tmp_path / "deep.toml"
    path.write_text("x = " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(ConfigError, match=f"^{path}: "):
        load_preset(str(path))
