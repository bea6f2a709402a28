"""``TuiObserver``: the run's ``RunObserver`` that hands data to the UI thread, throttled.

The run thread calls ``on_samples`` at whatever rate it produces batches (thousands per second
when accelerated). The observer only appends to a locked buffer and posts a ``RunUpdated``
at most every ``interval_s`` seconds; the UI drains the buffer when it handles the message.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from textual.message import Message

from console.tui.messages import RunStarted, RunUpdated

if TYPE_CHECKING:
    from link.run import SampleBatch

Level = Literal["info", "warning", "error"]


@dataclass
class Drained:
    """What arrived since the last drain."""

    batches: list[SampleBatch] = field(default_factory=list)
    link: list[SampleBatch] = field(default_factory=list)
    """Roundtrips and loop health (``RunObserver.on_link``)."""
    events: list[tuple[Level, str, float]] = field(default_factory=list)
    """(level, text, sim time in s of the newest sample when the event arrived)."""
    newest_arrival: float | None = None
    """Clock time at which the newest drained batch reached the observer (s)."""


class TuiObserver:
    """Buffers a run's batches and events for the UI thread; thread-safe."""

    def __init__(
        self,
        post: Callable[[Message], object],
        interval_s: float = 0.2,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._post = post
        self._interval = interval_s
        self._clock = clock
        self._lock = threading.Lock()
        self._pending = Drained()
        self._last_post = -float("inf")
        self._sim_time = 0.0
        self.status: str | None = None
        self.reason: str | None = None

    def on_start(self, run_id: str, run_dir: Path, duration_s: float) -> None:
        self._post(RunStarted(run_id, run_dir, duration_s))

    def on_link(self, batch: SampleBatch) -> None:
        with self._lock:
            self._pending.link.append(batch)

    def on_samples(self, batch: SampleBatch) -> None:
        now = self._clock()
        with self._lock:
            self._pending.batches.append(batch)
            self._pending.newest_arrival = now
            if len(batch.time_s):
                self._sim_time = float(batch.time_s[-1])
            due = now - self._last_post >= self._interval
            if due:
                self._last_post = now
        if due:
            self._post(RunUpdated())

    def on_event(self, level: Level, text: str) -> None:
        # Events are rare; post at once so a fault shows without waiting for the next batch.
        with self._lock:
            self._pending.events.append((level, text, self._sim_time))
        self._post(RunUpdated())

    def on_finish(self, status: str, reason: str | None) -> None:
        self.status, self.reason = status, reason
        self._post(RunUpdated())

    def drain(self) -> Drained:
        with self._lock:
            out, self._pending = self._pending, Drained()
        return out
