"""What a live Rerun viewer is sent per second of a real-time run: bytes, ``send_columns``
calls (entity chunks) and rows, with the console's current viewer stream against the one it
had before (every signal at 100 Hz, a send every 0.25 s), measured in the same run.

    uv run python benchmarks/bench_viewer_stream.py [--duration 30]

The data are a real accelerated A1 run's batches, replayed to the recorder as a real-time run
delivers them (a batch per 0.1 s, the recorder's clock at the batch's simulated time: no
waiting). The viewer is ``rerun --save`` on 127.0.0.1: it keeps all it receives in a file,
whose size is the bytes a viewer would have had to decode.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import tempfile
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np

import console.rerun.recorder as recorder_mod
from console.rerun.recorder import RerunRecorder
from console.viewer import free_port, rerun_binary
from link.run import RunRequest, SampleBatch, execute_run


class Capture:
    def __init__(self) -> None:
        self.batches: list[SampleBatch] = []

    def on_start(self, *_: Any) -> None: ...
    def on_event(self, *_: Any) -> None: ...
    def on_link(self, *_: Any) -> None: ...
    def on_finish(self, *_: Any) -> None: ...

    def on_samples(self, batch: SampleBatch) -> None:
        self.batches.append(batch)


def paced(batches: list[SampleBatch], every_s: float = 0.1) -> list[SampleBatch]:
    """The run's samples cut into the batches a real-time run hands on (0.1 s each)."""
    t = np.concatenate([b.time_s for b in batches])
    cols = {n: np.concatenate([b.columns[n] for b in batches]) for n in batches[0].columns}
    n = max(1, round(every_s / 0.01))
    return [
        SampleBatch(t[i : i + n], {k: v[i : i + n] for k, v in cols.items()})
        for i in range(0, len(t), n)
    ]


def stream(batches: list[SampleBatch], before: bool, workdir: Path) -> dict[str, float]:
    port, out = free_port(), workdir / f"viewer-{'before' if before else 'now'}.rrd"
    proc = subprocess.Popen(
        [str(rerun_binary()), "--save", str(out), "--bind", "127.0.0.1", "--port", str(port)],
        env=os.environ | {"RERUN_ANALYTICS": "0"},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        for _ in range(200):
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                break
            except OSError:
                time.sleep(0.1)
        now = [0.0]
        with ExitStack() as patches:
            if before:  # the viewer stream as it was: every signal, every exchange, 4 Hz sends
                patches.enter_context(mock.patch.object(recorder_mod, "LIVE_SEND_S", 0.25))
                patches.enter_context(mock.patch.object(recorder_mod, "LIVE_MIN_STEP", 1))
                patches.enter_context(
                    mock.patch.object(recorder_mod, "drawn_signals", lambda *_: None)
                )
            rec = RerunRecorder(
                viewer_url=f"rerun+http://127.0.0.1:{port}/proxy", clock=lambda: now[0]
            )
            run_dir = workdir / ("before" if before else "now")
            run_dir.mkdir()
            rec.on_start("20261213-080000-A1-bench", run_dir, float(batches[-1].time_s[-1]))
            assert rec.live is not None
            calls = {"n": 0, "rows": 0}
            send = rec.live.send_columns

            def counted(entity: str, indexes: Any, columns: Any, **kw: Any) -> None:
                calls["n"] += 1
                calls["rows"] += len(indexes[0].as_arrow_array())
                send(entity, indexes=indexes, columns=columns, **kw)

            rec.live.send_columns = counted  # type: ignore[method-assign]
            for b in batches:
                now[0] = float(b.time_s[-1])  # a real-time run: wall time = simulated time
                rec.on_samples(b)
            rec.on_finish("complete", None)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)
    seconds = float(batches[-1].time_s[-1])
    return {
        "bytes/s": out.stat().st_size / seconds,
        "chunks/s": calls["n"] / seconds,
        "rows/s": calls["rows"] / seconds,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=30.0)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        capture = Capture()
        request = RunRequest(config="A1", duration_s=args.duration, runs_dir=work / "runs")
        execute_run(request, capture)  # type: ignore[arg-type]
        batches = paced(capture.batches)
        old = stream(batches, before=True, workdir=work)
        new = stream(batches, before=False, workdir=work)
    print(f"viewer stream of a real-time A1, {args.duration:g} s (per second of the run):")
    for key in old:
        print(
            f"  {key:9s} before {old[key]:12,.0f}  now {new[key]:12,.0f}  "
            f"ratio {new[key] / old[key]:.2f}"
        )


if __name__ == "__main__":
    main()
