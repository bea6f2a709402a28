"""A run stopped part-way is committed as aborted with all samples up to the stop."""

import json
from pathlib import Path

import pandas as pd
import pytest

from link.run import NullObserver, RunRequest, SampleBatch, StopRequest, execute_run
from sim.errors import RunAbortedError


class StopAfter(NullObserver):
    def __init__(self, stop: StopRequest, after_s: float) -> None:
        self.stop, self.after_s, self.seen = stop, after_s, 0

    def on_samples(self, batch: SampleBatch) -> None:
        self.seen += len(batch.time_s)
        if batch.time_s[-1] >= self.after_s:
            self.stop.request("operator pressed stop")


def test_stop_keeps_the_data_and_marks_the_run_aborted(tmp_path: Path) -> None:
    stop = StopRequest()
    observer = StopAfter(stop, 5.0)
    with pytest.raises(RunAbortedError, match="operator pressed stop") as err:
        execute_run(RunRequest(config="A1", duration_s=60, runs_dir=tmp_path), observer, stop)
    run = Path(str(err.value.run_dir))
    meta = json.loads((run / "run.json").read_text())
    signals = pd.read_parquet(run / "signals.parquet")
    assert meta["status"] == "aborted" and meta["reason"] == "operator pressed stop"
    assert len(signals) == observer.seen == meta["samples"]
    assert 500 <= len(signals) < 6001
    assert not list(tmp_path.glob(".*partial"))
