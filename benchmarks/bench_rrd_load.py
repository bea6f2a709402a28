"""recording.rrd of a full-cycle networked real-time run: chunks, size and load time
(goal: loads in ≤ 5 s).

A real-time run hands the recorder its rows as they come: the merged signals, each echoed
roundtrip and each node's loop health in batches of 10 rows (0.1 s). This feeds
``console.rerun.recorder.RerunRecorder`` exactly that for a whole WLTC class 3b (180,001
exchanges, the signals of the paper's modules) without waiting 30 minutes, and loads the file
into a chunk store as a viewer does (``rr.chunk.RrdReader(...).store().stream().collect()``,
the Rust store the viewer fills) with one signal's query as a view makes it. The web viewer
is slower per chunk than this (a 60 s real-time A2 of 12,656 chunks took over a minute
there): the chunk count is the figure to watch.

Baselines in the same run: the same batches sent one ``send_columns`` per batch and entity,
as they came (what a recorder with a viewer wrote into the file in real time); with
``--against REV``, that revision's ``console/rerun/recorder.py`` fed the same way.

    uv run python benchmarks/bench_rrd_load.py [--exchanges 180001] [--against REV]
"""

from __future__ import annotations

import argparse
import subprocess
import tempfile
import time
import types
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import rerun as rr

from console.rerun.names import APP_ID
from console.rerun.recorder import RerunRecorder
from console.rerun.streams import send_batch
from link.run import SampleBatch
from link.runs.direct import SIGNALS
from sim.units import EXCHANGE_DT

ROWS = 10
"""Rows per batch in real time (``RunPlan.rows_per_batch``)."""


def batches(n: int) -> list[tuple[str, SampleBatch]]:
    rng = np.random.default_rng(0)
    names = [s for s in SIGNALS if s != "time_s"] + ["demand_age_s", "feedback_age_s"]
    out: list[tuple[str, SampleBatch]] = []
    for start in range(0, n, ROWS):
        t = np.arange(start, min(start + ROWS, n)) * EXCHANGE_DT
        k = len(t)
        out.append(("samples", SampleBatch(t, {s: rng.random(k) for s in names})))
        out.append(("link", SampleBatch(t, {"rtt_s": 0.4 + rng.random(k), "link_late": 0 * t})))
        for node in ("I", "II"):
            cols = {f"health_{node}_lateness_s": rng.random(k), f"health_{node}_compute_s": t}
            out.append(("link", SampleBatch(t, cols)))
    return out


ROOT = Path(__file__).resolve().parent.parent


def recorder_at(rev: str) -> type:
    """``RerunRecorder`` as revision ``rev`` defines it (``console/rerun/recorder.py``, or
    ``console/recording.py`` in revisions before the recording was split by job)."""
    for path in ("console/rerun/recorder.py", "console/recording.py"):
        shown = subprocess.run(
            ["git", "show", f"{rev}:{path}"], check=False, cwd=ROOT, capture_output=True
        )
        if shown.returncode == 0:
            break
    else:
        raise SystemExit(f"{rev}: has no RerunRecorder")
    module = types.ModuleType(f"recording_{rev}")
    exec(compile(shown.stdout.decode(), f"{rev}:{path}", "exec"), module.__dict__)
    return module.RerunRecorder  # type: ignore[no-any-return]


def with_recorder(
    path: Path, feed: list[tuple[str, SampleBatch]], cls: type = RerunRecorder
) -> None:
    rec = cls()
    rec.on_start("bench", path.parent, 1800.0)
    for kind, batch in feed:
        (rec.on_samples if kind == "samples" else rec.on_link)(batch)
    rec.on_finish("complete", None)


def per_batch(path: Path, feed: list[tuple[str, SampleBatch]]) -> None:
    rec = rr.RecordingStream(APP_ID, recording_id="bench")
    rec.save(path)
    for _, batch in feed:
        send_batch(rec, batch.time_s, batch.columns)
    rec.flush()
    rec.disconnect()


def measure(name: str, write: Callable[[Path, list], None], feed: list, tmp: Path) -> float:
    folder = tmp / name
    folder.mkdir()
    path = folder / "recording.rrd"
    t0 = time.perf_counter()
    write(path, feed)
    t_write = time.perf_counter() - t0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chunks = sum(1 for _ in rr.chunk.RrdReader(str(path)).store().stream().to_chunks())
        t0 = time.perf_counter()
        store = rr.chunk.RrdReader(str(path)).store().stream().collect()
        # What a time-series view asks of the store: every scalar of one signal, in order.
        store.reader(index="sim_time", contents="/signals/vehicle_speed_mps").to_arrow_table()
        t_load = time.perf_counter() - t0
    print(
        f"  {name:<28} {chunks:8d} chunks in the file  {path.stat().st_size / 1e6:7.1f} MB  "
        f"write {t_write:6.2f} s  load {t_load:6.2f} s"
    )
    return t_load


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--exchanges", type=int, default=180_001)
    ap.add_argument("--against", metavar="REV", help="also that revision's recorder")
    args = ap.parse_args()
    feed = batches(args.exchanges)
    print(f"real-time networked run, {args.exchanges} exchanges, batches of {ROWS} rows")
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        base = measure("per batch", per_batch, feed, tmp)
        if args.against:
            old = recorder_at(args.against)
            measure(
                f"RerunRecorder ({args.against})",
                lambda path, feed: with_recorder(path, feed, old),
                feed,
                tmp,
            )
        here = measure("RerunRecorder (this tree)", with_recorder, feed, tmp)
    print(f"  ratio load per batch / this tree : {base / here:6.1f}")
    print(f"  ratio load this tree / goal 5 s: {here / 5.0:6.2f}")


if __name__ == "__main__":
    main()
