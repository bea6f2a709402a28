"""A console that is safe to drive: quitting stops a run in order, keys in a field stay in the
field, refusals come before anything is written, and errors read as words."""

from __future__ import annotations

import asyncio
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from textual.widgets import Input, Select, TabbedContent

from console.tui.app import XilbenchApp
from console.tui.dialogs import ConfirmScreen
from console.tui.live_pane import bench_lines, nice_range
from link.run import SampleBatch
from store import iter_runs
from tests.console.console_helpers import fill_b2, footer_keys, paced_run, screen_text

SIZE = (100, 30)


def notes(app: XilbenchApp) -> list[str]:
    return [str(n.message) for n in app._notifications]


def leftovers(runs: Path) -> list[str]:
    """Everything in the runs folder, hidden staging folders included."""
    return sorted(p.name for p in runs.iterdir()) if runs.exists() else []


async def settled_text(app: XilbenchApp, pilot: Any, marker: str, timeout_s: float = 20) -> str:
    """The screen once ``marker`` and the footer show (the footer is recomposed when the keys
    change, and a loaded machine may need a few more frames)."""
    for _ in range(int(timeout_s / 0.05)):
        text = screen_text(app)
        if marker in text and "q Quit" in text:
            return text
        await pilot.pause(0.05)
    return screen_text(app)


async def wait_running(app: XilbenchApp, pilot: Any) -> None:
    while app.model.run_id is None or not app.model.samples:
        await pilot.pause(0.05)


@pytest.mark.parametrize("key", ["q", "ctrl+c"])
async def test_quit_during_a_run_asks_then_stops_in_order(tmp_path: Path, key: str) -> None:
    app = XilbenchApp(runs_dir=tmp_path, run_fn=paced_run)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("s")
        await wait_running(app, pilot)
        await pilot.press(key)
        assert isinstance(app.screen, ConfirmScreen)
        await pilot.press("n")  # not now: the run goes on
        assert app.model.active and app.is_running
        await pilot.press(key, "y")
        assert app.quit_after_run
        if app.model.state == "stopping":  # (an A1 may already have stopped)
            assert "stopping" in str(app.query_one("#run-note").render())
        for _ in range(400):
            if not app.is_running:
                break
            await asyncio.sleep(0.05)
        assert not app.is_running  # it quit once the run had stopped
    (run,) = list(iter_runs(tmp_path))
    assert run.status == "aborted" and run.meta["reason"] == "stopped by operator (console closed)"
    assert 0 < len(run.signals) < 180_001  # the data so far is kept


async def test_quit_when_idle_quits_at_once(tmp_path: Path) -> None:
    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("q")
        await pilot.pause()
        assert not app.is_running


async def test_letters_typed_in_a_field_never_act(tmp_path: Path) -> None:
    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        app.query_one("#viewer", Input).focus()
        await pilot.press(*"serve", "q", "3", "e", "t")
        await pilot.pause()
        assert app.query_one("#viewer", Input).value == "serveq3et"
        assert app.model.state == "idle" and app.is_running
        assert app.query_one(TabbedContent).active == "setup"
        assert "s" not in footer_keys(app) and "q" not in footer_keys(app)
        app.query_one("#mode", Select).focus()  # a Select takes no letters: still no start
        await pilot.press("s", "e")
        await pilot.pause()
        assert app.model.state == "idle" and leftovers(tmp_path) == []
        await pilot.press("escape")  # keys back to the table
        assert app.focused is app.query_one("#configs")
        assert "s" in footer_keys(app)


async def test_start_switches_to_live_and_says_it_is_compiling(tmp_path: Path) -> None:
    release = threading.Event()

    def slow_start(request: Any, observer: Any, stop: Any) -> Path:
        release.wait(10)  # as the first run compiles its models
        return paced_run(request, observer, stop)

    app = XilbenchApp(runs_dir=tmp_path, run_fn=slow_start)
    async with app.run_test(size=SIZE) as pilot:
        app.query_one("#duration", Input).value = "1"
        await pilot.press("s")
        await pilot.pause()
        assert app.query_one(TabbedContent).active == "live"
        note = str(app.query_one("#run-note").render())
        assert note.startswith("starting ") and note.endswith(" s — compiling models"), note
        release.set()
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert app.model.state == "complete"
        assert str(app.query_one("#run-note").render()) == ""


async def test_a1_in_real_time_is_refused_in_setup_with_its_reason(tmp_path: Path) -> None:
    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        app.query_one("#mode", Select).value = "realtime"
        await pilot.pause()
        details = str(app.query_one("#config-details").render())
        assert "runs here    no — accelerated only\n" in details + "\n"  # fits its box
        await pilot.press("s")
        await pilot.pause()
        (note,) = notes(app)
        assert "accelerated only" in note and "A2 for a real-time run" in note
        assert app.model.state == "idle" and leftovers(tmp_path) == []
        assert app.query_one(TabbedContent).active == "setup"


@pytest.mark.parametrize(
    ("url", "words"),
    [
        ("rerun+http://127.0.0.1:9876", "the path must be /proxy"),
        ("http://127.0.0.1:9876/proxy", "scheme rerun+http"),
        ("rerun+http://127.0.0.1:99999/proxy", "not a URL"),
    ],
)
async def test_bad_viewer_url_is_refused_before_anything_is_written(
    tmp_path: Path, url: str, words: str
) -> None:
    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        app.query_one("#viewer", Input).value = url
        await pilot.press("s")
        await pilot.pause()
        (note,) = notes(app)
        assert words in note and "Error" not in note
        assert app.model.state == "idle" and leftovers(tmp_path) == []


async def test_unexpected_errors_read_as_words(tmp_path: Path) -> None:
    def broken_run(request: Any, observer: Any, stop: Any) -> Path:
        raise RuntimeError("invalid endpoint")

    def broken_recorder(request: Any) -> None:
        raise RuntimeError("no such sink")

    app = XilbenchApp(runs_dir=tmp_path, run_fn=broken_run, recorder_factory=broken_recorder)
    async with app.run_test(size=SIZE) as pilot:
        app.query_one("#duration", Input).value = "1"
        await pilot.press("s")
        await pilot.pause()
        assert notes(app) == ["the run was not started: no such sink"]
        app.recorder_factory = lambda request: None
        await pilot.press("s")
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert app.model.state == "failed"
        last = notes(app)[-1]
        assert last.startswith("an internal error stopped it (invalid endpoint)")
        assert "RuntimeError" not in last and leftovers(tmp_path) == []


def test_bench_readout_has_names_units_and_fixed_precision() -> None:
    from console.tui.live import LiveModel

    m = LiveModel()
    m.begin("B1", "realtime", bench=True)
    m.started("r", Path("r"), 10.0)
    m.ingest([SampleBatch(np.array([0.0]), {"bench_shaft_speed_rpm": np.array([812.46]),
              "bench_drive_torque_nm": np.array([2.0]), "bench_load_torque_nm": np.array([-0.5]),
              "bench_drive_winding_c": np.array([40.0]), "bench_load_winding_c": np.array([38.25]),
              "bench_drive_torque_cmd_nm": np.array([2.0])})], [])  # fmt: skip
    first, second = bench_lines(m)
    assert first == "bench shaft  812 rpm  drive +2.00  load -0.50 N·m"
    assert second == "      windings  40.0 /  38.2 °C · driving"
    m.finished("aborted", "stopped by operator")
    assert m.state == "stopped" and bench_lines(m)[1].endswith("· zero torque")
    m.begin("A2", "accelerated")
    assert bench_lines(m) == ("bench — (no bench in A2)", "")


def test_plot_ranges_give_readable_ticks() -> None:
    lo, hi, decimals = nice_range(59.998, 60.0)  # an SOC that barely moves
    assert hi - lo >= 0.599 and decimals == 1
    assert nice_range(0.0, 80.0)[2] == 0


@pytest.mark.parametrize("size", [(80, 24), (120, 36)])
async def test_live_screen_is_readable(tmp_path: Path, size: tuple[int, int]) -> None:
    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=size) as pilot:
        fill_b2(app)
        await pilot.pause()
        text = await settled_text(app, pilot, "Speed [km/h]")
        lines = text.splitlines()
        assert len(lines) == size[1] and all(len(ln) <= size[0] for ln in lines)
        for expected in (
            "B2 · running · realtime",
            "sim     29.99 / 600 s",
            "RTT   now 400.1 mean 400.0 p99 401.0 ms loss 0.00%",
            "bench shaft 1264 rpm  drive +3.20  load -1.10 N·m",
            "windings  41.2 /  39.9 °C · driving",
            "WLTP 1",
            "Speed [km/h] · ref grey",
            "Fuel cell power [kW]",
            "Events",
            "q Quit",
            "t Stop",
        ):
            assert expected in text, f"{expected!r} missing at {size}:\n{text}"
        assert "60.000000" not in text
        if size == (80, 24):  # three plots at a time; p shows the others
            assert "Battery SOC" not in text and "p Plots" in text
            await pilot.press("p")
            await pilot.pause()
            text = await settled_text(app, pilot, "Battery SOC")
            assert "Battery SOC [%]" in text and "Roundtrip delay [ms]" in text
        else:
            assert "Battery SOC [%]" in text and "p Plots" not in text


@pytest.mark.parametrize("size", [(80, 24), (120, 36)])
async def test_setup_and_runs_are_readable(
    tmp_path: Path, size: tuple[int, int], make_run: Any
) -> None:
    make_run("20261213-080000-A1-aaaa")
    make_run("20261213-080100-A2-bbbb", config="A2", status="aborted", mode="realtime")
    app = XilbenchApp(runs_dir=tmp_path / "runs")
    async with app.run_test(size=size) as pilot:
        await pilot.pause()
        text = await settled_text(app, pilot, "Rerun viewer")
        for expected in ("Config  Here", "B1      yes, RT", "Run options", "Rerun viewer",
                         "runs here    yes", "s Start", "q Quit"):  # fmt: skip
            assert expected in text, f"{expected!r} missing at {size}:\n{text}"
        await pilot.press("3")
        await pilot.pause()
        text = await settled_text(app, pilot, "complete")
        for expected in ("Mode", "Duration", "Status", "accel.", "real time", "stopped",
                         "complete", "3.0 s", "b Baseline", "q Quit"):  # fmt: skip
            assert expected in text, f"{expected!r} missing at {size}:\n{text}"
