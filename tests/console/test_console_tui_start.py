"""`s` answers at once, and a starting run shows each start-up stage with its elapsed time."""

from __future__ import annotations

import asyncio
import threading
from pathlib import Path
from typing import Any

import pytest
from textual.widgets import Input, TabbedContent

from console.tui.app import XilbenchApp
from console.tui.live import LiveModel
from link.record.observer import KERNELS_WARM, SampleBatch
from link.run import RunRequest, execute_run
from sim.errors import ConfigError


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_start_up_stages_come_from_the_run_events_with_elapsed_time() -> None:
    clock = FakeClock()
    m = LiveModel(clock=clock)
    m.begin("A2", "realtime", networked=True)
    assert m.phase == "starting 0 s — nodes starting, compiling models"
    steps = [
        (1.2, "started node I (pid 41)", "starting 1 s — nodes starting, compiling their models"),
        (4.0, "node I online", "starting 4 s — nodes up, handshake"),
        (4.2, "node I ready: models compiled, kernels warm", "starting 4 s — models compiled, "),
        (4.4, "node II ready: models compiled, kernels warm", "starting 4 s — models compiled, "),
        (5.4, "run r1 started (realtime)", "starting 5 s — started, first exchange"),
    ]
    for t, event, phase in steps:
        clock.now = 100.0 + t
        m.ingest([], [("info", event, 0.0)])
        assert m.phase.startswith(phase), m.phase
        if "ready" in event:
            assert m.phase.endswith(
                "kernels warm, node I ready" if event.startswith("node I ") else "and II ready"
            )


@pytest.mark.parametrize("size", [(80, 24), (120, 36)])
async def test_s_shows_starting_before_the_slow_part_and_the_clock_runs(
    tmp_path: Path, size: tuple[int, int]
) -> None:
    release = threading.Event()
    prepared: list[str] = []

    def recorder(request: Any) -> None:
        prepared.append(request.config)  # the slow part (rerun's modules, a viewer)

    def held_run(request: Any, observer: Any, stop: Any) -> Path:
        release.wait(10)  # as a first run compiles its models
        raise ConfigError("stopped here by the test")

    app = XilbenchApp(runs_dir=tmp_path, run_fn=held_run, recorder_factory=recorder)
    async with app.run_test(size=size) as pilot:
        app.query_one("#duration", Input).value = "1"
        await pilot.pause()
        app.action_start()
        # at once, before anything slow: the Live tab, "starting", the preparation pending
        assert app.query_one(TabbedContent).active == "live" and prepared == []
        assert app.model.state == "starting"
        await pilot.pause()
        await pilot.pause()
        assert prepared == ["A1"]
        first = str(app.query_one("#run-times").render())
        await asyncio.sleep(1.2)
        await pilot.pause()
        assert str(app.query_one("#run-times").render()) != first  # the wall clock goes on
        assert str(app.query_one("#run-note").render()).startswith("starting ")
        release.set()
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert app.model.state == "failed"


class Sequence:
    """A run observer that keeps the order of its events and first samples."""

    def __init__(self) -> None:
        self.seen: list[tuple[str, str]] = []

    def on_start(self, run_id: str, run_dir: Path, duration_s: float) -> None:
        pass

    def on_samples(self, batch: SampleBatch) -> None:
        if not any(kind == "samples" for kind, _ in self.seen):
            self.seen.append(("samples", ""))

    def on_link(self, batch: SampleBatch) -> None:
        pass

    def on_event(self, level: str, text: str) -> None:
        self.seen.append(("event", text))

    def on_finish(self, status: str, reason: str | None) -> None:
        pass


@pytest.mark.parametrize(
    ("config", "transport"), [("A1", "in-process"), ("A2", "in-process"), ("A2", "nodes")]
)
def test_each_path_says_when_the_kernels_are_warm_before_its_first_samples(
    tmp_path: Path, config: str, transport: str
) -> None:
    options = {"transport": transport} if config != "A1" else {}
    obs = Sequence()
    execute_run(RunRequest(config=config, duration_s=1.0, runs_dir=tmp_path, options=options), obs)
    first = obs.seen.index(("samples", ""))
    before = [text for kind, text in obs.seen[:first]]
    warm = [t for t in before if KERNELS_WARM in t]
    assert len(warm) == (2 if transport == "nodes" else 1), obs.seen
    assert not [t for _, t in obs.seen[first:] if KERNELS_WARM in t]  # once, before the data
    # What the Live tab's note says on those events (the last one before the data).
    m = LiveModel(clock=FakeClock())
    m.begin(config, "accelerated", networked=config != "A1")
    for text in before:
        m.ingest([], [("info", text, 0.0)])
        if KERNELS_WARM in text:
            assert KERNELS_WARM in m.phase, m.phase
