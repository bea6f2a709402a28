"""What a run tells the outside while it runs: sample batches, events, start and finish.

``link`` never imports rerun or textual: recording and display are observers supplied by
``console``. Observers are called from the run's thread and must not block long.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Protocol

import numpy as np

from sim.errors import RunStoreError

Level = Literal["info", "warning", "error"]

BATCH_SAMPLES = 200
"""Samples per live batch of a direct run (2 s of simulated time at 100 Hz)."""

KERNELS_WARM = "models compiled, kernels warm"
"""The start-up stage after which a run's first exchanges come at the compiled speed: an
in-process run says it with its first exchanges (the kernels load at their first call), a node
with its READY (it steps a throwaway module first). The console shows it as a stage."""


def kernels_warm_event(elapsed_s: float) -> str:
    """The event's text: the stage and how long the loading took."""
    return f"{KERNELS_WARM} ({elapsed_s:.1f} s)"


@dataclass(frozen=True)
class SampleBatch:
    """Consecutive 100 Hz samples: ``time_s`` and one array per signal (same length)."""

    time_s: np.ndarray
    columns: dict[str, np.ndarray]


class RunObserver(Protocol):
    """Receives live data from a run; called from the run's thread, must not block long."""

    def on_start(self, run_id: str, run_dir: Path, duration_s: float) -> None: ...

    def on_samples(self, batch: SampleBatch) -> None: ...

    def on_link(self, batch: SampleBatch) -> None:
        """Networked runs, as it arrives: each echoed packet's roundtrip at the time it was sent
        (``rtt_s``, ``link_late``), and each node's loop health per exchange in real time
        (``health_<node>_lateness_s``, ``health_<node>_compute_s``); times are not in order
        with ``on_samples``'s."""
        ...

    def on_event(self, level: Level, text: str) -> None: ...

    def on_finish(self, status: str, reason: str | None) -> None:
        """Called before the run folder is committed: flush and close files written into it.
        May raise ``RunStoreError`` (one line) when such a file could not be written whole
        and was removed (``link.runs.finish``); status ``failed`` with no reason: the folder is
        discarded."""
        ...


class NullObserver:
    def on_start(self, run_id: str, run_dir: Path, duration_s: float) -> None:
        pass

    def on_samples(self, batch: SampleBatch) -> None:
        pass

    def on_link(self, batch: SampleBatch) -> None:
        pass

    def on_event(self, level: Level, text: str) -> None:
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

    def on_link(self, batch: SampleBatch) -> None:
        for obs in self.observers:
            obs.on_link(batch)

    def on_event(self, level: Level, text: str) -> None:
        for obs in self.observers:
            obs.on_event(level, text)

    def on_finish(self, status: str, reason: str | None) -> None:
        """Every observer is finished; the first ``RunStoreError`` is raised after all."""
        failed: RunStoreError | None = None
        for obs in self.observers:
            try:
                obs.on_finish(status, reason)
            except RunStoreError as err:
                failed = failed or err
        if failed is not None:
            raise failed


class StopRequest(threading.Event):
    """A stop the operator (or a fault handler) asks for, with its reason."""

    def __init__(self) -> None:
        super().__init__()
        self.reason = "stopped by operator"

    def request(self, reason: str = "stopped by operator") -> None:
        self.reason = reason
        self.set()
