"""Run orchestration: the contract the CLI and the TUI use to make a run.

``execute_run(request, observer, stop)`` runs one configuration to its end (or until ``stop``
is set, or a fault) and returns the committed run folder. Live data reaches the observer in
batches (``SampleBatch``) so that a UI can throttle; events are short texts with a level.
``on_start`` gets the (still hidden) run folder: an observer may write files into it (the
console's Rerun recorder writes ``recording.rrd``) and must close them in ``on_finish``, which
runs before the folder is committed. ``link`` never imports rerun or textual: recording and
display are observers supplied by ``console``.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Protocol

import numpy as np
import pandas as pd

from link.configs import get_configuration
from link.direct import SIGNALS, run_direct
from link.record import base_meta, link_summary, now_iso, trace_check
from link.runnable import mode_error, runnable_reason
from sim.cycles import load_cycle
from sim.errors import ConfigError, RunAbortedError
from sim.modules import EXCHANGE_DT
from sim.presets import load_preset
from sim.wltp import LiveTraceCheck
from store import RunWriter, new_run_id

Mode = Literal["accelerated", "realtime"]


@dataclass(frozen=True)
class RunRequest:
    """Everything that defines a run (the CLI's `xilbench run` options)."""

    config: str
    """Configuration name (A1..B3 or a user's)."""
    cycle: str = "wltc-class3b"
    """Cycle name (``wltc-class1`` ... ``wltc-class3b``) or a CSV path."""
    duration_s: float | None = None
    """Simulated seconds to run; ``None`` is the whole cycle."""
    mode: Mode = "accelerated"
    preset: str = "default"
    """Preset name (``default``, ``paper``) or a TOML path."""
    runs_dir: Path = Path("runs")
    seed: int = 0
    rrd: Path | None = None
    """Extra copy of the recording; the run folder always gets ``recording.rrd``."""
    viewer: str | None = None
    """Rerun viewer URL to stream to live, or ``None``."""
    config_file: Path | None = None
    """A user's configurations file (adds to / overrides the shipped A1..B3)."""
    options: dict[str, str] = field(default_factory=dict)
    """Configuration-specific options (remote endpoint, CAN interface, ...)."""


@dataclass(frozen=True)
class SampleBatch:
    """Consecutive 100 Hz samples: ``time_s`` and one array per signal (same length)."""

    time_s: np.ndarray
    columns: dict[str, np.ndarray]


class RunObserver(Protocol):
    """Receives live data from a run; called from the run's thread, must not block long."""

    def on_start(self, run_id: str, run_dir: Path, duration_s: float) -> None: ...

    def on_samples(self, batch: SampleBatch) -> None: ...

    def on_event(self, level: Literal["info", "warning", "error"], text: str) -> None: ...

    def on_finish(self, status: str, reason: str | None) -> None:
        """Called before the run folder is committed: flush and close files written into it."""
        ...


class NullObserver:
    def on_start(self, run_id: str, run_dir: Path, duration_s: float) -> None:
        pass

    def on_samples(self, batch: SampleBatch) -> None:
        pass

    def on_event(self, level: Literal["info", "warning", "error"], text: str) -> None:
        pass

    def on_finish(self, status: str, reason: str | None) -> None:
        pass


class FanOut:
    """One observer that passes every callback on to several."""

    def __init__(self, *observers: RunObserver) -> None:
        self.observers = observers

    def on_start(self, run_id: str, run_dir: Path, duration_s: float) -> None:
        for obs in self.observers:
            obs.on_start(run_id, run_dir, duration_s)

    def on_samples(self, batch: SampleBatch) -> None:
        for obs in self.observers:
            obs.on_samples(batch)

    def on_event(self, level: Literal["info", "warning", "error"], text: str) -> None:
        for obs in self.observers:
            obs.on_event(level, text)

    def on_finish(self, status: str, reason: str | None) -> None:
        for obs in self.observers:
            obs.on_finish(status, reason)


class StopRequest(threading.Event):
    """A stop the operator (or a fault handler) asks for, with its reason."""

    def __init__(self) -> None:
        super().__init__()
        self.reason = "stopped by operator"

    def request(self, reason: str = "stopped by operator") -> None:
        self.reason = reason
        self.set()


BATCH_SAMPLES = 200
"""Samples per live batch (2 s of simulated time at 100 Hz)."""


def execute_run(
    request: RunRequest,
    observer: RunObserver | None = None,
    stop: threading.Event | None = None,
) -> Path:
    """Run ``request`` and return the committed run folder.

    A run that a stop or fault ends early is committed with status ``aborted`` and its reason,
    all samples up to that point kept; then ``RunAbortedError`` carries the folder's path.
    Invalid input raises ``ConfigError`` before any folder is made.
    """
    observer = observer or NullObserver()
    stop = stop or StopRequest()
    cfg = get_configuration(request.config, request.config_file)
    reason = runnable_reason(cfg)
    if reason is not None:
        raise ConfigError(f"configuration {cfg.name} cannot run in this build: {reason}")
    reason = mode_error(cfg, request.mode)
    if reason is not None:
        raise ConfigError(reason)
    if request.mode != "accelerated" and cfg.coupling == "direct":
        raise ConfigError(f"configuration {cfg.name}: mode {request.mode!r} needs the link nodes")
    preset = load_preset(request.preset)
    cycle = load_cycle(request.cycle)
    duration = cycle.duration_s if request.duration_s is None else request.duration_s
    if not 0 < duration <= cycle.duration_s:
        raise ConfigError(
            f"--duration must be in (0, {cycle.duration_s:g}] s for cycle {cycle.name}, "
            f"got {duration:g}"
        )
    run_id = new_run_id(cfg.name)
    writer = RunWriter(request.runs_dir, run_id)
    meta = base_meta(
        run_id, cfg, cycle, preset, mode=request.mode, seed=request.seed, duration_s=duration
    )
    if cfg.coupling == "network":
        from link.netrun import run_network

        return run_network(
            request, cfg, observer, stop, writer=writer, meta=meta, duration_s=duration
        )
    meta["sites"] = [{"module": "I+II", "site": "local", "process": os.getpid()}]
    writer.write_meta(meta)
    observer.on_start(run_id, writer.dir, duration)
    observer.on_event("info", f"run {run_id}: {cfg.name} on {cycle.name}, {duration:g} s")
    wall0 = time.monotonic()

    times = np.arange(round(duration / EXCHANGE_DT) + 1) * EXCHANGE_DT
    live_check = LiveTraceCheck(times, cycle.speed_at(times) * 3.6)
    speed_col = SIGNALS.index("vehicle_speed_mps")

    def on_batch(start: int, end: int, data: np.ndarray) -> bool:
        rows = data[start:end]
        for t, off in live_check.update(start, rows[:, speed_col] * 3.6):
            observer.on_event(
                "warning", f"WLTP trace left the ±2 km/h band at {t:.2f} s ({off:+.1f} km/h)"
            )
        observer.on_samples(
            SampleBatch(
                time_s=rows[:, 0].copy(),
                columns={name: rows[:, i].copy() for i, name in enumerate(SIGNALS) if i},
            )
        )
        return not stop.is_set()

    data, m1, m2, fault = run_direct(
        preset, cycle, duration, batch=BATCH_SAMPLES, on_batch=on_batch
    )
    wall = time.monotonic() - wall0
    signals = pd.DataFrame(data, columns=list(SIGNALS))
    link = pd.DataFrame(
        {
            "seq": np.arange(len(signals), dtype=np.int64),
            "sent_s": signals["time_s"].to_numpy(),
            "received_s": signals["time_s"].to_numpy(),
            "rtt_s": np.zeros(len(signals)),
            "lost": np.zeros(len(signals), dtype=bool),
            "late": np.zeros(len(signals), dtype=bool),
        }
    )
    complete = len(signals) == round(duration / EXCHANGE_DT) + 1
    stop_reason = getattr(stop, "reason", "stopped by operator")
    status, reason = ("complete", None) if complete else ("aborted", fault or stop_reason)
    check = trace_check(signals)
    meta.update(
        status=status,
        reason=reason,
        ended_at=now_iso(),
        samples=len(signals),
        simulated_s=float(signals["time_s"].iloc[-1]),
        wall_time_s=wall,
        realtime_factor=float(signals["time_s"].iloc[-1]) / wall if wall > 0 else None,
        wltp=check.as_dict(),
        link=link_summary(link),
        energy={**m1.energy(), **m2.energy()},
    )
    writer.write_table("signals", signals)
    writer.write_table("link", link)
    if check.violations:
        observer.on_event(
            "warning",
            f"WLTP trace: {len(check.violations)} violations, {check.violation_time_s:.1f} s "
            f"outside the band, RMSSE {check.rmsse_kmh:.2f} km/h",
        )
    observer.on_event(
        "info" if complete else "error", f"run {status}" + (f": {reason}" if reason else "")
    )
    observer.on_finish(status, reason)
    writer.write_meta(meta)
    path = writer.commit()
    if not complete:
        raise RunAbortedError(f"run {run_id} aborted: {reason}; data kept in {path}", path)
    return path
