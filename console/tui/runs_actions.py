"""The Runs tab's actions: mark a baseline, compare with it, export a run."""

from __future__ import annotations

from pathlib import Path

from textual import work

from console.baselines import set_baseline
from console.run_summary import PARTIAL_RUNNING, RunSummary
from console.tui.base import ConsoleBase
from sim.errors import XilbenchError


def _partial_note(run: RunSummary) -> str:
    if run.status == PARTIAL_RUNNING:
        return f"{run.run_id} is still being written: wait until it is committed"
    return f"{run.run_id} crashed before it was committed: xilbench runs recover {run.run_id}"


class RunsActions(ConsoleBase):
    """Baselines, comparisons and exports (a base of ``XilbenchApp``)."""

    last_run: str | None

    def action_reload(self) -> None:
        self.runs_pane.reload()

    def action_baseline(self) -> None:
        run = self.runs_pane.selected
        if run is None:
            self.notify("no run selected (Runs tab, 3)", severity="warning")
            return
        if run.partial:
            self.notify(_partial_note(run), severity="warning")
            return
        if run.status != "complete":
            self.notify(
                f"{run.run_id} is {run.status_text}: a baseline must be complete",
                severity="warning",
            )
            return
        try:
            set_baseline(self.runs_dir, run.group, run.run_id)
        except XilbenchError as err:
            self.notify(str(err), severity="error")
            return
        self.runs_pane.reload(select=run.run_id)
        self.notify(f"{run.run_id} is now the baseline of group {run.group}", title="Baseline")

    def action_compare(self) -> None:
        pane = self.runs_pane
        run = (
            pane.selected
            if self.active_tab == "runs" or self.last_run is None
            else next((r for r in pane.runs if r.run_id == self.last_run), None)
        )
        if run is None:
            self.notify("no run to compare: finish a run or select one (3)", severity="warning")
            return
        base = pane.baseline_for(run)
        if base is None:
            self.notify(
                f"no baseline for group {run.group}: select a run in Runs (3) and press b",
                severity="warning",
            )
            return
        if run.partial:
            self.notify(_partial_note(run), severity="warning")
            return
        if base.run_id == run.run_id:
            self.notify(f"{run.run_id} is the baseline itself", severity="warning")
            return
        from console.tui.compare_screen import CompareScreen

        self.push_screen(CompareScreen(run.run_id, base.run_id, self.runs_dir))

    def action_export(self) -> None:
        run = self.runs_pane.selected
        if run is None:
            self.notify("no run selected (Runs tab, 3)", severity="warning")
            return
        if run.partial:
            self.notify(_partial_note(run), severity="warning")
            return
        self._export(run.run_id, self.runs_dir / "exports" / f"{run.run_id}.rrd")

    @work(thread=True, exit_on_error=False, group="export", exclusive=True)
    def _export(self, run_id: str, path: Path) -> None:
        try:
            from console.rerun.export import export_run
            from store import load_run

            export_run(load_run(run_id, self.runs_dir), path)
        except XilbenchError as err:
            self.call_from_thread(self.notify, str(err), title="Export", severity="error")
        else:
            self.call_from_thread(self.notify, f"recording written to {path}", title="Export")
