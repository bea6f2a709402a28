"""FMUs over the nodes: A2 with the project's Module II as an FMU against A2 built-in (same
transparency levels, deviation RMS within 1e-6 of each signal's range), and a vehicle not
ours as node II. The controller names the FMU; its local node gets it on its command line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from analysis.inputs import DEFAULT_SIGNALS
from analysis.transparency import compare_runs
from link.run import RunRequest, execute_run
from sim.errors import RunAbortedError
from store import StoredRun, load_run
from tests.fmu.conftest import BuiltFmus

pytestmark = pytest.mark.slow
DURATION = 40.0


def run(tmp: Path, config: str, fmus: dict[str, Path] | None = None, **kw: object) -> StoredRun:
    req = RunRequest(
        config=config, duration_s=DURATION, runs_dir=tmp / "runs", fmus=fmus or {}, **kw
    )  # type: ignore[arg-type]
    return load_run(execute_run(req, None, None))


def test_a2_with_the_module_ii_fmu_matches_a2_builtin(tmp_path: Path, fmus: BuiltFmus) -> None:
    base = run(tmp_path, "A1")
    builtin = run(tmp_path, "A2")
    fmu = run(tmp_path, "A2", {"II": fmus.module_ii_mapping})
    assert builtin.status == fmu.status == "complete"
    for signal in DEFAULT_SIGNALS:
        ref, got = builtin.signals[signal].to_numpy(), fmu.signals[signal].to_numpy()
        rms = float(np.sqrt(np.mean((got - ref) ** 2)))
        assert rms <= 1e-6 * float(np.ptp(ref)), signal
    assert "fmu_accel_mps2" in fmu.signals.columns
    assert fmu.meta["plan"]["fmus"]["II"]["name"] == "XilModuleII"
    levels = [compare_runs([r], base).levels() for r in (builtin, fmu)]
    assert levels[0] == levels[1]
    # The drivetrain FMU on node II: the same arithmetic, the same run to the last bit.
    drive = run(tmp_path, "A2", {"drivetrain": fmus.drivetrain_mapping})
    for signal in DEFAULT_SIGNALS:
        np.testing.assert_array_equal(drive.signals[signal], builtin.signals[signal], signal)


def test_a_vehicle_not_ours_as_node_ii_lags_its_own_a1_run(tmp_path: Path, fmus: BuiltFmus) -> None:
    a1 = run(tmp_path, "A1", {"II": fmus.simple_mapping})
    a2 = run(tmp_path, "A2", {"II": fmus.simple_mapping})
    assert a1.status == a2.status == "complete"
    v1, v2 = a1.signals["vehicle_speed_mps"].to_numpy(), a2.signals["vehicle_speed_mps"]
    ref = a2.signals["vehicle_speed_ref_mps"].to_numpy()
    # A2's delay makes the speed lag, yet the driver keeps the car near the cycle.
    assert not np.array_equal(v1, v2.to_numpy())
    assert np.max(np.abs(v2.to_numpy() - ref)) < 2.0
    t = a2.signals["time_s"].to_numpy()
    assert t[np.argmax(v2.to_numpy() > 0.1)] > t[np.argmax(v1 > 0.1)]
    assert a2.signals["motor_torque_nm"].isna().all()  # the mapping cannot provide it


REALTIME = pytest.mark.wallclock  # the host to itself, as the bench's (tests/wallclock.py)
SLACK = "step_budget_s = 0.03\n"  # a loaded host's stall is no fault; the 50 ms sleep is


@REALTIME
def test_a_step_past_its_real_time_budget_aborts_the_run_with_its_data(
    tmp_path: Path, fmus: BuiltFmus
) -> None:
    from tests.fmu import models

    hang = fmus.mapping(
        "hang.toml",
        models.MODULE_II_MAPPING,
        fmus.module_ii,
        "[parameters]\nfault_mode = 3.0\nfault_t = 0.5\n",  # doStep sleeps 50 ms from 0.5 s
        budget=SLACK,
    )
    req = RunRequest(
        config="A2", duration_s=3.0, mode="realtime", runs_dir=tmp_path, fmus={"II": hang}
    )
    words = r"node II: FMU XilModuleII \(XilModuleII.fmu\): doStep at t = 0.50 s took .* past"
    with pytest.raises(RunAbortedError, match=words + r" its real-time budget of 30.0 ms"):
        execute_run(req, None, None)
    run = load_run(next(tmp_path.iterdir()))
    assert run.status == "aborted" and 0 < len(run.signals) < 300


def test_an_fmu_module_i_drives_the_bench_and_its_fault_stops_it_safely(
    tmp_path: Path, fmus: BuiltFmus
) -> None:
    from tests.fmu.module_i_c import MODULE_I_MAPPING

    builtin = run(tmp_path, "B1", mode="accelerated")
    fmu = run(tmp_path, "B1", {"I": fmus.module_i_mapping}, mode="accelerated")
    assert fmu.status == builtin.status == "complete"
    for signal in ("vehicle_speed_mps", "fc_power_w", "bench_drive_torque_nm"):
        np.testing.assert_array_equal(fmu.signals[signal], builtin.signals[signal], signal)
    assert builtin.signals["vehicle_speed_mps"].max() > 1.0
    fault = fmus.mapping("fault_i.toml", MODULE_I_MAPPING, fmus.module_i_mapping.with_name(
        "XilModuleI.fmu"), "[parameters]\nfault_mode = 1.0\nfault_t = 20.0\n")  # fmt: skip
    req = RunRequest(config="B1", duration_s=DURATION, mode="accelerated",
                     runs_dir=tmp_path / "fault", fmus={"I": fault})  # fmt: skip
    # In one process (accelerated B1) or on node I, the fault is named by the FMU and the call.
    with pytest.raises(RunAbortedError, match=r"FMU XilModuleI .*doStep failed at t = 20"):
        execute_run(req, None, None)
    aborted = load_run(next((tmp_path / "fault").iterdir()))
    assert aborted.status == "aborted" and 1500 < len(aborted.signals) <= 2000
    bench = aborted.meta["bench"]
    assert bench["safe_stops"] and bench["faults_seen"] == []  # zero torque, no bench fault


@REALTIME
def test_an_fmu_call_that_never_returns_ends_its_node_and_the_run(
    tmp_path: Path, fmus: BuiltFmus
) -> None:
    from tests.fmu import models

    hang = fmus.mapping(
        "forever.toml",
        models.MODULE_II_MAPPING,
        fmus.module_ii,
        "[parameters]\nfault_mode = 5.0\nfault_t = 1.0\n",  # doStep sleeps an hour from 1 s
        budget=SLACK,
    )
    req = RunRequest(
        config="A2", duration_s=6.0, mode="realtime", runs_dir=tmp_path, fmus={"II": hang}
    )
    words = r"lost node II .*XilModuleII.fmu\): doStep at t = 1.00 s has not returned after 1 s"
    with pytest.raises(RunAbortedError, match=words):
        execute_run(req, None, None)
    run = load_run(next(tmp_path.iterdir()))
    assert run.status == "aborted" and 100 <= len(run.signals) < 601  # ended early, data kept
