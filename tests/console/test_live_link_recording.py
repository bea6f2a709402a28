"""A networked run's recording.rrd holds the roundtrip of every echoed packet (``/link/rtt_s``)
and, in real time, each node's loop health (``/health/<node>_lateness_s``), logged while the
run went; and the Live model shows them before the run ends."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from console.rerun.recorder import RerunRecorder
from console.tui.live import LiveModel
from link.run import FanOut, RunRequest, SampleBatch, execute_run
from store import RECORDING, load_run
from tests.console.console_helpers import read_scalars

pytestmark = pytest.mark.slow


class _Link:
    """Keeps what on_link brought, to feed a LiveModel as the TUI does."""

    def __init__(self) -> None:
        self.batches: list[SampleBatch] = []

    def on_start(self, *args: object) -> None: ...
    def on_samples(self, batch: SampleBatch) -> None: ...
    def on_event(self, *args: object) -> None: ...
    def on_finish(self, *args: object) -> None: ...

    def on_link(self, batch: SampleBatch) -> None:
        self.batches.append(batch)


def _run(tmp_path: Path, mode: str, duration: float, seen: _Link) -> Path:
    req = RunRequest(
        config="A2",
        duration_s=duration,
        mode=mode,  # type: ignore[arg-type]
        runs_dir=tmp_path / "runs",
        options={"model": "toy"},
    )
    return execute_run(req, FanOut(RerunRecorder(), seen))


def test_accelerated_recording_has_every_roundtrip(tmp_path: Path) -> None:
    seen = _Link()
    run = load_run(_run(tmp_path, "accelerated", 5.0, seen))
    t, rtt = read_scalars(run.path / RECORDING, "/link/rtt_s")
    assert len(rtt) == 501 and np.allclose(rtt, 0.4)
    np.testing.assert_allclose(np.sort(t), run.link["sent_s"].to_numpy(), atol=1e-9)
    model = LiveModel(networked=True)
    model.ingest_link(seen.batches)
    assert model.rtt.received == 501 and model.rtt.mean_s == pytest.approx(0.4)
    series = model.series("rtt_s")
    assert series is not None and len(series[0]) == 501


def test_real_time_recording_has_loop_health_per_node(tmp_path: Path) -> None:
    seen = _Link()
    run = load_run(_run(tmp_path, "realtime", 2.0, seen))
    for node in ("I", "II"):
        _, lateness = read_scalars(run.path / RECORDING, f"/health/{node}_lateness_s")
        stored = run.health[run.health["node"] == node]["lateness_s"].to_numpy()
        np.testing.assert_array_equal(np.sort(lateness), np.sort(stored))
    model = LiveModel(networked=True)
    model.ingest_link(seen.batches)
    assert {"I late", "II late", "I worst ms", "II worst ms"} <= set(model.health)
    assert model.rtt.received >= 195
