"""What the console's parts share: the App with its panes, its settings and the live model."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

from textual.app import App
from textual.widgets import TabbedContent

from console.tui.live import LiveModel

if TYPE_CHECKING:
    from console.tui.live_pane import LivePane
    from console.tui.runs_pane import RunsPane
    from console.tui.setup_pane import SetupPane
    from link.plan.configs import TestConfiguration


class ConsoleBase(App[None]):
    FOCUS_IN_TAB: ClassVar[dict[str, str]] = {
        "setup": "#configs",
        "live": "#log",
        "runs": "#runs-table",
    }

    runs_dir: Path
    configs: dict[str, TestConfiguration]
    clock: Callable[[], float] = time.monotonic
    model: LiveModel

    @property
    def setup_pane(self) -> SetupPane:
        from console.tui.setup_pane import SetupPane

        return self.query_one(SetupPane)

    @property
    def live_pane(self) -> LivePane:
        from console.tui.live_pane import LivePane

        return self.query_one(LivePane)

    @property
    def runs_pane(self) -> RunsPane:
        from console.tui.runs_pane import RunsPane

        return self.query_one(RunsPane)

    @property
    def active_tab(self) -> str:
        return str(self.query_one(TabbedContent).active)

    def action_tab(self, name: str) -> None:
        # Move focus with the tab: a focused widget left behind on a hidden pane would pull
        # the tabs back to its own pane.
        self.query_one(TabbedContent).active = name
        self.query_one(self.FOCUS_IN_TAB[name]).focus()
