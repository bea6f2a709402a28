"""An accelerated run's plots cost the run its interpreter: they are redrawn no more often than
keeps their drawing to a small share of the wall time, from the first redraw on."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from textual.widgets import Input

from console.tui.app import XilbenchApp
from console.tui.live_pane import Plot
from console.tui.run_control import ACCELERATED_PLOT_SHARE, FIRST_PLOT_COST_S
from link.run import execute_run
from tests.console.console_helpers import Paced

SIZE = (100, 30)


class Watching:
    """Notes, at each batch the run hands on, how long the run has gone and how often the
    plots have been drawn with data (``Plot.version``, bumped by each redraw; not the first
    paint of the empty plots, which a loaded machine may do after the run has started)."""

    def __init__(self, inner: Any, seen: list[tuple[float, int]], plot: Plot) -> None:
        self.inner, self.seen, self.plot, self.t0 = inner, seen, plot, 0.0

    def on_start(self, run_id: str, run_dir: Path, duration_s: float) -> None:
        self.t0 = time.monotonic()  # the plots' clock starts with the run, after its set-up
        self.inner.on_start(run_id, run_dir, duration_s)

    def on_samples(self, batch: Any) -> None:
        self.seen.append((time.monotonic() - self.t0, self.plot.version))
        self.inner.on_samples(batch)

    def on_link(self, batch: Any) -> None:
        self.inner.on_link(batch)

    def on_event(self, level: Any, text: str) -> None:
        self.inner.on_event(level, text)

    def on_finish(self, status: str, reason: str | None) -> None:
        self.inner.on_finish(status, reason)


async def test_the_first_redraw_of_an_accelerated_run_waits_for_its_share(tmp_path: Path) -> None:
    seen: list[tuple[float, int]] = []
    plots: list[Plot] = []

    def run_fn(request: Any, observer: Any, stop: Any) -> Path:
        # An accelerated A1 that lasts 5 s of wall time, as a long cycle would.
        return execute_run(request, Paced(Watching(observer, seen, plots[0])), stop)

    app = XilbenchApp(runs_dir=tmp_path, run_fn=run_fn)
    async with app.run_test(size=SIZE) as pilot:
        plots.append(app.query_one("#plot-speed", Plot))
        app.query_one("#duration", Input).value = "5"
        await pilot.press("s")
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert app.model.state == "complete" and app.model.mode == "accelerated"
        speed = app.query_one("#plot-speed", Plot).plt._active.monitor
        assert speed.y and len(speed.y[0]) > 0  # drawn once the run ended
    first_due = FIRST_PLOT_COST_S / ACCELERATED_PLOT_SHARE
    assert first_due >= 2.0
    start = seen[0][1]
    early = [drawn for t, drawn in seen if t < first_due - 0.2]
    assert early and all(drawn == start for drawn in early)  # no redraw before its share
    assert seen[-1][1] > start  # but one while the run still went
