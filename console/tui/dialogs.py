"""Small modal screens: a yes/no confirmation and the help page."""

from __future__ import annotations

from typing import ClassVar

from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Button, Label, Static

HELP = """\
[b]xilbench console[/] — operate the distributed X-in-the-loop FCEV test platform

  [b]1 2 3[/]   Setup · Live · Runs tab           [b]↑ ↓[/]  choose a configuration / a run
  [b]s[/]       [b]start[/] the selected configuration with the run options
  [b]t[/]       [b]stop[/] the run early (its data is kept; status aborted, stopped by operator)
  [b]a[/]       [b]abort[/] the run at once (asks first; data so far is kept)
  [b]m[/]       put an operator [b]marker[/] into the log and the Rerun recording
  [b]b[/]       mark the selected run as the [b]baseline[/] of its configuration group
  [b]c[/]       [b]compare[/] the selected (or just finished) run with its group's baseline
  [b]e[/]       export the selected run as a Rerun recording (runs/exports/RUN.rrd)
  [b]r[/]       reload the runs folder                   [b]?[/] this help   [b]q[/] quit

Compare screen: [b]x[/] writes the report (Markdown) to runs/reports/, [b]escape[/] goes back.

Run options: mode [i]accelerated[/] runs in virtual time as fast as the CPU allows;
[i]real time[/] paces the loop by the wall clock. Rerun viewer: empty or [i]none[/] writes only
the run's recording.rrd; [i]serve[/] serves a web viewer on 127.0.0.1 (its URL goes to the log);
a [i]rerun+http://HOST:PORT/proxy[/] URL streams to that viewer.

Configurations marked [i]not yet[/] need parts that are not in this build; Setup says which.
[dim]escape closes this page[/]
"""


class ConfirmScreen(ModalScreen[bool]):
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("y", "answer(True)", "Yes"),
        Binding("n,escape", "answer(False)", "No"),
    ]

    def __init__(self, question: str) -> None:
        super().__init__()
        self.question = question

    def compose(self) -> ComposeResult:
        with Vertical(id="confirm"):
            yield Label(self.question, id="question")
            with Horizontal(id="confirm-buttons"):
                yield Button("Yes (y)", variant="error", id="yes")
                yield Button("No (n)", variant="primary", id="no")

    def on_button_pressed(self, event: Button.Pressed) -> None:
        self.dismiss(event.button.id == "yes")

    def action_answer(self, answer: bool) -> None:
        self.dismiss(answer)


class HelpScreen(ModalScreen[None]):
    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape,q,question_mark", "close", "Close")]

    def compose(self) -> ComposeResult:
        with VerticalScroll(id="help"):
            yield Static(HELP)

    def action_close(self) -> None:
        self.dismiss(None)
