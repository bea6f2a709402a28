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

import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Protocol

import numpy as np

if TYPE_CHECKING:
    from link.configs import TestConfiguration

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


def execute_run(
    request: RunRequest,
    observer: RunObserver | None = None,
    stop: threading.Event | None = None,
) -> Path:
    """Run ``request`` and return the committed run folder (status complete or aborted)."""
    from link.configs import get_configuration

    cfg = get_configuration(request.config, request.config_file)
    obs: RunObserver = observer or NullObserver()
    if cfg.coupling == "network":
        from link.netrun import execute_network_run

        return execute_network_run(request, cfg, obs, stop, base_meta(request, cfg))
    raise NotImplementedError  # A1 (direct coupling): the simulation issue


def base_meta(request: RunRequest, cfg: TestConfiguration) -> dict[str, Any]:
    """The part of ``run.json`` that every run has, whatever its coupling."""
    from importlib.metadata import PackageNotFoundError, version

    versions: dict[str, str | None] = {}
    for dist in ("xilbench", "eclipse-zenoh", "numpy"):
        try:
            versions[dist] = version(dist)
        except PackageNotFoundError:
            versions[dist] = None
    return {
        "config": cfg.as_dict(),
        "cycle": request.cycle,
        "preset": request.preset,
        "duration_s": request.duration_s,
        "options": dict(request.options),
        "software": versions,
    }
