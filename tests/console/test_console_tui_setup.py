"""The console driven with Textual's Pilot as an operator would, without making runs."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from textual.widgets import DataTable, Input, Select, TabbedContent

from console.baselines import load_baselines
from console.tui.app import XilbenchApp
from console.tui.compare_screen import CompareScreen
from console.tui.dialogs import HelpScreen
from link.plan.runnable import runnable_reason
from tests.console.console_helpers import footer_keys

SIZE = (100, 30)


def notes(app: XilbenchApp) -> list[str]:
    return [str(n.message) for n in app._notifications]


def text(app: XilbenchApp, selector: str) -> str:
    return str(app.screen.query_one(selector).render())


async def test_table8_details_and_not_yet_configs(tmp_path: Path) -> None:
    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        table = app.query_one("#configs", DataTable)
        assert table.row_count == 7
        assert [str(c.label) for c in table.columns.values()] == [
            "Config", "Here", "Location", "Roundtrip delay", "Environment",
        ]  # fmt: skip
        assert "runs here    yes" in text(app, "#config-details")
        await pilot.press(*["down"] * 4)  # B1: the bench only runs in real time
        details = text(app, "#config-details")
        assert runnable_reason(app.configs["B1"]) is None
        assert details.startswith("B1") and "runs here    yes, in real time by default" in details
        assert app.query_one("#mode", Select).value == "realtime"
        app.query_one("#can", Input).value = "socketcan"  # no channel
        await pilot.press("s")
        await pilot.pause()
        assert notes(app) == ["run options: CAN interface 'socketcan': give INTERFACE:CHANNEL"]
        assert app.model.state == "idle"
        await pilot.press(*["down"] * 2)  # B3: remote site and bench
        assert not app.query_one("#endpoint", Input).disabled
        assert not app.query_one("#can", Input).disabled


async def test_bad_run_option_is_a_notification(tmp_path: Path) -> None:
    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        app.query_one("#duration", Input).value = "ten"
        await pilot.press("s")
        await pilot.pause()
        assert notes(app) == ["run options: duration 'ten' is not a number of seconds"]
        assert app.query_one(TabbedContent).active == "setup"


async def test_help_screen_opens_and_closes(tmp_path: Path) -> None:
    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("question_mark")
        assert isinstance(app.screen, HelpScreen)
        await pilot.press("escape")
        assert not isinstance(app.screen, HelpScreen)


async def test_stop_abort_marker_only_during_a_run(tmp_path: Path) -> None:
    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("2", "t", "a", "m")
        await pilot.pause()
        assert notes(app) == [] and app.model.state == "idle"
        keys = footer_keys(app)
        assert {"t", "a", "m"}.isdisjoint(keys) and {"s", "q"} <= keys


async def test_mark_baseline_and_compare_from_runs_tab(
    tmp_path: Path, make_run: Callable[..., Path]
) -> None:
    make_run("20261213-080000-A1-aaaa")
    make_run("20261213-080100-A2-bbbb", config="A2", offset=0.1)
    make_run("20261213-080200-A1-cccc", status="aborted")
    runs_dir = tmp_path / "runs"
    app = XilbenchApp(runs_dir=runs_dir)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("3")
        table = app.query_one("#runs-table", DataTable)
        assert table.row_count == 3
        await pilot.press("c")  # no baseline yet
        await pilot.pause()
        assert notes(app)[-1].startswith("no baseline for group A1")
        await pilot.press("b")  # newest first: the aborted one cannot be a baseline
        await pilot.pause()
        assert "a baseline must be complete" in notes(app)[-1]
        await pilot.press("down", "down", "b")
        await pilot.pause()
        assert load_baselines(runs_dir) == {"A1": "20261213-080000-A1-aaaa"}
        assert str(table.get_row_at(2)[0]) == "★ A1"
        await pilot.press("up", "c")
        await pilot.pause()
        assert isinstance(app.screen, CompareScreen)
        await app.workers.wait_for_complete()
        await pilot.pause()
        verdict = text(app, "#verdict")
        # Speed 0.1 m/s off everywhere: within the ±2 km/h tolerance, but shifted throughout.
        assert verdict.startswith("Verdict: A2: speed "), verdict
        await pilot.press("escape")
        assert not isinstance(app.screen, CompareScreen)


async def test_compensation_is_chosen_in_setup(tmp_path: Path) -> None:
    """A1 has no link: compensation disabled (and "none"); A4's choice reaches the request."""
    from console.tui.setup_pane import SetupPane

    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        pane = app.query_one(SetupPane)
        comp = app.query_one("#compensation", Select)
        assert comp.disabled and pane.request().compensation == "none"
        await pilot.press(*["down"] * 3)  # A4
        await pilot.pause()
        assert not comp.disabled
        comp.value = "predictor"
        await pilot.pause()
        req = pane.request()
        assert req.config == "A4" and req.compensation == "predictor"
