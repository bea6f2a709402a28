"""The xilbench console: the App composes three tabs (Setup, Live, Runs) and routes keys.

What the keys do lives with what they act on: ``RunControl`` (start, stop, abort, marker, and
quitting while a run goes) and ``RunsActions`` (baseline, compare, export). This class owns
the layout, the tabs and the one rule every key obeys: a one-letter action works only when no
input field has focus, and only on the tabs where it means something (``check_action``), so
text typed into the wrong place never starts a run.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.screen import Screen
from textual.widgets import Footer, Header, Input, Select, TabbedContent, TabPane

from console.tui.dialogs import HelpScreen
from console.tui.live import LiveModel
from console.tui.live_pane import LivePane
from console.tui.run_control import (
    RecorderFactory,
    RunControl,
    RunFn,
    default_recorder,
    default_run,
)
from console.tui.runs_actions import RunsActions
from console.tui.runs_pane import RunsPane
from console.tui.setup_pane import SetupPane
from link.plan.configs import load_configurations

# Where each one-letter action means something (tab ids); absent: every tab.
ACTION_TABS: dict[str, tuple[str, ...]] = {
    "start": ("setup", "live"),
    "marker": ("live",),
    "baseline": ("runs",),
    "export": ("runs",),
    "reload": ("runs",),
    "compare": ("runs", "live"),
    "plot_page": ("live",),
}
LETTER_ACTIONS = frozenset({*ACTION_TABS, "stop", "abort", "tab", "help", "quit_console"})
"""Actions on a printable key: never while a field (Input, Select) has focus."""
RUN_ONLY = frozenset({"stop", "abort", "marker"})
"""Shown and active only while a run goes."""


class KeysFooter(Footer):
    """The footer, recomposed once per frame however often the keys change.

    Textual's footer recomposes on every bindings refresh, and starting a run changes them
    three times at once (focus, tab, run state): each recompose restyles every key, on the
    interpreter the run thread needs.
    """

    _recompose_pending = False

    def bindings_changed(self, screen: Screen[object]) -> None:
        self._bindings_ready = True
        if not screen.app.app_focus or self._recompose_pending:
            return
        if self.is_attached and screen is self.screen:
            self._recompose_pending = True
            self.call_after_refresh(self._recompose_once)

    async def _recompose_once(self) -> None:
        self._recompose_pending = False
        await self.recompose()


class XilbenchApp(RunControl, RunsActions):
    CSS_PATH = Path(__file__).with_name("console.tcss")  # absolute: subclasses live elsewhere
    TITLE = "xilbench"
    SUB_TITLE = "distributed XiL console"
    ENABLE_COMMAND_PALETTE = False  # its footer entry pushed Quit off an 80-column screen
    HORIZONTAL_BREAKPOINTS = [  # noqa: RUF012 - typed by App (not a ClassVar there)
        (0, "-narrow"),
        (100, "-normal"),
        (120, "-wide"),
    ]
    VERTICAL_BREAKPOINTS = [  # noqa: RUF012
        (0, "-short"),
        (30, "-tall"),
    ]
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("s", "start", "Start"),
        Binding("t", "stop", "Stop"),
        Binding("a", "abort", "Abort"),
        Binding("m", "marker", "Marker"),
        Binding("b", "baseline", "Baseline"),
        Binding("c", "compare", "Compare"),
        Binding("e", "export", "Export"),
        Binding("p", "plot_page", "Plots"),
        Binding("r", "reload", "Reload", show=False),
        Binding("1", "tab('setup')", "Setup", show=False),
        Binding("2", "tab('live')", "Live", show=False),
        Binding("3", "tab('runs')", "Runs", show=False),
        Binding("escape", "leave_field", "Leave field", show=False),
        Binding("question_mark", "help", "Help"),
        Binding("q", "quit_console", "Quit"),
        # In a terminal Ctrl-C is a key, not a signal: it asks like q, never kills a run.
        Binding("ctrl+c,ctrl+q", "quit_console", "Quit", show=False, priority=True),
    ]

    def __init__(
        self,
        *,
        runs_dir: Path = Path("runs"),
        config_file: Path | None = None,
        run_fn: RunFn = default_run,
        recorder_factory: RecorderFactory = default_recorder,
        update_interval_s: float = 0.25,
        plot_interval_s: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        super().__init__()
        self.runs_dir = Path(runs_dir)
        self.configs = load_configurations(config_file)
        self.run_fn = run_fn
        self.recorder_factory = recorder_factory
        self.update_interval_s = update_interval_s
        self.plot_interval_s = plot_interval_s
        self.clock = clock
        self.model = LiveModel(clock=clock)
        self.init_run_control()

    def compose(self) -> ComposeResult:
        yield Header()
        with TabbedContent(initial="setup"):
            with TabPane("1 Setup", id="setup"):
                yield SetupPane(self.configs, self.runs_dir, id="setup-pane")
            with TabPane("2 Live", id="live"):
                yield LivePane(id="live-pane")
            with TabPane("3 Runs", id="runs"):
                yield RunsPane(self.runs_dir, id="runs-pane")
        yield KeysFooter()

    def on_mount(self) -> None:
        self.query_one("#configs").focus()

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        """Which keys work now: ``False`` hides the binding and lets the key go by."""
        if action not in LETTER_ACTIONS:
            return True  # e.g. a screen's own "app.pop_screen"
        if isinstance(self.focused, Input | Select):
            return False
        if len(self.screen_stack) > 1:  # a dialog or the compare screen has its own keys
            return action == "quit_console"
        if action in RUN_ONLY and not self.model.active:
            return False
        if action == "start" and self.model.active:
            return False
        if action == "plot_page" and not self.screen.has_class("-short"):
            return False  # all six plots are on screen
        tabs = ACTION_TABS.get(action)
        return tabs is None or self.active_tab in tabs

    def on_tabbed_content_tab_activated(self) -> None:
        self.refresh_bindings()  # (a focus change refreshes them by itself)

    def action_leave_field(self) -> None:
        """Escape (or Enter in a field) hands the keys back to the tab's table."""
        self.query_one(self.FOCUS_IN_TAB[self.active_tab]).focus()

    def on_input_submitted(self) -> None:
        self.action_leave_field()

    def action_plot_page(self) -> None:
        pane = self.live_pane
        pane.page = 1 - pane.page
        pane.show(self.model, [])

    def on_resize(self) -> None:
        self.call_after_refresh(self.refresh_bindings)  # "p Plots" comes and goes with -short

    def action_help(self) -> None:
        self.push_screen(HelpScreen())
