"""The Live view's torque plot with a delay compensation: the demand Module II received and the
demand it used (predicted) beside the motor's torque; without compensation, neither. Real A2
runs (two node processes over Zenoh, accelerated) started from the Setup tab with Pilot; the
live Rerun stream (to ``rerun --save``) carries both values too."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from test_console_streaming import SavingViewer, read_saved, saving_viewer
from textual.widgets import Input, Select

from console.tui.app import XilbenchApp
from console.tui.live_pane import COUPLING_COLORS, COUPLING_TITLES, Plot
from store import iter_runs

__all__ = ["saving_viewer"]  # the fixture, used by name

SIZE = (100, 30)


def torque_lines(app: XilbenchApp) -> tuple[str, list[str], list[list[float]]]:
    """The torque plot's title, the colour of each line drawn and its values."""
    monitor = app.query_one("#plot-torque", Plot).plt._active.monitor
    return monitor.title, [c[0] for c in monitor.color if c], [list(y) for y in monitor.y]


async def run_a2(app: XilbenchApp, pilot: object, compensation: str, viewer: str = "") -> None:
    await pilot.press("1", "down")  # type: ignore[attr-defined]  # A2 over the 0.4 s link
    app.query_one("#duration", Input).value = "25"
    app.query_one("#viewer", Input).value = viewer
    app.query_one("#compensation", Select).value = compensation
    await pilot.pause()  # type: ignore[attr-defined]
    await pilot.press("s")  # type: ignore[attr-defined]
    await app.workers.wait_for_complete()
    await pilot.pause()  # type: ignore[attr-defined]
    assert app.model.state == "complete", [str(n.message) for n in app._notifications]


async def test_predicted_demand_beside_the_received_one(
    tmp_path: Path, saving_viewer: SavingViewer
) -> None:
    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        await run_a2(app, pilot, "predictor", saving_viewer.url)
        assert app.model.compensated and app.model.motors == 4
        series = app.model.coupling_series()
        assert series is not None
        t, received, used = series
        moving = t > 15.0  # the cycle starts to move at 11 s; the prediction then differs
        assert np.nanmax(np.abs(used[moving] - received[moving])) > 1.0
        # One motor's share of the wheels' demand, as the motor's own torque (Table 13).
        (run,) = list(iter_runs(tmp_path))
        stored = run.signals
        np.testing.assert_allclose(
            used[-1], stored["demand_torque_used_nm"].to_numpy()[-1] / 4, rtol=1e-9
        )
        title, colors, ys = torque_lines(app)
        assert title in COUPLING_TITLES and "got grey" in title  # the one that fits
        assert colors == ["cyan", *COUPLING_COLORS]
        got, pred = ys[1], ys[2]
        assert len(got) == len(pred) > 10 and got != pred
        # The live viewer got both, each equal to the run file's at its time.
        saving_viewer.stop()
        t_run = stored["time_s"].to_numpy()
        live = {}
        for name in ("demand_torque_received_nm", "demand_torque_used_nm"):
            t_live, live[name] = read_saved(saving_viewer.out, f"/signals/{name}")
            k = np.round(t_live / 0.01).astype(int)
            assert len(k) > 100 and k[-1] == len(t_run) - 1
            np.testing.assert_allclose(live[name], stored[name].to_numpy()[k])
        assert not np.allclose(live["demand_torque_received_nm"], live["demand_torque_used_nm"])

        # The same run without compensation: received is used, and the plot shows neither.
        await run_a2(app, pilot, "none")
        assert not app.model.compensated and app.model.coupling_series() is None
        title, colors, _ys = torque_lines(app)
        assert title.startswith("Motor torque [N·m]") and colors == ["cyan"]
