"""Helpers for the link tests: an observer that keeps events, a configurations file."""

from __future__ import annotations

import re
import threading
from pathlib import Path
from typing import Any

from link.run import SampleBatch

EXTRA_CONFIGS = """
[N0]
location = "same"
delay = "0"
environment = "two nodes, no delay"
coupling = "network"
link = "none"
drivetrain = "model"
criterion = "A1"

[R1]
location = "same"
delay = "replayed"
environment = "replay of an earlier run"
coupling = "network"
link = "replay:{replay}"
drivetrain = "model"
criterion = "A1"
"""


def configs_file(tmp: Path, replay: Path | str = "none") -> Path:
    path = tmp / "configs.toml"
    path.write_text(EXTRA_CONFIGS.format(replay=replay))
    return path


class Recorder:
    """A RunObserver that keeps everything and can signal the first samples."""

    def __init__(self) -> None:
        self.events: list[tuple[str, str]] = []
        self.rows = 0
        self.link: list[SampleBatch] = []
        """What ``on_link`` brought: roundtrips and loop health as they arrived."""
        self.run_id: str | None = None
        self.started = threading.Event()
        self.samples = threading.Event()
        self.finished: tuple[str, Any] | None = None

    def on_start(self, run_id: str, run_dir: Path, duration_s: float) -> None:
        self.run_id = run_id

    def on_link(self, batch: SampleBatch) -> None:
        self.link.append(batch)

    def on_samples(self, batch: SampleBatch) -> None:
        self.rows += len(batch.time_s)
        if self.rows >= 100:
            self.samples.set()

    def on_event(self, level: str, text: str) -> None:
        self.events.append((level, text))
        if "started (" in text:
            self.started.set()

    def on_finish(self, status: str, reason: str | None) -> None:
        self.finished = (status, reason)

    def pid(self, role: str) -> int:
        for _, text in self.events:
            m = re.match(rf"started node {role} \(pid (\d+)\)", text)
            if m:
                return int(m.group(1))
        raise AssertionError(f"no pid for node {role} in {self.events}")

    def endpoints(self) -> list[str]:
        return [m.group(1) for _, t in self.events if (m := re.search(r" on (tcp/\S+)", t))]
