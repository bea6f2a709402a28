"""The operator's day, driven with Textual's Pilot: real A1 runs through ``execute_run`` in the
console's worker thread, into a real runs folder and a real ``recording.rrd`` read back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from textual.widgets import Input

from console.baselines import load_baselines
from console.tui.app import XilbenchApp
from console.tui.compare_screen import CompareScreen
from console.tui.dialogs import ConfirmScreen, MarkerScreen
from console.viewer import free_port
from store import RECORDING, iter_runs
from tests.console.console_helpers import paced_run, read_scalars, read_text_log

SIZE = (100, 30)


def notes(app: XilbenchApp) -> list[str]:
    return [str(n.message) for n in app._notifications]


def screen_text(app: XilbenchApp, selector: str) -> str:
    return str(app.screen.query_one(selector).render())


async def set_field(app: XilbenchApp, field: str, value: str) -> None:
    app.query_one(f"#{field}", Input).value = value


async def finish(app: XilbenchApp, pilot: object) -> None:
    await app.workers.wait_for_complete()
    await pilot.pause()  # type: ignore[attr-defined]


async def test_run_baseline_second_run_and_compare(tmp_path: Path) -> None:
    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        await set_field(app, "duration", "6")
        await pilot.press("s")  # A1 is selected at start
        await finish(app, pilot)
        assert app.model.state == "complete", notes(app)
        assert app.model.progress == 1.0 and app.model.sim_time_s == 6.0
        assert screen_text(app, "#run-status").startswith("A1 · complete · accelerated")
        assert "sim      6.00 / 6 s" in screen_text(app, "#run-times")
        (first,) = list(iter_runs(tmp_path))
        assert first.status == "complete"

        # The recording written during the TUI run holds the run's signals.
        t, v = read_scalars(first.path / RECORDING, "/signals/vehicle_speed_mps")
        np.testing.assert_allclose(t, first.signals["time_s"].to_numpy(), atol=1e-9)
        np.testing.assert_allclose(v, first.signals["vehicle_speed_mps"].to_numpy())
        assert read_text_log(first.path / RECORDING)[-1] == "run complete"

        await pilot.press("3", "b")  # mark it as the baseline of group A1
        await pilot.pause()
        assert load_baselines(tmp_path) == {"A1": first.run_id}

        await pilot.press("1", "down")  # A2: the same models over two node processes
        await pilot.press("s")
        await finish(app, pilot)
        assert app.model.state == "complete", notes(app)
        assert screen_text(app, "#run-status").startswith("A2 · complete")
        assert app.model.rtt.mean_s is not None  # from run.json's link summary
        # fixed 0.2 s each way; "now" is the newest roundtrip that arrived live
        assert "RTT   now 400.0 mean 400.0" in screen_text(app, "#run-side")
        second = app.last_run
        assert second is not None and second != first.run_id

        await pilot.press("c")  # compare the just-finished run with the baseline
        assert isinstance(app.screen, CompareScreen)
        assert app.screen.run_id == second and app.screen.baseline_id == first.run_id
        await finish(app, pilot)
        verdict = screen_text(app, "#verdict")
        # 6 s of WLTC class 3b is standstill: the delay cannot change anything yet.
        assert verdict.startswith(
            "Verdict: A2: speed HIGH (τ ±0.5556 m/s) · FC power HIGH (τ ±300 W) · "
            "battery power HIGH (τ ±1024 W) · motor torque HIGH (τ ±13.75 N·m)"
        ), verdict
        rule = screen_text(app, "#cmp-rule")
        assert rule.startswith("Decision rule:") and "P(HIGH | RMS ≥ τ) ≤ 0.05" in rule
        tables = app.screen.query(".cmp-table")
        assert len(tables) == 2 and tables.first().row_count == 4
        await pilot.press("x")
        await pilot.pause()
        (report,) = (tmp_path / "reports").iterdir()
        assert report.read_text().startswith("# Transparency comparison")


async def test_stop_with_marker_keeps_the_data(tmp_path: Path) -> None:
    app = XilbenchApp(runs_dir=tmp_path, run_fn=paced_run)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("s")  # the whole cycle in real time: it meets the stop running
        while app.model.run_id is None:  # wait for on_start: the recorder is open
            await pilot.pause(0.05)
        await pilot.press("m")  # a marker with text: the letters go into the field
        assert isinstance(app.screen, MarkerScreen)
        await pilot.press(*"stop at", "enter")
        await pilot.press("m", "escape")  # dropped
        await pilot.press("m", "enter")  # without text
        assert app.model.active  # "s", "t", "a" typed above did not act
        await pilot.press("t")
        await finish(app, pilot)
        assert app.model.state == "stopped"  # told apart from an abort
        assert app.model.reason == "stopped by operator"
        (run,) = list(iter_runs(tmp_path))
        assert run.status == "aborted" and 0 < len(run.signals) < 180_001
        log = read_text_log(run.path / RECORDING)
        assert "operator marker 1: stop at" in log and "operator marker 2" in log
        assert "operator marker 3" not in log
        assert log[-1] == "run aborted: stopped by operator"
        assert "A1 · stopped" in screen_text(app, "#run-status")


async def test_abort_asks_first(tmp_path: Path) -> None:
    app = XilbenchApp(runs_dir=tmp_path, run_fn=paced_run)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("s")
        await pilot.press("a")
        assert isinstance(app.screen, ConfirmScreen)
        await pilot.press("n")
        assert not isinstance(app.screen, ConfirmScreen)
        assert app.model.active
        await pilot.press("a", "y")
        await finish(app, pilot)
        assert app.model.state == "aborted" and app.model.reason == "aborted by operator"
        assert "aborted by operator" in screen_text(app, "#run-note")


async def test_bad_preset_is_a_notification_not_a_crash(tmp_path: Path) -> None:
    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        await set_field(app, "preset", "no-such-preset")
        await set_field(app, "duration", "2")
        await pilot.press("s")
        await finish(app, pilot)
        assert app.model.state == "idle"  # refused in Setup, before anything starts
        assert any("no-such-preset" in n for n in notes(app)), notes(app)
        assert list(iter_runs(tmp_path)) == []
        await set_field(app, "preset", "default")  # the console still works
        await pilot.press("s")
        await finish(app, pilot)
        assert app.model.state == "complete"


async def test_unreachable_viewer_is_a_notification(tmp_path: Path) -> None:
    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        url = f"rerun+http://127.0.0.1:{free_port()}/proxy"
        await set_field(app, "viewer", url)
        await pilot.press("s")
        await pilot.pause()
        assert notes(app) == [f"Rerun viewer {url}: cannot connect (Connection refused)"]
        assert app.model.state == "idle"
