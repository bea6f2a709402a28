"""The console's cost: an accelerated A1 run with the TUI open, streaming to a Rerun viewer and
with the group's baseline overlaid (its traces and the running deviation, in the TUI and the
recording), against the same run headless without either (goal: at most 20 % less real-time
factor), and in real time how far the screen trails the newest sample (goal: at most 0.5 s).
Both measured in this script.

    uv run python benchmarks/bench_tui.py [--duration 300] [--realtime 20] [--repeat 3]
                                          [--profile N]

``--profile N`` first runs the TUI + viewer once with the UI thread under cProfile (enabled from
the run's start to its end) and prints its N costliest functions; every run also reports the
UI thread's CPU seconds while the run went (``time.thread_time``).

The TUI runs in Textual's headless test driver (all widgets update and render; no terminal
output). The real-time source is A1 paced to the wall clock sample by sample (0.1 s chunks):
A1 itself only runs accelerated, the real-time configurations need the link nodes.
"""

from __future__ import annotations

import argparse
import asyncio
import cProfile
import gc
import pstats
import statistics
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from console.baselines import set_baseline
from console.rerun.recorder import RerunRecorder
from console.tui.app import XilbenchApp
from console.viewer import ViewerServer
from link.run import RunObserver, RunRequest, SampleBatch, execute_run
from store import load_run


def headless(duration: float, runs: Path) -> float:
    """Real-time factor of a headless run that writes its recording (as `xilbench run`, which
    also freezes the collector's view of the loaded modules)."""
    gc.freeze()
    try:
        path = execute_run(RunRequest("A1", duration_s=duration, runs_dir=runs), RerunRecorder())
    finally:
        gc.unfreeze()
    return float(load_run(path).meta["realtime_factor"])


class TimedApp(XilbenchApp):
    """Measures the UI thread's CPU time while the run goes; optionally profiles it."""

    def __init__(self, runs: Path, profile: cProfile.Profile | None = None) -> None:
        super().__init__(runs_dir=runs)
        self.profile = profile
        self.ui_cpu_s = 0.0

    def on_run_started(self, message):  # type: ignore[no-untyped-def]
        self.ui_cpu_s -= time.thread_time()
        if self.profile is not None:
            self.profile.enable()
        super().on_run_started(message)

    def on_run_finished(self, message):  # type: ignore[no-untyped-def]
        if self.profile is not None:
            self.profile.disable()
        self.ui_cpu_s += time.thread_time()
        super().on_run_finished(message)


async def with_tui(
    duration: float,
    runs: Path,
    viewer: ViewerServer | None,
    profile: cProfile.Profile | None = None,
) -> tuple[float, float]:
    """The run's real-time factor, and the UI thread's CPU seconds while it went."""
    app = TimedApp(runs, profile)
    async with app.run_test(size=(100, 30)) as pilot:
        app.query_one("#duration").value = f"{duration:g}"  # type: ignore[attr-defined]
        app.query_one("#viewer").value = viewer.grpc_url if viewer else ""  # type: ignore[attr-defined]
        await pilot.press("s")
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert app.model.state == "complete", app.model.reason
        meta = load_run(app.model.run_dir.parent / app.model.run_id).meta  # type: ignore[union-attr]
        return float(meta["realtime_factor"]), app.ui_cpu_s


class Paced:
    """Delivers each batch in 0.1 s chunks at the wall time of its samples (a real-time run)."""

    def __init__(self, inner: RunObserver) -> None:
        self.inner = inner
        self.t0 = 0.0

    def on_start(self, run_id: str, run_dir: Path, duration_s: float) -> None:
        self.t0 = time.monotonic()
        self.inner.on_start(run_id, run_dir, duration_s)

    def on_link(self, batch: SampleBatch) -> None:
        self.inner.on_link(batch)

    def on_samples(self, batch: SampleBatch) -> None:
        for i in range(0, len(batch.time_s), 10):
            part = slice(i, i + 10)
            t_last = float(batch.time_s[part][-1])
            delay = self.t0 + t_last - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self.inner.on_samples(
                SampleBatch(batch.time_s[part], {k: v[part] for k, v in batch.columns.items()})
            )

    def on_event(self, level, text):  # type: ignore[no-untyped-def]
        self.inner.on_event(level, text)

    def on_finish(self, status: str, reason: str | None) -> None:
        self.inner.on_finish(status, reason)


class LagApp(XilbenchApp):
    """Records, at every screen update, how old the newest shown sample is."""

    def __init__(self, runs: Path, pacer: list[Paced]) -> None:
        def run_fn(req: RunRequest, obs: RunObserver | None, stop: threading.Event | None) -> Path:
            assert obs is not None
            pacer.append(Paced(obs))
            return execute_run(req, pacer[-1], stop)

        super().__init__(runs_dir=runs, run_fn=run_fn)
        self.pacer = pacer
        self.sample_age: list[float] = []

    def paced(self, mode: str) -> bool:
        return True  # A1 paced to the wall clock stands for a real-time run

    def _refresh_live(self, extra):  # type: ignore[no-untyped-def]
        super()._refresh_live(extra)
        if self.pacer and self.model.samples and self.model.state == "running":
            self.sample_age.append(time.monotonic() - (self.pacer[-1].t0 + self.model.sim_time_s))


async def realtime_lag(
    duration: float, runs: Path, viewer: ViewerServer
) -> tuple[list[float], list[float]]:
    app = LagApp(runs, [])
    async with app.run_test(size=(100, 30)) as pilot:
        app.query_one("#duration").value = f"{duration:g}"  # type: ignore[attr-defined]
        app.query_one("#viewer").value = viewer.grpc_url  # type: ignore[attr-defined]
        await pilot.press("s")
        await app.workers.wait_for_complete()
        await pilot.pause()
        return app.display_lags, app.sample_age


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=300.0, help="accelerated run, sim s")
    ap.add_argument("--realtime", type=float, default=20.0, help="real-time run, s")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument(
        "--profile", type=int, metavar="N", default=0,
        help="first profile the UI thread during one TUI + viewer run; print its top N functions",
    )  # fmt: skip
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        runs = Path(tmp)
        headless(5.0, runs)  # compile (numba) and warm caches first
        # The group's baseline: the TUI runs overlay it (the headless ones do not).
        base = execute_run(RunRequest("A1", duration_s=args.duration, runs_dir=runs))
        set_baseline(runs, "A1", base.name)
        if args.profile:
            prof = cProfile.Profile()
            with ViewerServer() as viewer:
                rtf, ui = asyncio.run(with_tui(args.duration, runs, viewer, prof))
            print(f"profiled TUI + viewer run: RTF {rtf:.0f}x, UI thread {ui:.3f} CPU s")
            pstats.Stats(prof).sort_stats("tottime").print_stats(args.profile)
        rtf_h, rtf_u, rtf_t, ui_u, ui_t = [], [], [], [], []
        for _ in range(args.repeat):  # interleaved, so drift in machine load hits all
            rtf_h.append(headless(args.duration, runs))
            rtf, ui = asyncio.run(with_tui(args.duration, runs, None))
            rtf_u.append(rtf)
            ui_u.append(ui)
            # A fresh viewer each time, as after opening the console: a viewer that holds
            # earlier runs costs more CPU to feed (it is a process on the same 2 cores).
            with ViewerServer() as viewer:
                rtf, ui = asyncio.run(with_tui(args.duration, runs, viewer))
            rtf_t.append(rtf)
            ui_t.append(ui)
        h, u, t = (statistics.median(x) for x in (rtf_h, rtf_u, rtf_t))
        print(f"accelerated A1, {args.duration:g} s of cycle, median of {args.repeat}:")
        print(f"  headless (recording.rrd)             RTF {h:7.1f}x  {[round(x) for x in rtf_h]}")
        print(f"  TUI + overlay, recording.rrd only    RTF {u:7.1f}x  {[round(x) for x in rtf_u]}")
        print(f"  TUI + viewer + baseline overlay      RTF {t:7.1f}x  {[round(x) for x in rtf_t]}")
        print(f"  loss of real-time factor, TUI+overl. {100 * (1 - u / h):5.1f} %")
        print(f"  loss, TUI + viewer + overlay         {100 * (1 - t / h):5.1f} %   (goal <= 20 %)")
        # Each repeat runs the three back to back: the ratio within a repeat is less exposed
        # to the load of other processes than the ratio of the medians.
        pair = statistics.median(1 - b / a for a, b in zip(rtf_h, rtf_t, strict=True))
        print(f"  same, median of per-repeat losses    {100 * pair:5.1f} %")
        print(
            f"  UI thread CPU while the run went     median {statistics.median(ui_u):.3f} s "
            f"(file only), {statistics.median(ui_t):.3f} s (with viewer)"
        )
        with ViewerServer() as viewer:
            lags, ages = asyncio.run(realtime_lag(args.realtime, runs, viewer))
        lag, age = np.array(lags), np.array(ages)
        print(f"real time, {args.realtime:g} s, {len(lag)} screen updates:")
        print(
            f"  sample reaches observer -> on screen  median {np.median(lag):.3f} s, "
            f"p99 {np.percentile(lag, 99):.3f} s, max {lag.max():.3f} s"
        )
        print(
            f"  newest sample's age when shown        median {np.median(age):.3f} s, "
            f"p99 {np.percentile(age, 99):.3f} s, max {age.max():.3f} s   (goal <= 0.5 s)"
        )


if __name__ == "__main__":
    main()
