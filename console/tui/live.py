"""The live state of one run as the console sees it: pure data, no Textual.

``LiveModel.ingest`` takes the drained batches and events; the panes read plain values from
it (progress, times, real-time factor, plot windows, roundtrip-delay statistics, health) and
the new log lines. Keeping it free of widgets lets tests and the benchmark use it directly.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from console.overlay import DEVIATION_SIGNALS, Baseline, DeviationTracker
from console.run_status import display_status
from console.tui.live_link import LinkView, LogLine, RttStats
from console.tui.live_window import PlotWindow
from link.record.observer import KERNELS_WARM
from sim.units import KMH_PER_MPS

if TYPE_CHECKING:
    from link.run import SampleBatch

WLTP_EVENT = "WLTP trace left"
"""How a run's live trace check words a band violation (link/runs/direct_run.py, sim/wltp.py)."""
LATE_S = 0.001
"""A real-time exchange that starts more than one model step late is late (as the nodes count)."""

_NODE_EVENT = re.compile(r"^(?:node|peer) (?P<name>\S+) (?P<state>online|offline)\b")
_NODE_STARTED = re.compile(r"^started node (?P<name>\S+) \(pid (?P<pid>\d+)\)")
_RUN_STARTED = re.compile(r"^run \S+ started\b")
_NODE_READY = re.compile(r"^node (?P<name>\S+) ready\b")

# The signals the live view plots (run-folder names, ARCHITECTURE.md), display unit and scale.
PLOTS: dict[str, tuple[str, tuple[str, ...], float, str]] = {
    "speed": (
        "Speed",
        ("vehicle_speed_mps", "vehicle_speed_ref_mps"),
        KMH_PER_MPS,
        "km/h",
    ),
    "fc": ("Fuel cell power", ("fc_power_w",), 1e-3, "kW"),
    "battery": ("Battery power", ("battery_power_w",), 1e-3, "kW"),
    "soc": ("Battery SOC", ("battery_soc_pct",), 1.0, "%"),
    "torque": ("Motor torque", ("motor_torque_nm",), 1.0, "N·m"),
    "rtt": ("Roundtrip delay", ("rtt_s",), 1e3, "ms"),
}


PLOTTED = tuple(name for _title, names, _scale, _unit in PLOTS.values() for name in names)
COUPLING = ("demand_torque_received_nm", "demand_torque_used_nm")
"""Module II's wheel-torque demand as received and as used after the delay compensation
(``link.node.loops.COUPLING_COLUMNS``): kept for the torque plot in a compensated run."""
EVERY = (*DEVIATION_SIGNALS, "rtt_s", "link_lost")
"""The signals whose every sample the Live view uses (the deviation, roundtrip statistics)."""
INGESTED = tuple(dict.fromkeys((*PLOTTED, *COUPLING, *EVERY)))
"""... and with those the plotted ones, of which the plot window keeps the last minute."""


@dataclass
class LiveModel:
    """What the console knows about the current (or last) run."""

    config: str = ""
    mode: str = ""
    run_id: str | None = None
    run_dir: Path | None = None
    duration_s: float = 0.0
    state: str = "idle"
    """idle, starting, running, stopping, complete, stopped (by the operator, in order),
    aborted, failed."""
    reason: str | None = None
    sim_time_s: float = 0.0
    samples: int = 0
    started_at: float | None = None
    finished_at: float | None = None
    clock: Callable[[], float] = time.monotonic
    newest_arrival: float | None = None
    """Clock time at which the newest ingested batch reached the observer."""
    link: LinkView = field(default_factory=LinkView)
    """Roundtrip statistics, the roundtrip plot window, link spikes."""
    networked: bool = False
    """The modules talk over a link (else both run in one process)."""
    has_bench: bool = False
    """The MiniHiL bench is Module II's drivetrain (B configurations)."""
    bench_fault: str | None = None
    """The first bench fault event of the run, if any."""
    compensation: str = "none"
    """The run's delay compensation (``--compensation``): other than none, the torque plot
    shows the demand as received and as used beside the motor's torque."""
    motors: int = 1
    """In-wheel motors of the run's preset: the demand is the wheels' sum, the plot one motor's."""
    baseline: Baseline | None = None
    """The group's baseline, drawn beside the live traces (``console.overlay``)."""
    deviation: DeviationTracker | None = None
    nodes: dict[str, str] = field(default_factory=dict)
    """Node or peer name -> state (``online``, ``offline``, ``in-process``)."""
    health: dict[str, float] = field(default_factory=dict)
    bench: dict[str, float] = field(default_factory=dict)
    violations: int = 0
    window: PlotWindow = field(default_factory=PlotWindow, repr=False)
    """The last minute of the plotted signals (``console.tui.live_window``)."""
    stage: str = ""
    """What a starting run is doing now (from its events: nodes started, online, started)."""
    pace_origin: tuple[float, float] | None = None
    """(clock, sim time) when the first samples arrived: a real-time run's pace is measured
    from there (its start-up, compiling and connecting, is not lateness)."""

    # -- lifecycle ------------------------------------------------------------------------
    def begin(
        self,
        config: str,
        mode: str,
        nodes: dict[str, str] | None = None,
        networked: bool = False,
        bench: bool = False,
        baseline: Baseline | None = None,
        compensation: str = "none",
        motors: int = 1,
    ) -> None:
        clock = self.clock
        self.__init__(  # type: ignore[misc]
            config=config,
            mode=mode,
            state="starting",
            clock=clock,
            nodes=dict(nodes or {}),
            networked=networked,
            has_bench=bench,
            baseline=baseline,
            deviation=DeviationTracker(baseline) if baseline is not None else None,
            compensation=compensation,
            motors=max(1, motors),
        )
        self.started_at = clock()

    def started(self, run_id: str, run_dir: Path, duration_s: float) -> None:
        self.run_id, self.run_dir, self.duration_s = run_id, run_dir, duration_s
        self.state = "running"

    def finished(self, status: str, reason: str | None) -> None:
        self.state, self.reason = display_status(status, reason), reason
        self.finished_at = self.clock()
        for name, state in self.nodes.items():
            if state != "in-process":
                self.nodes[name] = "exited"

    def health_summary(self, summary: object) -> None:
        """Loop health per node from run.json (real-time runs): late steps and overruns."""
        if not isinstance(summary, dict):
            return
        for node, h in summary.items():
            if isinstance(h, dict):
                self.health[f"{node} late"] = float(h.get("late_steps", 0))
                self.health[f"{node} overruns"] = float(h.get("overruns", 0))

    def link_summary(self, summary: object) -> None:
        """At the end, the roundtrip statistics of run.json (``LinkView.summary``)."""
        self.link.summary(summary)

    @property
    def rtt(self) -> RttStats:
        return self.link.stats()

    @property
    def spikes(self) -> int:
        return self.link.spikes

    @property
    def active(self) -> bool:
        return self.state in ("starting", "running", "stopping")

    @property
    def phase(self) -> str:
        """One line on what the run is doing now (empty while it simply runs)."""
        if self.state == "starting" or (self.state == "running" and not self.samples):
            default = "nodes starting, compiling models" if self.networked else "compiling models"
            return f"starting {self.wall_time_s:.0f} s — {self.stage or default}"
        if self.state == "stopping":
            return (
                "stopping — bench to zero torque, then saving"
                if self.has_bench
                else ("stopping — saving the data so far")
            )
        return self.reason or ""

    # -- derived values -------------------------------------------------------------------
    @property
    def wall_time_s(self) -> float:
        if self.started_at is None:
            return 0.0
        end = self.finished_at if self.finished_at is not None else self.clock()
        return max(0.0, end - self.started_at)

    @property
    def progress(self) -> float:
        return min(1.0, self.sim_time_s / self.duration_s) if self.duration_s > 0 else 0.0

    @property
    def realtime_factor(self) -> float | None:
        wall = self.wall_time_s
        return self.sim_time_s / wall if wall > 0 and self.sim_time_s > 0 else None

    def baseline_series(self, name: str) -> tuple[np.ndarray, np.ndarray] | None:
        """The baseline's (time_s, values) of ``name`` over the live plot window."""
        span = self.window.span()
        if self.baseline is None or name not in self.baseline.columns or span is None:
            return None
        bt, cols = self.baseline.window(*span)
        return (bt, cols[name]) if len(bt) else None

    @property
    def compensated(self) -> bool:
        """A networked run with a delay compensation: what was received and what was used
        differ, and the torque plot shows both."""
        return self.networked and self.compensation.partition(":")[0] in ("predictor", "model")

    def coupling_series(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """A compensated run: (time_s, demand as received, demand as used) in the plot window,
        per motor like ``motor_torque_nm``; else ``None``."""
        received, used = (self.window.series(name) for name in COUPLING)
        if not self.compensated or received is None or used is None:
            return None
        return received[0], received[1] / self.motors, used[1] / self.motors

    def series(self, name: str) -> tuple[np.ndarray, np.ndarray] | None:
        """(time_s, values) of ``name`` in the plot window, or ``None`` if the run lacks it."""
        if name == "rtt_s" and not self.networked:
            return None  # a direct run's rtt_s column is zeros: it has no roundtrip at all
        if name == "rtt_s" and self.link.window is not None:
            return self.link.window
        return self.window.series(name)

    # -- ingest ---------------------------------------------------------------------------
    def ingest(
        self, batches: list[SampleBatch], events: list[tuple[str, str, float]]
    ) -> list[LogLine]:
        """Add drained data; returns the new log lines (run events, link spikes).

        WLTP trace violations are found by the run itself (``sim.wltp.LiveTraceCheck``) and
        arrive as events; they are counted here.
        """
        lines = [LogLine(level, text, t) for level, text, t in events]
        for _level, text, _t in events:
            # Node runners report liveliness changes as "node I online", "peer KIT offline".
            m = _NODE_EVENT.match(text)
            if m:
                self.nodes[m["name"]] = m["state"]
                self.stage = "nodes up, handshake"
            m = _NODE_STARTED.match(text)
            if m:
                self.nodes[m["name"]] = f"started (pid {m['pid']})"
                self.stage = "nodes starting, compiling their models"
            if KERNELS_WARM in text:
                m = _NODE_READY.match(text)
                if m:  # READY: its kernels are warm and its peer is up
                    self.nodes[m["name"]] = "ready"
                ready = " and ".join(n for n, state in self.nodes.items() if state == "ready")
                self.stage = f"{KERNELS_WARM}, node {ready} ready" if m else KERNELS_WARM
            if _RUN_STARTED.match(text):
                self.stage = "started, first exchange"
            if text.startswith(WLTP_EVENT):
                self.violations += 1
            if self.bench_fault is None and "bench fault" in text:
                self.bench_fault = text
        batches = [b for b in batches if len(b.time_s)]
        if not batches:
            return lines
        # Only what the view uses is joined (a second of an accelerated run is hundreds of
        # batches of some 40 signals); of the readouts only the newest value counts.
        last = batches[-1].columns
        names = [n for n in INGESTED if n in last and all(n in b.columns for b in batches)]
        t = np.concatenate([b.time_s for b in batches])
        self.samples += len(t)
        self.sim_time_s = float(t[-1])
        if self.pace_origin is None:
            self.pace_origin = (self.clock(), self.sim_time_s)
        kept = (*PLOTTED, *COUPLING) if self.compensated else PLOTTED
        self.window.add(batches, [n for n in kept if n in names])
        cols = {n: np.concatenate([b.columns[n] for b in batches]) for n in names if n in EVERY}
        if self.deviation is not None:
            self.deviation.add(t, cols)
        if "rtt_s" in cols and self.networked:  # (a direct run's column is zeros)
            lines += self.link.ingest(t, cols["rtt_s"], cols.get("link_lost"))
        for name, v in last.items():
            if name.startswith(("health_", "loop_")):
                self.health[name] = float(v[-1])
            elif name.startswith("bench_"):
                self.bench[name] = float(v[-1])
        return lines

    def ingest_link(self, batches: list[SampleBatch]) -> list[LogLine]:
        """Networked runs: echoed roundtrips (``rtt_s``) and loop health per node
        (``health_<node>_lateness_s``) as they arrive (``RunObserver.on_link``)."""
        lines: list[LogLine] = []
        for b in batches:
            if not len(b.time_s):
                continue
            if "rtt_s" in b.columns:
                lines += self.link.ingest(b.time_s, b.columns["rtt_s"], None)
                self.link.append_window(b.time_s, np.asarray(b.columns["rtt_s"], dtype=float))
            for name, values in b.columns.items():
                if name.startswith("health_") and name.endswith("_lateness_s"):
                    node = name.removeprefix("health_").removesuffix("_lateness_s")
                    late = int((np.asarray(values) > LATE_S).sum())
                    self.health[f"{node} late"] = self.health.get(f"{node} late", 0.0) + late
                    worst = max(self.health.get(f"{node} worst ms", 0.0), 1e3 * float(values.max()))
                    self.health[f"{node} worst ms"] = round(worst, 1)
        return lines


def pace_lag_s(model: LiveModel) -> float | None:
    """Seconds the simulated time trails the wall clock since the first samples."""
    if model.pace_origin is None:
        return None
    c0, s0 = model.pace_origin
    end = model.finished_at if model.finished_at is not None else model.clock()
    return max(0.0, (end - c0) - (model.sim_time_s - s0))


def bench_state(model: LiveModel) -> str:
    """The bench as the operator needs it: fault, zero torque (stopped), driving, idle."""
    if not model.has_bench:
        return "no bench"
    if model.bench_fault:
        return "fault, zero torque"
    if not model.active or model.state == "stopping":
        return "zero torque" if model.state != "idle" else "—"
    if not model.bench:
        return "connecting"
    cmd = abs(model.bench.get("bench_drive_torque_cmd_nm", 0.0))
    return "driving" if cmd > 0.01 else "idle (0 N·m)"
