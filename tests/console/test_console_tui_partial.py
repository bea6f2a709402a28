"""The Runs tab shows partial runs as `xilbench runs list` does: a crash's remains as
``partial: crashed (runs recover)``, a run another process still writes as ``partial: running``.

Both are real: a process runs A1 through ``execute_run`` and is killed with SIGKILL in its
loop (the kernel drops its writer lock), another one is held in its loop while the test looks.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from textual.widgets import DataTable

from console.tui.app import XilbenchApp
from store import iter_partials
from tests.conftest import xilbench

RUNNER = """
import os, signal, sys
from pathlib import Path
from link.run import RunRequest, execute_run

class InTheLoop:
    def __init__(self): self.batches = 0
    def on_start(self, *args): pass
    def on_event(self, *args): pass
    def on_finish(self, *args): pass
    def on_samples(self, batch):
        self.batches += 1
        if self.batches == 3:  # run.json and the journal are in the partial folder by now
            if sys.argv[2] == "crash":
                os.kill(os.getpid(), signal.SIGKILL)
            print("in the loop", flush=True)
            sys.stdin.read()  # held here until the test closes stdin

execute_run(RunRequest("A1", duration_s=60, runs_dir=Path(sys.argv[1])), InTheLoop())
"""


def start(runs: Path, how: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-c", RUNNER, str(runs), how],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "RERUN_ANALYTICS": "0"},
    )


def cells(app: XilbenchApp) -> dict[str, list[str]]:
    table: DataTable[str] = app.query_one("#runs-table", DataTable)
    return {
        str(key.value): [str(c) for c in table.get_row(key)] for key in table.rows
    }  # fmt: skip


def notes(app: XilbenchApp) -> list[str]:
    return [str(n.message) for n in app._notifications]


async def test_runs_tab_lists_crashed_and_running_partials(tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    with start(runs, "crash") as crashed:
        assert crashed.wait(120) == -9  # SIGKILL in the run's loop
    with start(runs, "hold") as writing:
        try:
            await _look(runs, writing)
        finally:
            writing.kill()


async def _look(runs: Path, writing: subprocess.Popen[str]) -> None:
    """The Runs tab and `runs list` while one partial is a crash's and one is written."""
    assert writing.stdout is not None and writing.stdout.readline() == "in the loop\n"
    by_state = {p.writing: p.run_id for p in iter_partials(runs)}
    assert set(by_state) == {False, True}
    dead, alive = by_state[False], by_state[True]
    listing = xilbench("runs", "--runs-dir", runs, "list").stdout.splitlines()

    app = XilbenchApp(runs_dir=runs)
    async with app.run_test(size=(120, 36)) as pilot:
        await pilot.press("3")
        await pilot.pause()
        rows = cells(app)
        assert list(rows) == [alive, dead]  # newest first, as the CLI lists them
        for run_id, status in (
            (dead, "partial: crashed (runs recover)"),
            (alive, "partial: running"),
        ):
            base, rid, config, mode, duration, shown, cycle, _date = rows[run_id]
            assert (rid, config, mode, duration, cycle) == (
                run_id, "A1", "accel.", "60 s", "wltc-class3b")  # fmt: skip
            assert shown.endswith(f"]{status}[/]") and base == ""
            # the same words as `xilbench runs list`
            assert any(run_id in line and status in line for line in listing), listing
        hint = str(app.query_one("#runs-hint").render())
        assert "1 crashed: xilbench runs recover --all" in hint

        # What needs a committed run says why not, in words.
        table = app.query_one("#runs-table", DataTable)
        table.move_cursor(row=1)
        await pilot.press("e")
        await pilot.pause()
        assert notes(app)[-1] == (
            f"{dead} crashed before it was committed: xilbench runs recover {dead}"
        )
        table.move_cursor(row=0)
        await pilot.press("b")
        await pilot.pause()
        assert notes(app)[-1] == f"{alive} is still being written: wait until it is committed"
        assert not (runs / "exports").exists() and not (runs / "baselines.json").exists()
