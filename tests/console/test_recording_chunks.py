"""A networked real-time run's recording is written in large chunks, whatever the batches.

The recorder gets 10-row batches (the real-time batch size) of signals, roundtrips and loop
health; recording.rrd must hold them in chunks of ``FILE_CHUNK_SAMPLES`` rows per entity, not
one per batch (a full cycle then made 100,000 chunks, which a viewer loads for minutes), and
every value must be there once.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import rerun as rr

from console.rerun.recorder import RerunRecorder
from console.rerun.streams import FILE_CHUNK_SAMPLES
from link.run import SampleBatch
from store import RECORDING
from tests.console.console_helpers import read_scalars

EXCHANGES = 20_001


def test_real_time_batches_become_large_chunks(tmp_path: Path) -> None:
    rec = RerunRecorder()
    rec.on_start("r-1", tmp_path, EXCHANGES / 100)
    rng = np.random.default_rng(1)
    speed = rng.random(EXCHANGES)
    rtt = 0.4 + rng.random(EXCHANGES)
    for start in range(0, EXCHANGES, 10):
        part = slice(start, start + 10)
        t = np.arange(EXCHANGES)[part] * 0.01
        rec.on_samples(SampleBatch(t, {"vehicle_speed_mps": speed[part], "fc_power_w": t}))
        rec.on_link(SampleBatch(t, {"rtt_s": rtt[part], "link_late": 0 * t}))
        for node in ("I", "II"):
            rec.on_link(SampleBatch(t, {f"health_{node}_lateness_s": t}))
        if start == 5000:
            rec.on_event("warning", "half way")
    rec.on_finish("complete", None)
    path = tmp_path / RECORDING
    chunks = Counter(
        str(c.entity_path)
        for c in rr.chunk.RrdReader(str(path)).store().stream().to_chunks()
        if not c.is_static
    )
    most = -(-EXCHANGES // FILE_CHUNK_SAMPLES)  # 4 chunks of 6,000 rows for 20,001
    for entity in (
        "/signals/vehicle_speed_mps",
        "/signals/fc_power_w",
        "/link/rtt_s",
        "/link/late",
        "/health/I_lateness_s",
        "/health/II_lateness_s",
    ):
        assert chunks[entity] == most, (entity, chunks)
    assert chunks["/events"] == 3  # started, the warning, complete
    t, v = read_scalars(path, "/signals/vehicle_speed_mps")
    np.testing.assert_array_equal(v, speed)
    np.testing.assert_allclose(t, np.arange(EXCHANGES) * 0.01, atol=1e-9)
    _, r = read_scalars(path, "/link/rtt_s")
    np.testing.assert_array_equal(r, rtt)
