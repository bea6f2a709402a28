"""The baseline beside the live run: its traces on the same sim_time, the deviation and its
running RMSE, in the recording (Rerun) and on the console's Live tab."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from textual.widgets import Input

from console.baselines import set_baseline
from console.overlay import Baseline, DeviationTracker, load_baseline
from console.rerun.streams import OVERLAY_EVERY
from console.tui.app import XilbenchApp
from link.plan.configs import load_configurations
from store import RECORDING, iter_runs, load_run
from tests.conftest import run_folder, xilbench
from tests.console.console_helpers import read_scalars, read_text_log


def test_deviation_and_running_rmse() -> None:
    k = np.arange(1000)
    base = Baseline("b", "A1", {"fc_power_w": np.sin(k * 0.01)}, {"fc_power_w": 0.3})
    tracker = DeviationTracker(base)
    t = k * 0.01
    dev = tracker.add(t[:600], {"fc_power_w": np.sin(t[:600]) + 0.2})
    np.testing.assert_allclose(dev["fc_power_w"], 0.2)
    assert tracker.rmse("fc_power_w") == pytest.approx(0.2)
    assert tracker.level("fc_power_w") == "high"
    # past the baseline's end: no deviation, the RMSE is of what could be compared
    dev = tracker.add(np.arange(990, 1010) * 0.01, {"fc_power_w": np.full(20, 5.0)})
    assert np.isnan(dev["fc_power_w"][10:]).all()
    assert tracker.level("fc_power_w") == "low"
    bt, cols = base.window(1.0, 1.05)
    np.testing.assert_allclose(bt, [1.0, 1.01, 1.02, 1.03, 1.04, 1.05])
    assert len(cols["fc_power_w"]) == 6
    assert tracker.rmse("vehicle_speed_mps") is None


def test_no_baseline_or_other_cycle_means_no_overlay(tmp_path: Path) -> None:
    cfg = load_configurations()["A2"]
    assert load_baseline(tmp_path, cfg, "wltc-class3b") == (
        None, "no baseline marked for group A1: no live comparison")  # fmt: skip
    set_baseline(tmp_path, "A1", "nope")
    base, note = load_baseline(tmp_path, cfg, "wltc-class3b")
    assert base is None and "not usable" in note


@pytest.fixture(scope="module")
def baseline_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    runs = tmp_path_factory.mktemp("overlay")
    base = run_folder(xilbench("run", "A1", "--duration", "20", "--runs-dir", runs))
    set_baseline(runs, "A1", base.name)
    return base


def test_recording_holds_baseline_and_deviation(baseline_run: Path) -> None:
    runs = baseline_run.parent
    args = ("run", "A1", "--duration", "20", "--preset", "paper", "--runs-dir", runs)
    live = load_run(run_folder(xilbench(*args)))
    base = load_run(baseline_run)
    rrd = live.path / RECORDING
    # At 10 Hz (OVERLAY_EVERY): every 10th exchange of the baseline, and of the deviation the
    # exchange farthest off in each 0.1 s (its peaks are kept).
    t_b, v_b = read_scalars(rrd, "/baseline/vehicle_speed_mps")
    k_b = np.rint(t_b / 0.01).astype(int)
    np.testing.assert_array_equal(k_b, np.arange(0, len(base.signals), OVERLAY_EVERY))
    np.testing.assert_allclose(v_b, base.signals["vehicle_speed_mps"].to_numpy()[k_b])
    t_d, dev = read_scalars(rrd, "/deviation/fc_power_w/value")
    expected = live.signals["fc_power_w"].to_numpy() - base.signals["fc_power_w"].to_numpy()
    k_d = np.rint(t_d / 0.01).astype(int)
    np.testing.assert_allclose(dev, expected[k_d])
    assert len(k_d) == len(k_b) and (np.diff(k_d) > 0).all()
    bins = np.maximum(0, np.searchsorted(k_b, np.arange(len(expected))))  # bin = next k_b
    for b in (1, len(k_b) // 2, len(k_b) - 1):
        assert abs(dev[b]) == np.abs(expected[bins == b]).max()
    _, rmse = read_scalars(rrd, "/deviation/fc_power_w/rmse")
    assert rmse[-1] == pytest.approx(np.sqrt(np.mean(expected**2)))
    log = read_text_log(rrd)
    assert any(line.startswith(f"baseline {base.run_id} (A1) overlaid") for line in log)
    assert any(line.startswith("level so far fc_power_w:") for line in log)


async def test_live_tab_shows_baseline_and_deviation(baseline_run: Path) -> None:
    runs = baseline_run.parent
    app = XilbenchApp(runs_dir=runs)
    async with app.run_test(size=(120, 36)) as pilot:
        app.query_one("#duration", Input).value = "20"
        app.query_one("#preset", Input).value = "paper"
        await pilot.press("s")
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert app.model.state == "complete"
        assert app.model.baseline is not None and app.model.baseline.run_id == baseline_run.name
        tracker = app.model.deviation
        assert tracker is not None
        run = max(iter_runs(runs), key=lambda r: r.run_id)
        expected = (
            run.signals["fc_power_w"].to_numpy()
            - load_run(baseline_run).signals["fc_power_w"].to_numpy()
        )
        assert tracker.rmse("fc_power_w") == pytest.approx(np.sqrt(np.mean(expected**2)))
        title = app.query_one("#plot-fc").plt._active.monitor.title  # type: ignore[attr-defined]
        assert "Δrms" in str(title)
        base = app.model.baseline_series("fc_power_w")
        assert base is not None and len(base[0]) > 0
