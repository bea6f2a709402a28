"""The Setup tab's FMU row: a role select where a field's label stands, and a mapping file
(``--fmu ROLE=MAPPING.toml`` in the console), bound as it is typed (``setup_checks.fmu_check``)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from rich.markup import escape
from textual.containers import Vertical
from textual.widget import Widget
from textual.widgets import Input, Select, Static

from console.tui.setup_checks import FmuFacts, Problem, fmu_check
from link.plan.configs import TestConfiguration

FMU_ROLES = (("FMU drive", "drivetrain"), ("FMU II", "II"), ("FMU I", "I"))
"""The role select stands where a field's label stands: the row then fits 80 columns."""


def fmu_row() -> Iterator[Widget]:
    yield Select(
        FMU_ROLES,
        value="drivetrain",
        allow_blank=False,
        id="fmu-role",
        compact=True,
        type_to_search=False,
    )
    yield Input(placeholder="none|MAPPING.toml", id="fmu", compact=True)


def fit(text: str, room: int) -> str:
    """``text`` cut to ``room`` characters: the Selected box's lines never wrap."""
    return text if len(text) <= room else text[: room - 1] + "…"


class FmuChoice(Vertical):
    """The FMU part of the Setup pane (a base of ``SetupPane``)."""

    _details: tuple[str, str] | None = None
    """The Selected box's text before its fmu line, and its "runs here" words."""

    @property
    def fmu_role(self) -> str:
        return str(self.query_one("#fmu-role", Select).value)

    def fmu(self, cfg: TestConfiguration | None, load: bool = False) -> FmuFacts | Problem | None:
        """The FMU field: none, the bound FMU's facts, or why it does not bind (or apply)."""
        found = fmu_check(self.query_one("#fmu", Input).value, self.fmu_role, load)
        if found is not None and cfg is not None and cfg.drivetrain == "bench":
            if self.fmu_role != "I":  # (the plan refuses it too, after the run has begun)
                return Problem(
                    "fmu",
                    "fmu: the bench is Module II here",
                    f"run options: {cfg.name} runs the bench as Module II's drivetrain: only "
                    "an FMU as Module I applies",
                )
        return found

    def show_fmu(self, cfg: TestConfiguration | None) -> None:
        """The Selected box's ``fmu`` line: the FMU's name and FMI version, or why its mapping
        does not bind; its lower border: the variables bound and unbound, or the reason (the
        whole sentence is also the field's tooltip)."""
        found, field = self.fmu(cfg), self.query_one("#fmu", Input)
        details = self.query_one("#config-details", Static)
        details.set_class(isinstance(found, Problem), "-problem")
        field.tooltip = found.words if isinstance(found, Problem) else None
        room = max(details.content_size.width - 13, 23)
        if found is None:
            named = ", ".join(
                f"{role} {Path(path).name}" for role, path in (cfg.fmus if cfg else ())
            )
            line = fit(f"{named} (config)", room) if named else "none (built-in models)"
            details.border_subtitle = ""
        elif isinstance(found, Problem):
            line = f"[b red]{found.short.removeprefix('fmu: ')}[/]"
            reason = found.reason or found.words.removeprefix("run options: ")
            details.border_subtitle = f"[b]{escape(reason)}[/]"
        else:
            version = f", FMI {found.fmi_version}"
            line = f"{escape(fit(found.name, room - len(version)))}{version}"
            details.border_subtitle = f"FMU {found.bound} bound, {found.unbound} unbound"
        if self._details:
            head, runs = self._details
            details.update(f"{head}fmu          {line}\nruns here    {runs}")

    def fmus(self) -> dict[str, Path]:
        """The FMU field as ``--fmu ROLE=MAPPING.toml`` gives it (checked by ``problems``)."""
        text = self.query_one("#fmu", Input).value.strip()
        return {self.fmu_role: Path(text)} if text else {}
