"""What the Live screen says, read off the screen at 80×24 and 120×36 as an operator sees it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from console.tui.app import XilbenchApp
from link.run import SampleBatch
from tests.console.console_helpers import screen_text

SIZES = pytest.mark.parametrize("size", [(80, 24), (120, 36)], ids=["80x24", "120x36"])


def fill_a1(app: Any) -> None:
    """An A1 run 30 s in: both modules in one process, its rtt_s column zeros (the signals
    table's layout), as ``link.runs.direct_run`` streams it."""
    m = app.model
    m.begin("A1", "accelerated", {"I+II": "in-process"})
    m.clock = lambda: (m.started_at or 0.0) + 3.0
    m.started("20261213-080000-A1-aaaa", Path("runs/x"), 600.0)
    t = np.arange(3000) * 0.01
    cols = {
        "vehicle_speed_mps": 5 + np.sin(t), "vehicle_speed_ref_mps": 5 + np.sin(t),
        "fc_power_w": 2e4 + 0 * t, "battery_power_w": 1e3 * np.sin(t),
        "battery_soc_pct": 60 - 1e-5 * t, "motor_torque_nm": 50 * np.sin(t),
        "rtt_s": 0 * t,
    }  # fmt: skip
    m.ingest([SampleBatch(t, cols)], [])
    app.action_tab("live")
    app.live_pane.page = 1  # a short terminal shows the roundtrip on the second page
    app.live_pane.show(m, [])


@SIZES
async def test_a1_shows_no_link_and_no_roundtrip(tmp_path: Path, size: tuple[int, int]) -> None:
    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=size) as pilot:
        await pilot.pause()
        fill_a1(app)
        await pilot.pause()
        screen = screen_text(app)
        assert "RTT   — (no link in this run)" in screen
        assert "RTT   now" not in screen and "p99" not in screen
        assert app.model.rtt.received == 0 and app.model.series("rtt_s") is None
        # the plot's title says so (as much of it as fits the plot's width)
        want = "Roundtrip — no link" if size == (80, 24) else "Roundtrip delay — no link in this"
        assert want in screen


def fill_a1_baseline(app: Any) -> None:
    """An accelerated A1 30 s in beside a baseline of the same cycle (its traces offset)."""
    from console.overlay import Baseline

    t = np.arange(3000) * 0.01
    cols = {
        "vehicle_speed_mps": 5 + np.sin(t), "fc_power_w": 2e4 + 0 * t,
        "battery_power_w": 1e3 * np.sin(t), "battery_soc_pct": 60 - 1e-5 * t,
        "motor_torque_nm": 50 * np.sin(t),
    }  # fmt: skip
    tol = {"vehicle_speed_mps": 0.556, "fc_power_w": 1e3, "battery_power_w": 500.0,
           "motor_torque_nm": 5.0}  # fmt: skip
    base = Baseline("20261213-070000-A1-base", "A1", cols, tol)
    m = app.model
    m.begin("A1", "accelerated", {"I+II": "in-process"}, baseline=base)
    m.clock = lambda: (m.started_at or 0.0) + 3.0
    m.started("20261213-080000-A1-aaaa", Path("runs/x"), 600.0)
    live = {k: v + {"battery_power_w": 800.0, "motor_torque_nm": 4.0}.get(k, 0.1)
            for k, v in cols.items()}  # fmt: skip
    live["vehicle_speed_ref_mps"] = cols["vehicle_speed_mps"]
    m.ingest([SampleBatch(t, live)], [])
    app.action_tab("live")
    app.live_pane.show(m, [])


@SIZES
async def test_plot_titles_name_the_deviation_with_unit_and_level_word(
    tmp_path: Path, size: tuple[int, int]
) -> None:
    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=size) as pilot:
        await pilot.pause()
        fill_a1_baseline(app)
        await pilot.pause()
        screen = screen_text(app)
        # every plot on screen shows its title: a level as a word, Δrms with its unit
        assert "Δ800 W" not in screen  # (the display unit, not the signal's)
        if size[0] < 100:  # some 26 cells a plot: short names, the level still a word
            for title in ("Speed Δ0.36 km/h HIGH", "FC Δ0.0001 kW HIGH", "Battery Δ0.8 kW MIDDLE"):
                assert title in screen, title
        else:
            for title in ("Speed · Δrms 0.36 km/h, HIGH so far",
                          "FC · Δrms 0.0001 kW, HIGH so far",
                          "Battery · Δrms 0.8 kW, MIDDLE so far",
                          "Torque · Δrms 4 N·m, HIGH so far"):  # fmt: skip
                assert title in screen, title
        assert "RTF 10.0×" in screen  # accelerated: its real-time factor


def fill_b2_paced(app: Any, lag_s: float) -> None:
    """A real-time B2 that started 5 s ago (start-up) and now trails the wall by ``lag_s``."""
    from tests.console.console_helpers import fill_b2

    fill_b2(app)  # 30 s simulated; its clock stands at the start
    m = app.model
    m.pace_origin = (m.started_at - 30.0, 0.0)  # first samples 30 s of wall time ago
    m.clock = lambda: (m.started_at or 0.0) + lag_s
    app.live_pane.show(m, [])


@SIZES
async def test_real_time_run_says_on_pace_or_how_late(
    tmp_path: Path, size: tuple[int, int]
) -> None:
    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=size) as pilot:
        await pilot.pause()
        fill_b2_paced(app, 0.3)
        await pilot.pause()
        screen = screen_text(app)
        assert "on pace" in screen and "RTF" not in screen
        fill_b2_paced(app, 2.5)
        await pilot.pause()
        assert "late 2.5 s" in screen_text(app)


@SIZES
async def test_nothing_is_clipped_or_wrapped(tmp_path: Path, size: tuple[int, int]) -> None:
    from textual.widgets import Select
    from textual.widgets._toast import Toast

    from tests.console.console_helpers import fill_b2

    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=size, notifications=True) as pilot:
        await pilot.pause()
        screen = screen_text(app)
        for whole in ("Environment", "sim + MiniHiL", "accel.  ", "wltc-class3b",
                      "none|serve|URL", "software|if:channel", "default"):  # fmt: skip
            assert whole in screen, whole
        app.query_one("#mode", Select).value = "realtime"
        await pilot.pause()
        assert "runs here    no — accelerated only" in screen_text(app)  # inside its box
        fill_b2(app)
        m = app.model  # two nodes, one of them late: the longest loop line there is
        m.health.update({"II late": 3.0, "II worst ms": 25.9, "I worst ms": 12.4})
        app.live_pane.show(m, [])
        await pilot.pause()
        rows = screen_text(app).splitlines()
        (k,) = [i for i, row in enumerate(rows) if "loop  I late" in row]
        assert "bench shaft" in rows[k + 1]  # the loop line did not wrap onto the next row
        assert "Speed [km/h]" in screen_text(app)  # and the plots keep their titles
        app.notify("run 20261213-080000-B2-aaaa complete", title="Run")
        await pilot.pause(0.2)
        await pilot.pause()
        (toast,) = app.screen.query(Toast)
        log = app.query_one("#log").region
        assert not toast.region.overlaps(log)  # the newest events stay readable


@SIZES
async def test_every_cycle_name_is_whole_in_setup_and_in_the_runs_table(
    tmp_path: Path, size: tuple[int, int]
) -> None:
    """At 80 columns the runs table scrolled its cycle off as "wltc-cl"; the Setup select
    holds each shipped name, and a CSV cycle is stored by its file's stem."""
    from textual.widgets import DataTable, Select

    from console.tui.setup_pane import CYCLES
    from tests.console.console_helpers import write_run

    names = (*CYCLES, "my_city_loop")  # the last: `--cycle my_city_loop.csv`
    for i, name in enumerate(names):
        write_run(tmp_path, f"20261213-08000{i}-A1-aaa{i}", cycle=name, mode="realtime")
    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=size) as pilot:
        await pilot.pause()
        for name in CYCLES:
            app.query_one("#cycle", Select).value = name
            await pilot.pause()
            (row,) = [r for r in screen_text(app).splitlines() if " Cycle " in r]
            assert f" {name} " in row, row
        app.action_tab("runs")
        await pilot.pause()
        await pilot.pause()
        table = app.query_one("#runs-table", DataTable)
        assert table.row_count == len(names)
        assert table.virtual_size.width <= table.size.width  # nothing off to the side
        screen = screen_text(app)
        for i, name in enumerate(names):
            (row,) = [r for r in screen.splitlines() if f"-A1-aaa{i}" in r]
            assert f" {name} " in row, row
        assert ("Date (UTC)" in screen) is (size[0] >= 100)  # the run id says it at 80
