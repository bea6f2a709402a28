"""Snapshots of the console's screens at 80×24 and 120×36 (pytest-textual-snapshot).

Deterministic on purpose: runs folder given relatively (no tmp path on screen), fixed run ids
and dates, no clock in the header. Update with ``pytest --snapshot-update`` after a deliberate
change of the layout.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from textual.pilot import Pilot

from console.baselines import set_baseline
from console.tui.app import XilbenchApp
from tests.console.console_helpers import fill_b2, screen_text, write_run


async def settle(pilot: Pilot[Any]) -> None:
    """Until the footer shows the keys of a running run (it is recomposed when they change)."""
    pilot.app.refresh_bindings()
    for _ in range(200):
        await pilot.pause(0.05)
        if "t Stop" in screen_text(pilot.app) and "q Quit" in screen_text(pilot.app):
            return


SIZES = pytest.mark.parametrize("size", [(80, 24), (120, 36)], ids=["80x24", "120x36"])


@pytest.fixture
def in_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.chdir(tmp_path)
    return tmp_path


@SIZES
def test_setup_screen(
    snap_compare: Callable[..., bool], in_tmp: Path, size: tuple[int, int]
) -> None:
    assert snap_compare(XilbenchApp(runs_dir=Path("runs")), terminal_size=size)


@SIZES
def test_setup_screen_not_yet_config(
    snap_compare: Callable[..., bool], in_tmp: Path, size: tuple[int, int]
) -> None:
    assert snap_compare(XilbenchApp(runs_dir=Path("runs")), press=["down"] * 4, terminal_size=size)


@SIZES
def test_runs_screen(
    snap_compare: Callable[..., bool], in_tmp: Path, size: tuple[int, int]
) -> None:
    runs = Path("runs")
    write_run(runs, "20261213-080000-A1-aaaa")
    write_run(runs, "20261213-080100-A1-bbbb")
    write_run(runs, "20261213-080200-A1-cccc", status="aborted")
    set_baseline(runs, "A1", "20261213-080000-A1-aaaa")
    assert snap_compare(XilbenchApp(runs_dir=runs), press=["3"], terminal_size=size)


@SIZES
def test_help_screen(
    snap_compare: Callable[..., bool], in_tmp: Path, size: tuple[int, int]
) -> None:
    assert snap_compare(
        XilbenchApp(runs_dir=Path("runs")), press=["question_mark"], terminal_size=size
    )


@SIZES
def test_live_screen_idle(
    snap_compare: Callable[..., bool], in_tmp: Path, size: tuple[int, int]
) -> None:
    assert snap_compare(XilbenchApp(runs_dir=Path("runs")), press=["2"], terminal_size=size)


@SIZES
def test_abort_confirmation(
    snap_compare: Callable[..., bool], in_tmp: Path, size: tuple[int, int]
) -> None:
    async def running(pilot: Pilot[Any]) -> None:
        app = pilot.app
        assert isinstance(app, XilbenchApp)
        app.model.begin("A1", "accelerated", {"I+II": "in-process"})  # as if a run were going
        app.model.clock = lambda: app.model.started_at or 0.0  # no wall time on screen
        app.action_tab("live")
        app.live_pane.show(app.model, [])
        await settle(pilot)
        await pilot.press("a")

    assert snap_compare(XilbenchApp(runs_dir=Path("runs")), run_before=running, terminal_size=size)


@SIZES
def test_compare_screen(
    snap_compare: Callable[..., bool], in_tmp: Path, size: tuple[int, int]
) -> None:
    runs = Path("runs")
    write_run(runs, "20261213-080000-A1-aaaa")
    write_run(runs, "20261213-080100-A2-bbbb", config="A2", offset=0.1)
    set_baseline(runs, "A1", "20261213-080000-A1-aaaa")

    async def compared(pilot: Pilot[Any]) -> None:
        await pilot.press("3", "c")
        await pilot.app.workers.wait_for_complete()
        # Past the screen's 0.2 s check of the tables' widths (the hint on a wide one), which
        # a fast host otherwise beats and a slow one does not.
        await pilot.pause(0.6)

    assert snap_compare(XilbenchApp(runs_dir=runs), run_before=compared, terminal_size=size)


@SIZES
def test_live_screen_running_b2(
    snap_compare: Callable[..., bool], in_tmp: Path, size: tuple[int, int]
) -> None:
    async def running(pilot: Pilot[Any]) -> None:
        await pilot.pause()  # mounted first: filled before, the switch to Live did not happen
        fill_b2(pilot.app)
        await settle(pilot)

    assert snap_compare(XilbenchApp(runs_dir=Path("runs")), run_before=running, terminal_size=size)


def fill_b2_predicted(app: Any) -> None:
    """A B2 run with the predictor after 30 s: the torque plot shows the demand as Module II
    received it (0.2 s old) and as it used it (predicted), one motor's share."""
    import numpy as np

    from link.run import SampleBatch

    m = app.model
    m.begin("B2", "realtime", {"I": "online", "II": "online"}, networked=True, bench=True,
            compensation="predictor:0.2", motors=4)  # fmt: skip
    m.clock = lambda: m.started_at or 0.0
    m.started("20261213-080000-B2-bbbb", Path("runs/x"), 600.0)
    t = np.arange(3000) * 0.01
    cols = {
        "vehicle_speed_mps": 5 + np.sin(t), "vehicle_speed_ref_mps": 5 + np.sin(t),
        "fc_power_w": 2e4 + 0 * t, "battery_power_w": 1e3 * np.sin(t),
        "battery_soc_pct": 60 - 1e-5 * t, "motor_torque_nm": 50 * np.sin(t - 0.05),
        "demand_torque_received_nm": 200 * np.sin(t - 0.2),
        "demand_torque_used_nm": 200 * np.sin(t),
    }  # fmt: skip
    m.ingest([SampleBatch(t, cols)], [])
    m.ingest_link([SampleBatch(t, {"rtt_s": 0.4 + 0.001 * np.cos(t)})])
    app.action_tab("live")
    app.live_pane.page = 1  # a short terminal shows the torque on the second page
    app.live_pane.show(m, [])


@SIZES
def test_live_screen_b2_with_predictor(
    snap_compare: Callable[..., bool], in_tmp: Path, size: tuple[int, int]
) -> None:
    async def running(pilot: Pilot[Any]) -> None:
        await pilot.pause()
        fill_b2_predicted(pilot.app)
        await settle(pilot)

    assert snap_compare(XilbenchApp(runs_dir=Path("runs")), run_before=running, terminal_size=size)
