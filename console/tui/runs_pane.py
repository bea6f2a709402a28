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
COLUMNS = ("Base", "Run", "Config", "Mode", "Duration", "Status", "Cycle", "Date (UTC)")
NARROW_DROPS = frozenset({"Config", "Date (UTC)"})
"""Left out where all columns do not fit (80 columns): the run id already says both
(``20261213-080000-A1-aaaa``: UTC date and time, configuration), and without them the cycle's
whole name fits instead of scrolling off as "wltc-cl"."""
WIDE_COLUMNS = 100
"""The table's width from which every column fits (their widths add up to 99)."""


class RunsPane(Vertical):
    def __init__(self, runs_dir: Path, **kwargs: object) -> None:
        super().__init__(**kwargs)  # type: ignore[arg-type]
        self.runs_dir = runs_dir
        self.runs: list[RunSummary] = []
        self.columns: tuple[str, ...] = ()

    def compose(self) -> ComposeResult:
        table: DataTable[str] = DataTable(id="runs-table", cursor_type="row", zebra_stripes=True)
        table.border_title = "Stored runs"
        yield table
        yield Static("", id="runs-hint")

    def on_mount(self) -> None:
        self._fit_columns()
        # After the first paint: reading the runs folder loads pandas (about a second).
        self.call_after_refresh(self.reload)

    def on_resize(self) -> None:
        keep = self.selected  # (refitting the columns clears the rows and the cursor)
        if self._fit_columns() and self.runs:
            self.reload(select=keep.run_id if keep else None)

    def _fit_columns(self) -> bool:
        """The columns this width holds; whether they changed."""
        wide = self.size.width >= WIDE_COLUMNS
        columns = COLUMNS if wide else tuple(c for c in COLUMNS if c not in NARROW_DROPS)
        if columns == self.columns:
            return False
        table: DataTable[str] = self.query_one("#runs-table", DataTable)
        table.clear(columns=True)
        table.add_columns(*columns)
        self.columns = columns
        return True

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
            cells = {
                "Base": f"★ {run.group}" if run.baseline else "",
                "Run": run.run_id,
                "Config": run.config,
                "Mode": MODE_TEXT.get(run.mode, run.mode),
                "Duration": run.duration_text,
                "Status": f"[{style}]{status}[/]",
                "Cycle": run.cycle,
                "Date (UTC)": run.date,
            }
            table.add_row(*(cells[c] for c in self.columns), key=run.run_id)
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
