"""The Live tab: run state, progress and times, node/peer/link/health panel, live plots, log."""

from __future__ import annotations

import time
from typing import ClassVar

import numpy as np
from textual.app import ComposeResult, RenderResult
from textual.containers import Grid, Horizontal, Vertical
from textual.content import Content
from textual.reactive import reactive
from textual.widget import Widget
from textual.widgets import ProgressBar, RichLog
from textual_plotext import Plot as Plotext
from textual_plotext import PlotextPlot

from console.tui.live import PLOTS, LiveModel, LogLine, bench_state, pace_lag_s

MAX_POINTS = 150
"""Points per plotted line: a plot is about 30 cells (60 braille dots) wide at 100 columns,
70 at 200; more points only cost drawing time."""
STATE_STYLE = {
    "idle": "dim",
    "starting": "yellow",
    "running": "b green",
    "stopping": "yellow",
    "complete": "b cyan",
    "stopped": "b cyan",
    "aborted": "b yellow",
    "failed": "b red",
}
LEVEL_STYLE = {"info": "cyan", "warning": "yellow", "error": "b red"}
PAGES = (("speed", "fc", "battery"), ("soc", "torque", "rtt"))
"""On a short terminal the plots show three at a time; ``p`` turns the page."""
LINE_COLORS = ("cyan", "gray")
"""First line of a plot, then its reference (the speed's cycle trace): no legend box over the
data, the title names them."""


def _fmt_ms(seconds: float | None) -> str:
    if seconds is None:
        return "—"
    ms = 1e3 * seconds
    return f"{ms:.0f}" if ms >= 1000 else f"{ms:.1f}"


BASELINE_COLOR = "orange"
COUPLING_COLORS = ("gray", "magenta")
"""A compensated run's torque demand at Module II as received, then as used (predicted)."""
SHORT_TITLES = {
    "speed": ("Speed",),
    "fc": ("FC power", "FC"),
    "battery": ("Battery",),
    "soc": ("SOC",),
    "torque": ("Torque",),
    "rtt": ("RTT",),
}
"""A plot's names when its whole title does not fit (80 columns: some 26 cells a plot)."""


def _deviation(model: LiveModel, name: str, scale: float, unit: str) -> tuple[str, ...]:
    """The Δrms tails, longest first: the running RMSE against the baseline with its unit
    and the level it gives so far (the live rule is the RMSE alone; the verdict at the end
    tests the RMS with its confidence interval, hence "so far")."""
    tracker = model.deviation
    rmse = tracker.rmse(name) if tracker is not None else None
    if tracker is None or rmse is None:
        return ("",)
    value = f"{rmse * scale:.3g} {unit}"
    level = (tracker.level(name) or "").upper()
    if not level:
        return (f" · Δrms {value}", f" Δ{value}")
    return (
        f" · Δrms {value}, {level} so far",
        f" · Δrms {value} {level} so far",
        f" · Δrms {value} {level}",
        f" Δ{value} {level}",
    )


def plot_titles(key: str, model: LiveModel, note: str) -> tuple[str, ...]:
    """A plot's titles, longest first (``Plot.titles``: the first that fits is shown)."""
    title, names, scale, unit = PLOTS[key]
    refs = " · ref grey" if len(names) > 1 and model.baseline is None else ""
    tails = _deviation(model, names[0], scale, unit)
    if key == "torque" and model.compensated:
        heads: tuple[str, ...] = COUPLING_TITLES
    else:
        heads = (f"{title} [{unit}]{refs}", f"{title} [{unit}]", title, *SHORT_TITLES[key])
    return tuple(dict.fromkeys(h + t + note for t in tails for h in heads))


def pace_text(model: LiveModel) -> str:
    """A real-time run: on pace or how far behind; an accelerated one: its real-time factor."""
    if model.mode == "realtime":
        lag = pace_lag_s(model)
        if lag is None:
            return "real time"
        return "on pace" if lag < PACE_SLACK_S else f"late {lag:.1f} s"
    return f"RTF {_fmt_rtf(model.realtime_factor)}"


PACE_SLACK_S = 1.0
"""A real-time run whose simulated time trails the wall clock by less (its data arrive a
quarter second apart, each batch up to a quarter second old) is on pace."""


def _fmt_rtf(rtf: float | None) -> str:
    if rtf is None:
        return "—"
    return f"{rtf:.0f}×" if rtf >= 100 else f"{rtf:.1f}×"


def _fixed(value: float | None, fmt: str) -> str:
    return "—" if value is None or not np.isfinite(value) else format(value, fmt)


def bench_lines(model: LiveModel) -> tuple[str, str]:
    """The bench readout: named quantities with units at fixed precision, and its state."""
    if not model.has_bench:
        return f"bench — (no bench in {model.config or 'this run'})", ""
    b = model.bench.get
    first = (
        f"bench shaft {_fixed(b('bench_shaft_speed_rpm'), '4.0f')} rpm  "
        f"drive {_fixed(b('bench_drive_torque_nm'), '+5.2f')}  "
        f"load {_fixed(b('bench_load_torque_nm'), '+5.2f')} N·m"
    )
    second = (
        f"      windings {_fixed(b('bench_drive_winding_c'), '5.1f')} / "
        f"{_fixed(b('bench_load_winding_c'), '5.1f')} °C · {bench_state(model)}"
    )
    return first, second


def health_text(model: LiveModel) -> str:
    """Loop health per node: late exchanges, worst lateness, overruns."""
    if not model.health:
        return "loop  — (measured in real time)" if model.mode != "realtime" else "loop  —"
    nodes: dict[str, list[str]] = {}
    for key, value in model.health.items():
        node, _, what = key.partition(" ")
        if what == "late":
            nodes.setdefault(node, []).append(f"late {value:.0f}")
        elif what == "worst ms":
            nodes.setdefault(node, []).append(f"worst {value:.1f} ms")
        elif what == "overruns":
            nodes.setdefault(node, []).append(f"overruns {value:.0f}")
        else:
            nodes.setdefault(key.removeprefix("health_"), []).append(f"{value:g}")
    return "loop  " + " · ".join(f"{n} {' '.join(parts)}" for n, parts in nodes.items())


def nice_range(lo: float, hi: float) -> tuple[float, float, int]:
    """A y range around [lo, hi] that is never narrower than 1 % of its level, and the number
    of decimals its ticks need: an SOC that moves by 0.002 % reads 60.0, not 60.000000000."""
    mid, span = (lo + hi) / 2, hi - lo
    floor = max(abs(mid) * 0.01, 1e-3)
    if span < floor:
        lo, hi, span = mid - floor / 2, mid + floor / 2, floor
    decimals = int(min(3, max(0, -np.floor(np.log10(span / 2)))))
    return lo, hi, decimals


COUPLING_TITLES = (
    "Torque [N·m] · got grey · used magenta",
    "Torque · got grey · used magenta",
    "Torque got grey/used mag",
)
"""The torque plot's title in a compensated run, longest first (the one that fits is shown)."""

NO_LINK_TITLES = ("Roundtrip delay — no link in this run", "Roundtrip — no link", "no link")


def fitting(titles: tuple[str, ...], width: int, reserve: int = 0) -> str:
    """The first of ``titles`` that fits a plot ``width`` cells wide whose y tick labels and
    axis take ``reserve`` cells: plotext centres a title on the canvas and leaves it out
    altogether if it runs past either edge, so the shortest is cut if need be."""

    def fits(n: int) -> bool:
        start = reserve + (width - 1 - reserve) // 2 - n // 2  # as plotext places it
        return start >= 0 and start + n <= width

    fit = next((t for t in titles if fits(len(t))), None)
    if fit is not None:
        return fit
    n = len(titles[-1])
    while n > 1 and not fits(n):
        n -= 1
    return titles[-1][: n - 1] + "…"


def _line(
    plt: Plotext, t: np.ndarray, v: np.ndarray, color: str, lo: float, hi: float, scale: float = 1.0
) -> tuple[float, float]:
    """One trace, at most ``MAX_POINTS`` of its finite samples; the y range ``lo``–``hi``
    widened to it."""
    step = max(1, len(t) // MAX_POINTS)
    y = v[::step] * scale
    ok = np.isfinite(y)
    if ok.any():
        plt.plot(t[::step][ok].tolist(), y[ok].tolist(), color=color)
        lo, hi = min(lo, float(y[ok].min())), max(hi, float(y[ok].max()))
    return lo, hi


def _coupling(plt: Plotext, model: LiveModel, lo: float, hi: float) -> tuple[float, float]:
    """A compensated run: the demand as Module II received it and as it used it (predicted),
    one motor's share, beside the motor's torque; the y range ``lo``–``hi`` widened to them."""
    series = model.coupling_series()
    if series is None:
        return lo, hi
    t, *values = series
    for v, color in zip(values, COUPLING_COLORS, strict=True):
        lo, hi = _line(plt, t, v, color, lo, hi)
    return lo, hi


class Plot(PlotextPlot):
    """A plotext plot that builds its picture only when its data or size changed.

    Textual renders a widget again whenever the screen is laid out again (a log line, a
    footer change, a resize), and each build of a plotext canvas costs tens of milliseconds
    on the interpreter the run thread needs; an unchanged plot reuses its last picture.
    """

    _cache: tuple[tuple[int, int, str, int], RenderResult] | None = None
    version = 0
    """Bumped by whoever changes the data (``LivePane._plot``)."""
    titles: tuple[str, ...] = ()
    """Titles to choose from, longest first: the first that fits the width is shown."""
    reserve = 0
    """Cells the y tick labels and the axis take on the left (the canvas is right of them)."""
    build_s: ClassVar[float] = 0.0
    """CPU seconds all plots have spent building pictures (the console paces plots by it)."""

    def render(self) -> RenderResult:
        key = (self.size.width, self.size.height, self.app.theme, self.version)
        if self._cache is None or self._cache[0] != key:
            start = time.thread_time()
            if self.titles:
                self.plt.title(fitting(self.titles, self.size.width, self.reserve))
            self._cache = (key, super().render())
            Plot.build_s += time.thread_time() - start
        return self._cache[1]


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
    page: reactive[int] = reactive(0, layout=False)

    def compose(self) -> ComposeResult:
        with Horizontal(id="live-top"):
            with Vertical(id="run-box") as box:
                box.border_title = "Run"
                yield Readout("no run yet: s in Setup (1)", id="run-status")
                yield ProgressBar(total=1.0, show_eta=False, id="progress")
                yield Readout("", id="run-times")
                yield Readout("", id="run-note")
            state = Readout("", id="run-side")
            state.border_title = "Nodes · link · loop · bench"
            yield state
        with Grid(id="plots"):
            for key, (title, _names, _scale, unit) in PLOTS.items():
                page = next(k for k, keys in enumerate(PAGES) if key in keys)
                plot = Plot(id=f"plot-{key}", classes=f"plot page{page + 1}")
                plot.plt.title(f"{title} [{unit}]")
                yield plot
        log = RichLog(id="log", markup=True, wrap=False, max_lines=2000)
        log.border_title = "Events"
        yield log

    def watch_page(self, page: int) -> None:
        self.query_one("#plots").set_class(page == 1, "-page2")

    def show(self, model: LiveModel, lines: list[LogLine], plots: bool = True) -> None:
        """Bring the pane up to date with ``model``; ``lines`` are new log entries."""
        style = STATE_STYLE.get(model.state, "")
        head = f"[b]{model.config or '—'}[/] · [{style}]{model.state}[/]"
        if model.mode:
            head += f" · {model.mode}"
        self.query_one("#run-status", Readout).update(head)
        self.query_one("#progress", ProgressBar).update(progress=model.progress)
        self.query_one("#run-times", Readout).update(
            f"sim  {model.sim_time_s:8.2f} / {model.duration_s:.0f} s\n"
            f"wall {model.wall_time_s:8.2f} s  {pace_text(model)}"
        )
        note = model.phase
        self.query_one("#run-note", Readout).update(f"[yellow]{note}[/]" if note else "")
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
                f"RTT   now {_fmt_ms(r.current_s)} mean {_fmt_ms(r.mean_s)} "
                f"p99 {_fmt_ms(r.p99_s)} ms loss {r.loss_pct:.2f}%"
            )
        elif model.networked:
            link = "RTT   — (waiting for the first echo)"
        else:
            link = "RTT   — (no link in this run)"
        first, second = bench_lines(model)
        text = (
            f"nodes {nodes} · WLTP {model.violations} · spikes {model.spikes}\n"
            f"{link}\n{health_text(model)}\n{first}"
        )
        return text + (f"\n{second}" if second else "")

    def _plot(self, model: LiveModel) -> None:
        for key, (_title, names, scale, _unit) in PLOTS.items():
            plot = self.query_one(f"#plot-{key}", Plot)
            if not plot.display:  # the other page on a short terminal: not drawn at all
                continue
            plt = plot.plt
            plt.clear_data()
            missing = all(model.series(n) is None for n in names)
            note = " — not in this run" if missing and model.samples else ""
            plot.titles = plot_titles(key, model, note)
            if key == "rtt" and not model.networked and model.state != "idle":
                plot.titles = NO_LINK_TITLES  # a direct run: no roundtrip to draw at all
            plt.title(plot.titles[0])
            lo, hi = np.inf, -np.inf
            for name, color in zip(names, LINE_COLORS, strict=False):
                series = model.series(name)
                if series is None:
                    continue
                lo, hi = _line(plt, *series, color, lo, hi, scale)
            if key == "torque":
                lo, hi = _coupling(plt, model, lo, hi)
            base = model.baseline_series(names[0])
            if base is not None:  # the baseline beside the live trace, same sim_time
                lo, hi = _line(plt, *base, BASELINE_COLOR, lo, hi, scale)
            if np.isfinite(lo):
                y0, y1, decimals = nice_range(lo, hi)
                ticks = [y0, (y0 + y1) / 2, y1]
                plt.ylim(y0, y1)
                labels = [f"{round(v, decimals) + 0.0:.{decimals}f}" for v in ticks]
                plt.yticks(ticks, labels)
                plot.reserve = max(len(label) for label in labels) + 1
            plot.version += 1
            plot.refresh()

    def clear(self) -> None:
        self.query_one("#log", RichLog).clear()
