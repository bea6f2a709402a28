"""Setup fields are checked where they are typed: the wrong one is marked, the options box
says why, and ``s`` starts nothing (no Live tab, no run call, no run folder)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from textual.widgets import Input, Select, TabbedContent

from console.tui.app import XilbenchApp
from tests.console.console_helpers import screen_text

SIZES = ((80, 24), (120, 36))


def never_run(*_args: Any) -> Path:
    raise AssertionError("a run was started on a value the form had not accepted")


def notes(app: XilbenchApp) -> list[str]:
    return [str(n.message) for n in app._notifications]


async def typed(app: XilbenchApp, pilot: Any, field: str, text: str) -> None:
    """Type ``text`` into ``field`` key by key, as an operator does (a long one is pasted)."""
    box = app.query_one(f"#{field}", Input)
    box.focus()
    box.value = "" if len(text) < 20 else text
    await pilot.press(*[c for c in text if len(text) < 20])
    await pilot.press("escape")  # back to the table: `s` is a key again
    await pilot.pause()


CASES = [
    ("duration", "5000", "duration: at most 1800 s", "longer than wltc-class3b (1800 s)"),
    ("duration", "inf", "duration: a finite number of s", "'inf' is not a finite number"),
    ("duration", "nan", "duration: a finite number of s", "'nan' is not a finite number"),
    ("duration", "-3", "duration: more than 0 s", "duration must be positive"),
    ("duration", "9" * 400, "duration: a finite number of s", "is not a finite number"),
    ("preset", "nosuch", "preset: unknown name", "unknown preset 'nosuch'"),
    ("preset", "gone.toml", "preset: no such file", "preset file 'gone.toml' not found"),
    ("seed", "abc12x", "seed: a whole number ≥ 0", "seed 'abc12x' is not a whole number"),
    ("seed", "", "seed: a whole number ≥ 0", "seed empty is not a whole number"),
    ("seed", "9" * 30, "seed: a whole number ≥ 0", "is not a whole number"),
]


@pytest.mark.parametrize("size", SIZES)
async def test_a_wrong_field_is_marked_as_typed_and_s_starts_nothing(
    tmp_path: Path, size: tuple[int, int]
) -> None:
    app = XilbenchApp(runs_dir=tmp_path / "runs", run_fn=never_run)
    async with app.run_test(size=size) as pilot:
        good = {"duration": "", "preset": "default", "seed": "0"}
        for field, text, short, words in CASES if size == (80, 24) else CASES[::3]:
            await typed(app, pilot, field, text)
            box = app.query_one(f"#{field}", Input)
            assert box.value == text  # nothing dropped without a word
            assert box.has_class("-bad")
            assert short in screen_text(app), text  # on screen: the options box's border
            await pilot.press("s")
            await pilot.pause()
            assert words in notes(app)[-1]
            assert app.query_one(TabbedContent).active == "setup"
            assert app.model.state == "idle" and not (tmp_path / "runs").exists()
            box.value = good[field]
            await pilot.pause()


@pytest.mark.parametrize("size", SIZES)
async def test_the_mark_goes_when_the_value_is_right_and_follows_the_cycle(
    tmp_path: Path, size: tuple[int, int]
) -> None:
    app = XilbenchApp(runs_dir=tmp_path, run_fn=never_run)
    async with app.run_test(size=size) as pilot:
        await typed(app, pilot, "duration", "1500")
        assert not app.query_one("#duration", Input).has_class("-bad")
        app.query_one("#cycle", Select).value = "wltc-class1"  # 1022 s long
        await pilot.pause()
        assert app.query_one("#duration", Input).has_class("-bad")
        assert "duration: at most 1022 s" in screen_text(app)
        await typed(app, pilot, "duration", "30")
        await typed(app, pilot, "seed", "12")
        assert not app.query("Input.-bad")
        assert "at most" not in screen_text(app)
        request = app.setup_pane.request()
        assert (request.duration_s, request.seed, request.cycle) == (30.0, 12, "wltc-class1")
