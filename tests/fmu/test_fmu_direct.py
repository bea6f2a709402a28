"""A1 with FMUs: the project's Module II and drivetrain as C FMUs reproduce the built-in models
bit for bit; a vehicle FMU not ours in structure gives a physically sensible run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from link.run import RunRequest, execute_run
from store import load_run
from tests.fmu.conftest import BuiltFmus

DURATION = 60.0


def a1(tmp: Path, fmus: dict[str, Path] | None = None, duration: float = DURATION) -> Path:
    req = RunRequest(config="A1", duration_s=duration, runs_dir=tmp / "runs", fmus=fmus or {})
    return execute_run(req, None, None)


@pytest.fixture(scope="module")
def builtin(tmp_path_factory: pytest.TempPathFactory) -> pd.DataFrame:
    return load_run(a1(tmp_path_factory.mktemp("a1"))).signals


def test_module_ii_fmu_reproduces_the_builtin_a1_bit_for_bit(
    tmp_path: Path, fmus: BuiltFmus, builtin: pd.DataFrame
) -> None:
    run = load_run(a1(tmp_path, {"II": fmus.module_ii_mapping}))
    assert run.status == "complete"
    got = run.signals
    for column in builtin.columns:
        np.testing.assert_array_equal(got[column].to_numpy(), builtin[column].to_numpy(), column)
    # The recorded extra output is a column (with its unit in run.json), and nothing is NaN.
    accel = got["fmu_accel_mps2"].to_numpy()
    np.testing.assert_allclose(accel[:-1], np.diff(got["vehicle_speed_mps"]) / 0.01, atol=1e-9)
    entry = run.meta["plan"]["fmus"]["II"]
    assert entry["record"] == {"fmu_accel_mps2": "m/s2"} and entry["missing_columns"] == []
    assert entry["fmi_version"] == "2.0" and entry["name"] == "XilModuleII"
    assert len(entry["sha256"]) == 64 and len(entry["mapping_sha256"]) == 64


def test_both_modules_as_fmus_reproduce_the_builtin_a1_bit_for_bit(
    tmp_path: Path, fmus: BuiltFmus, builtin: pd.DataFrame
) -> None:
    both = {"I": fmus.module_i_mapping, "II": fmus.module_ii_mapping}
    run = load_run(a1(tmp_path, both))
    got = run.signals
    for column in builtin.columns:
        np.testing.assert_array_equal(got[column].to_numpy(), builtin[column].to_numpy(), column)
    assert run.meta["plan"]["fmus"]["I"]["missing_columns"] == []
    assert run.meta["energy"] == {}  # an FMU has no energy integrals to report


def test_drivetrain_fmu_reproduces_the_builtin_a1_bit_for_bit(
    tmp_path: Path, fmus: BuiltFmus, builtin: pd.DataFrame
) -> None:
    got = load_run(a1(tmp_path, {"drivetrain": fmus.drivetrain_mapping})).signals
    for column in builtin.columns:
        np.testing.assert_array_equal(got[column].to_numpy(), builtin[column].to_numpy(), column)


def test_a_vehicle_not_ours_runs_as_module_ii_and_follows_the_cycle(
    tmp_path: Path, fmus: BuiltFmus, builtin: pd.DataFrame
) -> None:
    run = load_run(a1(tmp_path, {"II": fmus.simple_mapping}))
    s = run.signals
    assert run.status == "complete"
    # The driver keeps the car on the cycle; power follows the sign of the torque.
    ref = s["vehicle_speed_ref_mps"].to_numpy()
    v = s["vehicle_speed_mps"].to_numpy()
    assert np.max(np.abs(v - ref)) < 1.0  # m/s
    assert v.min() >= 0.0
    x = s["distance_m"].to_numpy()
    assert np.all(np.diff(x) >= 0) and x[-1] == pytest.approx(np.sum(v) * 0.01, rel=0.02)
    p, tq = s["motor_power_w"].to_numpy(), s["torque_demand_nm"].to_numpy()
    loaded = (v > 1.0) & (np.abs(tq) > 1.0)
    assert loaded.sum() > 1000 and np.all(np.sign(p[loaded]) == np.sign(tq[loaded]))
    assert (p < 0).any()  # it regenerates when the driver brakes
    # What the mapping cannot provide is NaN, and run.json says so.
    missing = run.meta["plan"]["fmus"]["II"]["missing_columns"]
    assert set(missing) == {"motor_torque_nm", "motor_torque_total_nm", "motor_speed_rpm",
                            "road_load_n"}  # fmt: skip
    for column in missing:
        assert s[column].isna().all()
    # Not our vehicle: close to the built-in's speed trace, not equal.
    assert not np.array_equal(v, builtin["vehicle_speed_mps"].to_numpy())


def test_an_fmi3_fmu_runs_as_its_fmi2_twin(tmp_path: Path, fmus: BuiltFmus) -> None:
    two = load_run(a1(tmp_path / "2", {"II": fmus.simple_mapping}, duration=20.0))
    three = load_run(a1(tmp_path / "3", {"II": fmus.simple3_mapping}, duration=20.0))
    entry = three.meta["plan"]["fmus"]["II"]
    assert entry["fmi_version"] == "3.0" and entry["guid"].startswith("{")
    pd.testing.assert_frame_equal(two.signals, three.signals)
