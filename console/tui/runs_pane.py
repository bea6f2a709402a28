"""The Runs tab: stored runs (newest first), the baseline of each configuration group."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from textual.app import ComposeResult
from textual.containers import Vertical
from textual.widgets import DataTable, Static

if TYPE_CHECKING:
    from console.run_summary import RunSummary

STATUS_STYLE = {
    "complete": "green",
    "stopped": "cyan",
    "aborted": "yellow",
    "partial: running": "yellow",
}
"""Anything else in red: failed, suspect, a crashed run's partial folder."""
MODE_TEXT = {"accelerated": "accel.", "realtime": "real time"}


class RunsPane(Vertical):
    def __init__(self, runs_dir: Path, **kwargs: object) -> None:
        super().__init__(**kwargs)  # type: ignore[arg-type]
        self.runs_dir = runs_dir
        self.runs: list[RunSummary] = []

    def compose(self) -> ComposeResult:
        table: DataTable[str] = DataTable(id="runs-table", cursor_type="row", zebra_stripes=True)
        table.border_title = "Stored runs"
        yield table
        yield Static("", id="runs-hint")

    def on_mount(self) -> None:
        table: DataTable[str] = self.query_one("#runs-table", DataTable)
        table.add_columns(
            "Base", "Run", "Config", "Mode", "Duration", "Status", "Cycle", "Date (UTC)"
        )
        # After the first paint: reading the runs folder loads pandas (about a second).
        self.call_after_refresh(self.reload)

    def reload(self, select: str | None = None) -> None:
        """Re-read the runs folder; keep the cursor on ``select`` (or the current run)."""
        from console.run_summary import PARTIAL_CRASHED, list_runs

        table: DataTable[str] = self.query_one("#runs-table", DataTable)
        keep = select or (self.selected.run_id if self.selected else None)
        table.clear()
        self.runs = list_runs(self.runs_dir, partials=True)  # as `xilbench runs list`
        for run in self.runs:
            status = run.status_text
            style = STATUS_STYLE.get(status, "red")
            table.add_row(
                f"★ {run.group}" if run.baseline else "",
                run.run_id,
                run.config,
                MODE_TEXT.get(run.mode, run.mode),
                run.duration_text,
                f"[{style}]{status}[/]",
                run.cycle,
                run.date,
                key=run.run_id,
            )
        if keep and any(r.run_id == keep for r in self.runs):
            table.move_cursor(row=table.get_row_index(keep))
        hint = (
            f"{len(self.runs)} runs in {self.runs_dir}  ·  b mark baseline  ·  c compare with "
            "baseline  ·  e export .rrd  (runs export: .mf4, .csv)"
            if self.runs
            else f"no runs yet in {self.runs_dir}"
        )
        crashed = sum(r.status == PARTIAL_CRASHED for r in self.runs)
        if crashed:
            hint += f"  ·  {crashed} crashed: xilbench runs recover --all"
        self.query_one("#runs-hint", Static).update(hint)

    @property
    def selected(self) -> RunSummary | None:
        table: DataTable[str] = self.query_one("#runs-table", DataTable)
        if not table.row_count:
            return None
        key = table.coordinate_to_cell_key(table.cursor_coordinate).row_key.value
        return next((r for r in self.runs if r.run_id == key), None)

    def baseline_for(self, run: RunSummary) -> RunSummary | None:
        return next((r for r in self.runs if r.baseline and r.group == run.group), None)
