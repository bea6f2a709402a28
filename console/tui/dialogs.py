"""Small modal screens: a yes/no confirmation and the help page."""

from __future__ import annotations

from typing import ClassVar

from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Button, Label, Markdown

HELP = """\
# xilbench console

An operator's console for the distributed X-in-the-loop FCEV test platform.

| key | does |
|---|---|
| `1` `2` `3` | Setup · Live · Runs tab |
| `↑` `↓` | choose a configuration / a run |
| `s` | **start** a run of the selected configuration with the run options |
| `t` | **stop** the run (keeps the data, status *aborted: stopped by operator*) |
| `a` | **abort** the run at once (asks first) |
| `m` | put an operator **marker** into the recording and the log |
| `b` | mark the selected run as the **baseline** of its configuration group |
| `c` | **compare** the selected (or just finished) run with its group's baseline |
| `e` | export the selected run as a Rerun recording (`.rrd`) |
| `r` | reload the runs folder |
| `?` | this help · `q` quit |

In the Compare screen: `x` writes the report (Markdown) next to the run, `escape` goes back.

Configurations marked *not yet* need parts that are not in this build; the Setup tab says which.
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
            yield Markdown(HELP)

    def action_close(self) -> None:
        self.dismiss(None)
