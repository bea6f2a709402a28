"""The Live tab: run state, progress and times, node/peer/link/health panel, live plots, log."""

from __future__ import annotations

import numpy as np
from textual.app import ComposeResult
from textual.containers import Grid, Horizontal, Vertical
from textual.content import Content
from textual.reactive import reactive
from textual.widget import Widget
from textual.widgets import ProgressBar, RichLog
from textual_plotext import PlotextPlot

from console.tui.live import PLOTS, LiveModel, LogLine

MAX_POINTS = 150
"""Points per plotted line: a plot is about 30 cells (60 braille dots) wide at 100 columns,
70 at 200; more points only cost drawing time."""
STATE_STYLE = {
    "idle": "dim",
    "starting": "yellow",
    "running": "b green",
    "stopping": "yellow",
    "complete": "b cyan",
    "aborted": "b yellow",
    "failed": "b red",
}
LEVEL_STYLE = {"info": "cyan", "warning": "yellow", "error": "b red"}


def _fmt_ms(seconds: float | None) -> str:
    return "—" if seconds is None else f"{1e3 * seconds:.1f}"


class Readout(Widget):
    """A few lines of text that change several times a second.

    Unlike ``Static.update`` (which asks for a new layout of the whole screen), setting
    ``text`` only repaints this widget: its size is fixed in the stylesheet.
    """

    text: reactive[str] = reactive("", layout=False)

    def __init__(self, text: str = "", *, id: str | None = None) -> None:  # noqa: A002
        super().__init__(id=id)
        self.set_reactive(Readout.text, text)

    def render(self) -> Content:
        return Content.from_markup(self.text)

    def update(self, text: str) -> None:
        self.text = text


class LivePane(Vertical):
    def compose(self) -> ComposeResult:
        with Horizontal(id="live-top"):
            with Vertical(id="run-box") as box:
                box.border_title = "Run"
                yield Readout("no run yet — choose a configuration and press s", id="run-status")
                yield ProgressBar(total=1.0, show_eta=False, id="progress")
                yield Readout("", id="run-times")
            state = Readout("", id="run-side")
            state.border_title = "Nodes · link · health"
            yield state
        with Grid(id="plots"):
            for key, (title, _names, _scale, unit) in PLOTS.items():
                plot = PlotextPlot(id=f"plot-{key}", classes="plot")
                plot.plt.title(f"{title} [{unit}]")
                yield plot
        log = RichLog(id="log", markup=True, wrap=False, max_lines=2000)
        log.border_title = "Events"
        yield log

    def show(self, model: LiveModel, lines: list[LogLine], plots: bool = True) -> None:
        """Bring the pane up to date with ``model``; ``lines`` are new log entries."""
        style = STATE_STYLE.get(model.state, "")
        head = f"[b]{model.config or '—'}[/] · [{style}]{model.state}[/]"
        if model.mode:
            head += f" · {model.mode}"
        if model.reason:
            head += f" · {model.reason}"
        self.query_one("#run-status", Readout).update(head)
        self.query_one("#progress", ProgressBar).update(progress=model.progress)
        rtf = model.realtime_factor
        self.query_one("#run-times", Readout).update(
            f"sim  {model.sim_time_s:8.2f} / {model.duration_s:.0f} s\n"
            f"wall {model.wall_time_s:8.2f} s   RTF {'—' if rtf is None else f'{rtf:.1f}×'}"
        )
        self.query_one("#run-side", Readout).update(self._side_text(model))
        if plots:
            self._plot(model)
        log = self.query_one("#log", RichLog)
        for line in lines:
            lvl = LEVEL_STYLE.get(line.level, "")
            log.write(f"[dim]{line.sim_time_s:8.2f} s[/] [{lvl}]{line.level:<7}[/] {line.text}")

    def _side_text(self, model: LiveModel) -> str:
        nodes = ", ".join(f"{k} {v}" for k, v in model.nodes.items()) or "—"
        r = model.rtt
        if r.received or r.lost:
            link = (
                f"RTT now {_fmt_ms(r.current_s)} · mean {_fmt_ms(r.mean_s)} · "
                f"p99 {_fmt_ms(r.p99_s)} ms · loss {r.loss_pct:.2f} %"
            )
        elif model.networked:
            link = "RTT — (from the run's link table when it ends)"
        else:
            link = "RTT — (no link in this run)"
        health = ", ".join(
            f"{k.removeprefix('health_')} {v:g}" for k, v in model.health.items()
        ) or ("— (measured in real time)" if model.mode != "realtime" else "—")
        bench = ", ".join(f"{k.removeprefix('bench_')} {v:g}" for k, v in model.bench.items())
        text = f"nodes  {nodes}\nlink   {link}\nloop   {health}"
        text += f"\nbench  {bench or '— (no bench)'}"
        text += f"\nWLTP violations {model.violations} · link spikes {model.spikes}"
        return text

    def _plot(self, model: LiveModel) -> None:
        for key, (title, names, scale, unit) in PLOTS.items():
            plot = self.query_one(f"#plot-{key}", PlotextPlot)
            plt = plot.plt
            plt.clear_data()
            missing = all(model.series(n) is None for n in names)
            note = " — not in this run" if missing and model.samples else ""
            plt.title(f"{title} [{unit}]{note}")
            for name in names:
                series = model.series(name)
                if series is None:
                    continue
                t, v = series
                step = max(1, len(t) // MAX_POINTS)
                y = v[::step] * scale
                ok = np.isfinite(y)
                if ok.any():
                    label = "ref" if name.endswith("_ref_mps") else None
                    plt.plot(t[::step][ok].tolist(), y[ok].tolist(), label=label)
            plot.refresh()

    def clear(self) -> None:
        self.query_one("#log", RichLog).clear()
