"""Drive cycles (checksums from shared/data/README.md) and preset validation."""

from pathlib import Path

import pytest

from sim.cycles import load_cycle
from sim.errors import ConfigError
from sim.presets import load_preset


@pytest.mark.parametrize(
    ("name", "points", "speed_sum", "distance_km", "vmax"),
    [
        ("wltc-class1", 1023, 29151.2, 8.098, 64.4),
        ("wltc-class2", 1801, 81536.9, 22.649, 123.1),
        ("wltc-class3a", 1801, 83496.9, 23.194, 131.3),
        ("wltc-class3b", 1801, 83758.6, 23.266, 131.3),
    ],
)
def test_shipped_cycles_match_the_regulation_checksums(name, points, speed_sum, distance_km, vmax):
    c = load_cycle(name)
    assert len(c.time_s) == points
    assert c.speed_kmh.sum() == pytest.approx(speed_sum, abs=0.05)
    assert c.distance_m() / 1000 == pytest.approx(distance_km, abs=0.0005)
    assert c.speed_kmh.max() == pytest.approx(vmax)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("t,v\n0,0\n1,2\n", "header must be"),
        ("time_s,speed_kmh\n0,0\n1,abc\n", "line 3: not a number"),
        ("time_s,speed_kmh\n0,0\n2,5\n1,3\n", "line 4: time 1.0 is not after 2.0"),
        ("time_s,speed_kmh\n0,0\n1,-3\n", "line 3: negative speed"),
        ("time_s,speed_kmh\n0,0\n", "at least two points"),
        ("time_s,speed_kmh\n1,0\n2,1\n", "must start at time_s = 0"),
    ],
)
def test_bad_cycle_csv_names_file_and_line(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "mine.csv"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as err:
        load_cycle(str(path))
    assert str(path) in str(err.value)


def test_user_cycle_loads(tmp_path: Path) -> None:
    path = tmp_path / "ramp.csv"
    path.write_text("time_s,speed_kmh\n0,0\n10,36\n20,0\n")
    c = load_cycle(str(path))
    assert c.duration_s == 20 and c.distance_m() == pytest.approx(100.0)


def test_paper_preset_holds_the_papers_values() -> None:
    p = load_preset("paper")
    assert (p.vehicle.mass_kg, p.vehicle.tyre_radius_m, p.vehicle.drag_coeff) == (1600, 0.3, 0.35)
    assert (p.vehicle.frontal_area_m2, p.vehicle.rotating_mass_factor) == (2.8, 1.05)
    assert (p.fuel_cell.internal_resistance_ohm, p.fuel_cell.equivalent_resistance_ohm) == (
        0.0003,
        0.0006,
    )
    assert (p.fuel_cell.emf_v, p.fuel_cell.equivalent_capacitance_f) == (1.037, 3.0)
    assert (p.battery.series, p.battery.parallel, p.battery.cell_capacity_as) == (
        100,
        20,
        2.3 * 3600,
    )
    assert (p.battery.max_discharge_a, p.battery.max_charge_a) == (500, -45)
    assert (p.motor.n_motors, p.motor.rated_power_w, p.motor.peak_power_w) == (4, 800, 2500)


def test_default_preset_changes_only_the_motors() -> None:
    paper, default = load_preset("paper"), load_preset("default")
    for section in ("vehicle", "fuel_cell", "driver", "ems"):
        assert getattr(paper, section) == getattr(default, section)
    assert default.motor.n_motors * default.motor.peak_power_w >= 53_000  # WLTC 3b's need


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.replace("mass_kg = 1600.0\n", ""), "missing key vehicle.mass_kg"),
        (lambda t: t.replace("mass_kg", "mas_kg"), "unknown key vehicle.mas_kg"),
        (
            lambda t: t.replace("mass_kg = 1600.0", 'mass_kg = "heavy"'),
            "vehicle.mass_kg must be a number",
        ),
        (
            lambda t: t.replace("n_motors = 4", "n_motors = 4.5"),
            "motor.n_motors must be an integer",
        ),
        (lambda t: t.replace("[driver]", "[drivr]"), "unknown key 'drivr'"),
        (
            lambda t: t.replace("initial_soc = 0.60", "initial_soc = 1.5"),
            "battery.initial_soc must be in",
        ),
        (lambda t: t + "\n[[oops", "Expected"),
    ],
)
def test_bad_preset_names_file_and_key(tmp_path: Path, edit, message: str) -> None:
    text = (Path(__file__).parents[2] / "sim" / "presets" / "paper.toml").read_text()
    path = tmp_path / "mine.toml"
    path.write_text(edit(text))
    with pytest.raises(ConfigError, match=message) as err:
        load_preset(str(path))
    assert str(path) in str(err.value)


def test_unknown_preset_name() -> None:
    with pytest.raises(ConfigError, match="unknown preset 'fast'"):
        load_preset("fast")


@pytest.mark.parametrize("name", ["paper", "default"])
def test_packed_parameters_rebuild_every_record(name: str) -> None:
    from sim.params import pack, unpack

    p = load_preset(name)
    rebuilt = unpack(pack(p))
    assert rebuilt == (p.vehicle, p.motor, p.fuel_cell, p.battery, p.driver, p.ems)
    assert len(pack(p)) == sum(
        len(r) - 1 + len(r.ocv_v) if hasattr(r, "ocv_v") else len(r) for r in rebuilt
    )
