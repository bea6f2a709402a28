"""The Setup tab: Table 8 of the paper as a table, the chosen configuration's details, and the
run options (cycle, mode, duration, preset, seed, remote endpoint, CAN interface, viewer)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from textual.app import ComposeResult
from textual.containers import Grid, Horizontal
from textual.widgets import DataTable, Input, Label, Select, Static

from console.tui.setup_checks import (
    Problem,
    duration_problem,
    preset_problem,
    seed_problem,
)
from console.tui.setup_fmu import FmuChoice, fmu_row
from link.plan.configs import TestConfiguration

if TYPE_CHECKING:
    from link.run import Mode, RunRequest
from link.plan.runnable import default_mode, mode_error, runnable_reason
from sim.errors import ConfigError

CYCLES = ("wltc-class3b", "wltc-class3a", "wltc-class2", "wltc-class1")
MODES: tuple[tuple[str, Mode], ...] = (("accel.", "accelerated"), ("real time", "realtime"))
"""Shown as the Runs table words them: "accelerated" did not fit its select at 80 columns."""
COMPENSATIONS = (("off", "none"), ("predict", "predictor"), ("model", "model"))
"""Delay compensation at the coupling point (``link.emulation.compensation``)."""
CHECKED = ("duration", "seed", "preset", "fmu")


def refusal(cfg: TestConfiguration, mode: str) -> str | None:
    """Why ``cfg`` cannot run in ``mode`` here, in the operator's words (``None``: it can)."""
    reason = runnable_reason(cfg)
    if reason is not None:
        return f"{cfg.name} cannot run in this build: {reason}"
    if cfg.coupling == "direct" and mode == "realtime":
        return (
            f"{cfg.name} runs both modules in one process with no link between them, so it "
            "runs accelerated only: choose accelerated, or A2 for a real-time run over two nodes"
        )
    # A bench configuration may run accelerated: the software bench then steps in lock step; a
    # real CAN adapter stays real time (the plan refuses it in one line, shown as a notice).
    return mode_error(cfg, mode)


class SetupPane(FmuChoice):
    """Choose what to run. ``request()`` turns the form into a ``RunRequest``."""

    def __init__(
        self, configs: dict[str, TestConfiguration], runs_dir: Path, **kwargs: object
    ) -> None:
        super().__init__(**kwargs)  # type: ignore[arg-type]
        self.configs = configs
        self.runs_dir = runs_dir

    def compose(self) -> ComposeResult:
        table: DataTable[str] = DataTable(id="configs", cursor_type="row", zebra_stripes=True)
        table.border_title = "Test configurations (Table 8)"
        yield table
        with Horizontal(id="setup-lower"):
            details = Static(id="config-details")
            details.border_title = "Selected"
            yield details
            with Grid(id="options") as grid:
                grid.border_title = "Run options"
                yield Label("Cycle")
                yield Select(
                    [(c, c) for c in CYCLES],
                    value=CYCLES[0],
                    allow_blank=False,
                    id="cycle",
                    compact=True,
                    type_to_search=False,
                )
                yield Label("Mode / comp.")
                with Horizontal(id="mode-row"):  # one row: the form fits 80x24
                    yield Select(
                        MODES,
                        value="accelerated",
                        allow_blank=False,
                        id="mode",
                        compact=True,
                        type_to_search=False,
                    )
                    yield Select(
                        COMPENSATIONS,
                        value="none",
                        allow_blank=False,
                        id="compensation",
                        compact=True,
                        type_to_search=False,
                    )
                yield Label("Duration s")
                yield Input(placeholder="whole cycle", id="duration", compact=True)
                yield Label("Preset")
                yield Input(
                    "default", placeholder="default|paper|x.toml", id="preset", compact=True
                )
                yield Label("Seed")
                # Text, not type="integer": that one drops letters without a word.
                yield Input("0", id="seed", compact=True)
                yield Label("Remote endpoint")
                yield Input(placeholder="tcp/host:7447", id="endpoint", compact=True)
                yield Label("CAN interface")
                yield Input(placeholder="software|if:channel", id="can", compact=True)
                yield Label("Rerun viewer")
                yield Input(placeholder="none|serve|URL", id="viewer", compact=True)
                yield from fmu_row()

    def on_mount(self) -> None:
        table: DataTable[str] = self.query_one("#configs", DataTable)
        # "Here" second; the environment short ("Selected" spells it out): 80 columns hold all.
        table.add_columns("Config", "Here", "Location", "Roundtrip delay", "Environment")
        for cfg in self.configs.values():
            table.add_row(
                cfg.name,
                _here(cfg),
                cfg.location,
                cfg.delay,
                short_environment(cfg.environment),
                key=cfg.name,
            )
        self._show(self.selected)

    @property
    def selected(self) -> TestConfiguration | None:
        table: DataTable[str] = self.query_one("#configs", DataTable)
        if not table.row_count:
            return None
        key = table.coordinate_to_cell_key(table.cursor_coordinate).row_key.value
        return self.configs.get(str(key))

    def select(self, name: str) -> None:
        table: DataTable[str] = self.query_one("#configs", DataTable)
        table.move_cursor(row=table.get_row_index(name))

    def on_data_table_row_highlighted(self, event: DataTable.RowHighlighted) -> None:
        event.stop()
        cfg = self.configs.get(str(event.row_key.value))
        if cfg is not None and default_mode(cfg) == "realtime":  # a bench: real time first
            self.query_one("#mode", Select).value = "realtime"
        self._show(cfg)

    def on_select_changed(self, event: Select.Changed) -> None:
        if event.select.id == "mode":
            self._show(self.selected)  # say at once whether this mode can run
        elif event.select.id in ("cycle", "fmu-role"):
            self.check_fields()  # the duration's bound is the cycle's length; a mapping's role

    def on_input_changed(self, event: Input.Changed) -> None:
        if event.input.id in CHECKED:
            self.check_fields()

    def problems(self, load: bool = False) -> list[Problem]:
        """What is wrong with the typed options now (``load``: read the preset in full)."""
        value = {n: self.query_one(f"#{n}", Input).value for n in CHECKED}
        fmu = self.fmu(self.selected, load)
        found = (
            duration_problem(value["duration"], str(self.query_one("#cycle", Select).value)),
            seed_problem(value["seed"]),
            preset_problem(value["preset"], load=load),
            fmu if isinstance(fmu, Problem) else None,
        )
        return [p for p in found if p is not None]

    def check_fields(self, load: bool = False) -> list[Problem]:
        """Mark the fields that are wrong and say the first problem under the options."""
        problems = self.problems(load)
        bad = {p.field for p in problems}
        for name in CHECKED:
            self.query_one(f"#{name}", Input).set_class(name in bad, "-bad")
        box = self.query_one("#options")
        box.border_subtitle = f"[b]{problems[0].short}[/]" if problems else ""
        box.set_class(bool(problems), "-problem")
        self.show_fmu(self.selected)
        return problems

    @property
    def mode(self) -> str:
        return "realtime" if self.query_one("#mode", Select).value == "realtime" else "accelerated"

    def _show(self, cfg: TestConfiguration | None) -> None:
        details = self.query_one("#config-details", Static)
        if cfg is None:
            self._details = None
            details.update("no configuration")
            return
        refused = refusal(cfg, self.mode)
        if cfg.coupling == "direct" and self.mode == "realtime" and runnable_reason(cfg) is None:
            # the whole sentence comes as a notice on s; the box has one line for it
            runs = "[b red]no[/] — accelerated only"
        elif refused is not None:
            runs = f"[b red]no[/] — {refused}"
        elif default_mode(cfg) == "realtime":
            runs = (
                "[b green]yes, in real time by default[/] (accelerated: the software bench in "
                "lock step; a CAN adapter stays real time)"
            )
        else:
            runs = "[b green]yes[/]"
        # (the fmu line, before "runs here": a long refusal wraps below it, not over it)
        self._details = (
            f"[b]{cfg.name}[/]  {cfg.environment}\n"
            f"location     {cfg.location}\n"
            f"delay        {cfg.delay}\n"
            f"coupling     {cfg.coupling}\n"
            f"link model   {cfg.link}\n"
            f"drivetrain   {cfg.drivetrain}\n"
            f"compared to  {cfg.criterion}\n",
            runs,
        )
        self.query_one("#endpoint", Input).disabled = cfg.location != "two-sites"
        self.query_one("#can", Input).disabled = cfg.drivetrain != "bench"
        self.query_one("#compensation", Select).disabled = cfg.coupling != "network"
        self.check_fields()  # (an FMU's role may not apply to this configuration)

    def request(self) -> RunRequest:
        """The form as a ``RunRequest``; ``ConfigError`` names the field that is wrong."""
        from link.run import RunRequest  # the run machinery loads after the first screen

        cfg = self.selected
        if cfg is None:
            raise ConfigError("no configuration selected")
        refused = refusal(cfg, self.mode)
        if refused is not None:
            raise ConfigError(refused)
        problems = self.check_fields(load=True)
        if problems:
            raise ConfigError(problems[0].words)
        text = self.query_one("#duration", Input).value.strip()
        duration = float(text) if text else None
        seed = int(self.query_one("#seed", Input).value.strip())
        options = {}
        endpoint = self.query_one("#endpoint", Input)
        if not endpoint.disabled and endpoint.value.strip():
            options["endpoint"] = endpoint.value.strip()
        can = self.query_one("#can", Input)
        if not can.disabled and can.value.strip():
            # INTERFACE:CHANNEL, e.g. socketcan:can0 or pcan:PCAN_USBBUS1
            interface, _, channel = can.value.strip().partition(":")
            if not channel:
                raise ConfigError(
                    f"run options: CAN interface {can.value.strip()!r}: give INTERFACE:CHANNEL"
                )
            options["can_interface"], options["can_channel"] = interface, channel
        viewer = self.query_one("#viewer", Input).value.strip()
        if viewer not in ("", "none", "serve"):
            from console.viewer import viewer_url_problem

            problem = viewer_url_problem(viewer)
            if problem is not None:
                raise ConfigError(f"run options: Rerun viewer {viewer!r}: {problem}")
        mode = self.mode
        return RunRequest(
            config=cfg.name,
            cycle=str(self.query_one("#cycle", Select).value),
            duration_s=duration,
            mode="realtime" if mode == "realtime" else "accelerated",
            preset=self.query_one("#preset", Input).value.strip() or "default",
            runs_dir=self.runs_dir,
            seed=seed,
            viewer=None if viewer in ("", "none") else viewer,
            options=options,
            compensation=self._compensation(),
            fmus=self.fmus(),
        )

    def _compensation(self) -> str:
        select = self.query_one("#compensation", Select)
        return "none" if select.disabled else str(select.value)


def short_environment(text: str) -> str:
    """Table 8's operating environment in a few letters ("sim + MiniHiL")."""
    return text.replace("Simulation environment", "sim").replace(" with ", " + ")


def _here(cfg: TestConfiguration) -> str:
    """The Table's "Here" cell: can this build run it, and how."""
    if runnable_reason(cfg) is not None:
        return "not yet"
    return "yes, RT" if default_mode(cfg) == "realtime" else "yes"  # fits the column at 100x30
