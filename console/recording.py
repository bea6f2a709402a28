"""Rerun recordings of runs: the run folder's ``recording.rrd``, live viewers, and exports.

Entities mirror the signal names (DESIGN.md): ``/signals/<name>``, the roundtrip delay at
``/link/rtt_s``, events at ``/events``; all on the ``sim_time`` timeline (a duration).
Samples go out in batches with ``send_columns`` — per-sample logging is a thousand times
slower (API-NOTES). Events and operator markers are sent with an explicit ``sim_time`` too, so
any thread may log them (``rr.set_time`` is per thread).

The run's file gets its samples in large chunks (``FILE_CHUNK_SAMPLES`` per entity and send:
a viewer loads a recording of many small chunks slowly — a real-time run's batches of 10 rows,
sent as they came, made 100,000 of them for a full cycle). During a live run a viewer gets the
same data in a stream of its own (``GrpcSink``), sent every ``LIVE_SEND_S`` so that it follows
the run; ``console.viewer`` serves one on 127.0.0.1 if asked.
``export_run`` rebuilds a recording from a stored run's tables, for runs recorded without one.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from console.overlay import (
    DEVIATION_SIGNALS,
    LEVELS,
    OVERLAY_SIGNALS,
    Baseline,
    DeviationTracker,
    load_baseline,
)
from console.recording_names import APP_ID, TIMELINE
from console.recording_space import MIB, RecordingSpace
from console.viewer import check_viewer_url
from link.run import RunRequest, SampleBatch
from sim.errors import RunStoreError, XilbenchError
from sim.units import EXCHANGE_DT
from store import RECORDING, StoredRun
from store.files import write_atomic

if TYPE_CHECKING:
    import pandas as pd

LIVE_WINDOW_S = 60.0
"""Seconds of data the views show while following a live run."""
FILE_CHUNK_SAMPLES = 6000
"""Samples per entity sent at once into the run's files (60 s of a run's signals)."""
LIVE_SEND_S = 0.25
"""With a viewer: held samples go out to it this often (wall time). An accelerated run makes a
batch every millisecond, and a send per batch made streaming cost four fifths of the run's
speed; each send is some forty ``send_columns`` (~0.5 ms each on the run's thread), and the
web viewer trails the stream by over a second anyway."""
LIVE_MAX_SAMPLES = 200
"""Per entity and send to a live viewer at most this many samples (800 per second of wall
time): a real-time run's 100 Hz go whole; an accelerated run at 1,000× makes 100,000 a second,
more than a screen shows, and decoding them cost the viewer — on the same cores — most of the
run's speed. The run's files always get every sample."""
OVERLAY_EVERY = 10
"""The baseline overlay goes into the run's file at every 10th exchange (10 Hz of simulated
time): the baseline's trace, the running RMSE (computed over every exchange) and the deviation
of the exchange farthest off in each 0.1 s. At every exchange it cost the run a quarter of its
speed (nine more full-rate entities beside some thirty signals); the baseline has every
exchange in its own run, and ``compare`` uses all of them."""
_VIEWS = (
    ("Speed [m/s]", ("vehicle_speed_mps", "vehicle_speed_ref_mps")),
    ("Powers [W]", ("fc_power_w", "battery_power_w", "motor_power_w")),
    ("Torque [N·m]", ("motor_torque_nm", "motor_torque_total_nm", "torque_demand_nm")),
    ("Battery SOC [%]", ("battery_soc_pct",)),
    ("Temperatures [°C]", ("battery_temp_c", "bench_drive_winding_c", "bench_load_winding_c")),
    ("Data age [s]", ("demand_age_s", "feedback_age_s")),
    ("Speed received / used [m/s]", ("feedback_speed_received_mps", "feedback_speed_used_mps")),
    ("Torque received / used [N·m]", ("demand_torque_received_nm", "demand_torque_used_nm")),
)
"""One view per quantity and unit: SOC (%) and temperature (°C) never share an axis."""
_BENCH_VIEWS = (
    ("Bench shaft speed [rpm]", ("bench_shaft_speed_rpm",)),
    (
        "Bench torques [N·m]",
        (
            "bench_drive_torque_nm",
            "bench_drive_torque_cmd_nm",
            "bench_load_torque_nm",
            "bench_load_torque_cmd_nm",
            "bench_road_load_nm",
        ),
    ),
    ("Bench electrics [A, W]", ("bench_phase_current_a", "bench_dc_power_w")),
)
"""B configurations: the MiniHiL bench's measurements and commands."""
TABLE9_ENTITY = "/link/table9_mean_s"
"""The configuration's Table 9 mean roundtrip, a reference line in the roundtrip view."""


def entity_for(signal: str) -> str:
    if signal.startswith(("baseline_", "deviation_")):
        kind, _, rest = signal.partition("_")
        return f"/{kind}/{rest}"
    if signal in ("rtt_s", "demand_age_s", "feedback_age_s"):
        return f"/link/{signal}"
    if signal.startswith("link_"):
        return f"/link/{signal.removeprefix('link_')}"
    if signal.startswith("health_"):
        return f"/health/{signal.removeprefix('health_')}"
    return f"/signals/{signal}"


def reference_rtt_s(config: object) -> float | None:
    """The mean roundtrip the configuration's link model is fitted to (Table 9), in s, or
    ``None`` without a link. ``config`` is a ``TestConfiguration`` or run.json's ``config``."""
    from link.delay import FixedDelay, IndependentDelay, StreamDelay, parse_link_spec

    spec = config.get("link") if isinstance(config, dict) else getattr(config, "link", None)
    if not isinstance(spec, str) or spec == "none":
        return None
    try:
        model = parse_link_spec(spec)
    except XilbenchError:
        return None
    if isinstance(model, FixedDelay):
        return model.forward_s + model.backward_s
    if isinstance(model, StreamDelay | IndependentDelay):
        return model.target_mean_s
    return None  # a replayed link has no paper value


def _is_bench(config: object) -> bool:
    if isinstance(config, dict):
        return config.get("drivetrain") == "bench"
    return getattr(config, "drivetrain", None) == "bench"


def _view_entities(signal: str) -> list[str]:
    out = [f"+ /signals/{signal}"]
    if signal in OVERLAY_SIGNALS:
        out.append(f"+ /baseline/{signal}")
    if signal in DEVIATION_SIGNALS:
        out.append(f"+ /deviation/{signal}/**")
    return out


def style_baseline(rec: rr.RecordingStream) -> None:
    for name in OVERLAY_SIGNALS:
        rec.log(
            f"/baseline/{name}",
            rr.SeriesLines(names=f"baseline {name}", colors=[255, 150, 40], widths=1.0),
            static=True,
        )
    for name in DEVIATION_SIGNALS:
        rec.log(
            f"/deviation/{name}/value",
            rr.SeriesLines(names=f"{name} − baseline", colors=[200, 80, 200], widths=1.0),
            static=True,
        )
        rec.log(
            f"/deviation/{name}/rmse",
            rr.SeriesLines(names=f"running RMSE {name}", colors=[120, 40, 160], widths=2.0),
            static=True,
        )


def style_reference(rec: rr.RecordingStream) -> None:
    rec.log(
        TABLE9_ENTITY,
        rr.SeriesLines(names="Table 9 mean", colors=[150, 150, 150], widths=1.0),
        static=True,
    )


def send_reference(rec: rr.RecordingStream, mean_s: float, t0_s: float, t1_s: float) -> None:
    """The Table 9 mean as a flat grey line from ``t0_s`` to ``t1_s`` (two points). Live, it
    is sent with each chunk of samples, never ahead of them: a point at the run's end would
    pull a following viewer's time cursor to where there is no data yet."""
    send_batch(rec, np.array([t0_s, t1_s]), {"link_table9_mean_s": np.full(2, mean_s)})


def blueprint(
    window_s: float | None = None, bench: bool = False, baseline: bool = False
) -> rrb.Blueprint:
    """Time-series views grouped by quantity; ``window_s`` makes them follow the newest data;
    ``bench`` adds the MiniHiL bench's views (B configurations); ``baseline`` puts each
    signal's baseline trace and its deviation (with running RMSE) into the signal's view."""
    ranges = (
        rrb.VisibleTimeRange(
            TIMELINE,
            start=rrb.TimeRangeBoundary.cursor_relative(seconds=-window_s),
            end=rrb.TimeRangeBoundary.cursor_relative(),
        )
        if window_s
        else None
    )
    views = [
        rrb.TimeSeriesView(
            name=name,
            origin="/",
            contents=[
                e for s in signals for e in (_view_entities(s) if baseline else [f"+ /signals/{s}"])
            ],
            time_ranges=ranges,
        )
        for name, signals in (*_VIEWS, *(_BENCH_VIEWS if bench else ()))
    ]
    views.append(rrb.TimeSeriesView(name="Roundtrip delay [s]", origin="/link", time_ranges=ranges))
    views.append(rrb.TimeSeriesView(name="Loop health", origin="/health", time_ranges=ranges))
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Grid(*views), rrb.TextLogView(name="Events", origin="/events"), row_shares=[4, 1]
        ),
        collapse_panels=True,
    )


def every_nth(n: int, at_most: int | None) -> np.ndarray | slice:
    """Which of ``n`` consecutive samples to send so that at most ``at_most`` go: every k-th,
    the newest always (all of them without a limit)."""
    if at_most is None or n <= at_most:
        return slice(None)
    return np.arange(n - 1, -1, -math.ceil(n / at_most))[::-1]


def worst_of_bins(values: np.ndarray, step: int) -> np.ndarray:
    """For each bin of ``step`` consecutive samples, ending with the newest, the index of the
    one farthest from zero (the first, if all are NaN): a decimated deviation keeps its peaks."""
    n = len(values)
    pad = -n % step
    a = np.abs(np.concatenate([np.full(pad, np.nan), values])).reshape(-1, step)
    j = np.argmax(np.where(np.isnan(a), -1.0, a), axis=1)
    return np.maximum(np.arange(len(a)) * step + j - pad, 0)


class _Held:
    """Batches of one kind (the same columns) held until they are sent as one."""

    def __init__(self) -> None:
        self.batches: list[SampleBatch] = []
        self.samples = 0

    def add(self, batch: SampleBatch) -> None:
        self.batches.append(batch)
        self.samples += len(batch.time_s)

    def take(self) -> tuple[np.ndarray, dict[str, np.ndarray]] | None:
        """What is held as one block (and nothing held any more)."""
        held, self.batches, self.samples = self.batches, [], 0
        if not held:
            return None
        if len(held) == 1:
            return held[0].time_s, held[0].columns
        t = np.concatenate([b.time_s for b in held])
        names = held[0].columns
        return t, {name: np.concatenate([b.columns[name] for b in held]) for name in names}


class _Stream:
    """One destination of a run's recording — its files, or a live viewer — and what is held
    for it, per kind (the signals, each kind of link batch, each derived entity).

    The Table 9 line and the baseline overlay are derived from the signals when these go out,
    in one vectorized pass per chunk, and are held like any other kind: each ``send_columns``
    costs the run's thread about 0.2 ms however few its rows, and the overlay derived and sent
    per batch cost the run a quarter of its speed. Each stream keeps its own
    ``DeviationTracker`` and so its own level events."""

    def __init__(
        self,
        rec: rr.RecordingStream,
        *,
        at_most: int | None,
        overlay_every: int,
        reference: float | None,
        baseline: Baseline | None,
    ) -> None:
        self.rec = rec
        self.at_most = at_most
        self.overlay_every = overlay_every
        self.reference = reference
        self.baseline = baseline
        self.tracker = DeviationTracker(baseline) if baseline is not None else None
        self.levels: dict[str, str] = {}
        self.signals = _Held()
        self.other: dict[tuple[str, ...], _Held] = {}

    def hold(self, batch: SampleBatch) -> _Held:
        """Hold a batch of any kind but the signals (``signals.add``)."""
        held = self.other.get(key := tuple(batch.columns))
        if held is None:
            held = self.other[key] = _Held()
        held.add(batch)
        return held

    def send_full(self, chunk: int) -> None:
        """Send each kind that holds ``chunk`` samples or more."""
        if self.signals.samples >= chunk:
            self.send_signals()
        for held in self.other.values():
            if held.samples >= chunk:
                self.send_held(held)

    def held_values(self) -> int:
        """Samples × columns held, all kinds."""
        return sum(
            h.samples * len(h.batches[0].columns)
            for h in (self.signals, *self.other.values())
            if h.batches
        )

    def send_all(self) -> None:
        self.send_signals()
        for held in self.other.values():
            self.send_held(held)

    def send_held(self, held: _Held) -> None:
        block = held.take()
        if block is not None:
            t, columns = block
            keep = every_nth(len(t), self.at_most)
            send_batch(self.rec, t[keep], {n: v[keep] for n, v in columns.items()})

    def send_signals(self) -> None:
        """Send the held signals, and hold what is derived from them."""
        block = self.signals.take()
        if block is None:
            return
        t, columns = block
        keep = every_nth(len(t), self.at_most)
        send_batch(self.rec, t[keep], {n: v[keep] for n, v in columns.items()})
        if self.reference is not None:  # with the samples, never ahead of them
            ends = np.array([t[0], t[-1]])
            self.hold(SampleBatch(ends, {"link_table9_mean_s": np.full(2, self.reference)}))
        if self.tracker is not None:
            self._hold_overlay(t, columns)

    def _hold_overlay(self, t: np.ndarray, columns: dict[str, np.ndarray]) -> None:
        """Every ``overlay_every``-th exchange (the newest always; fewer for a viewer) the
        baseline and the running RMSE (of every exchange), the deviation of the exchange
        farthest off in each bin; and an event where a signal's level so far changes."""
        assert self.tracker is not None and self.baseline is not None
        step = max(self.overlay_every, math.ceil(len(t) / (self.at_most or len(t))))
        at = np.arange(len(t) - 1, -1, -step)[::-1]
        k = np.rint(t[at] / EXCHANGE_DT).astype(np.int64)
        inside = (k >= 0) & (k < len(self.baseline))
        if inside.any():
            base = {f"baseline_{n}": v[k[inside]] for n, v in self.baseline.columns.items()}
            self.hold(SampleBatch(t[at][inside], base))
        for name, (dev, rmse) in self.tracker.running(t, columns).items():
            worst = worst_of_bins(dev, step)
            self.hold(SampleBatch(t[worst], {f"deviation_{name}/value": dev[worst]}))
            t_r, r = t[at], rmse[at]
            ok = np.isfinite(r)
            if not ok.any():
                continue
            t_r, r = t_r[ok], r[ok]
            self.hold(SampleBatch(t_r, {f"deviation_{name}/rmse": r}))
            code = self.baseline.level_codes(name, r)
            if code is None:
                continue
            before = LEVELS.index(self.levels[name]) if name in self.levels else -1
            changes = np.flatnonzero(code != np.concatenate([[before], code[:-1]]))
            for i in changes.tolist():  # an event where the level so far changes
                level = self.levels[name] = LEVELS[code[i]]
                text = f"level so far {name}: {level.upper()} (RMSE {r[i]:.4g} vs baseline)"
                send_events(self.rec, [float(t_r[i])], [text], ["info"])


class RerunRecorder:
    """A ``RunObserver`` that writes the run's recording (and optionally streams it live).

    With a ``viewer_url`` the views follow the newest ``window_s`` seconds (default
    ``LIVE_WINDOW_S``); an unreachable viewer fails here, before the run starts
    (``LinkError``), not silently later. Samples — signals, and a networked run's roundtrips
    and loop health — are held per kind and written to the files ``FILE_CHUNK_SAMPLES`` at a
    time: one ``send_columns`` per signal costs about the same for 200 samples as for 6,000,
    and a few large chunks load fast. A viewer gets its own stream, every ``LIVE_SEND_S`` of
    wall time (``clock``), at most ``LIVE_MAX_SAMPLES`` per entity and send.
    """

    def __init__(
        self,
        viewer_url: str | None = None,
        extra_rrd: Path | None = None,
        window_s: float | None = None,
        check_viewer: bool = True,
        clock: Callable[[], float] = time.monotonic,
        config: object = None,
        baseline: Baseline | None = None,
        baseline_note: str | None = None,
        verify: bool = False,
    ) -> None:
        if viewer_url and check_viewer:
            check_viewer_url(viewer_url)
        self.viewer_url = viewer_url
        self.extra_rrd = extra_rrd
        self.window_s = window_s if window_s is not None or not viewer_url else LIVE_WINDOW_S
        self.rec: rr.RecordingStream | None = None
        """The run's files (``recording.rrd``, and ``extra_rrd``)."""
        self.live: rr.RecordingStream | None = None
        """The viewer, if any."""
        self.path: Path | None = None
        self._last_time = 0.0
        self._chunk = FILE_CHUNK_SAMPLES
        self._clock = clock
        self._sent_at = -math.inf
        self._file: _Stream | None = None
        self._viewer: _Stream | None = None
        self.config = config
        """The run's ``TestConfiguration``: bench views and the Table 9 reference."""
        self.baseline = baseline
        self._baseline_note = baseline_note
        self.verify = verify
        """Check the recording when it is closed (``console.rrd_check``): a rebuilt one."""
        self.dropped: str | None = None
        """Why the run folder has no recording (one line), or None."""
        self._space: RecordingSpace | None = None
        self._run_id = ""

    def on_start(self, run_id: str, run_dir: Path, duration_s: float) -> None:
        self._run_id = run_id
        self.path = run_dir / RECORDING
        self._space = RecordingSpace(run_dir, duration_s)
        views = blueprint(
            self.window_s, bench=_is_bench(self.config), baseline=self.baseline is not None
        )
        reference = reference_rtt_s(self.config)
        self.dropped = self._space.lacks(0.0, 0)
        if self.dropped is None:  # the run's tables first: no recording without their room
            rec = rr.RecordingStream(APP_ID, recording_id=run_id)
            sinks = [rr.FileSink(str(self.path))]
            if self.extra_rrd is not None:
                sinks.append(rr.FileSink(str(self.extra_rrd)))
            rec.set_sinks(*sinks, default_blueprint=views)
            rec.send_recording_name(run_id)
            self.rec = rec
            self._file = _Stream(
                rec,
                at_most=None,
                overlay_every=OVERLAY_EVERY,
                reference=reference,
                baseline=self.baseline,
            )
        if self.viewer_url:
            live = rr.RecordingStream(APP_ID, recording_id=run_id)
            live.set_sinks(rr.GrpcSink(self.viewer_url), default_blueprint=views)
            live.send_recording_name(run_id)
            self.live = live
            self._viewer = _Stream(
                live,
                at_most=LIVE_MAX_SAMPLES,
                overlay_every=OVERLAY_EVERY,
                reference=reference,
                baseline=self.baseline,
            )
        for stream in (self.rec, self.live):
            if stream is not None and reference is not None:
                style_reference(stream)
            if stream is not None and self.baseline is not None:
                style_baseline(stream)
        self.on_event("info", f"run {run_id} started ({duration_s:g} s)")
        if self._baseline_note:
            self.on_event("info", self._baseline_note)

    def on_samples(self, batch: SampleBatch) -> None:
        if (self._file is None and self._viewer is None) or len(batch.time_s) == 0:
            return
        self._last_time = float(batch.time_s[-1])
        if self._file is not None:
            self._file.signals.add(batch)
            self._saw(batch)
            held = self._file.signals
            if held.samples >= self._chunk and self._room(batch, held.samples):
                self._file.send_full(self._chunk)
        if self._viewer is not None:
            self._viewer.signals.add(batch)
            self._feed_viewer()

    def on_link(self, batch: SampleBatch) -> None:
        """Roundtrips (``/link/rtt_s``, ``/link/late``) and loop health (``/health/...``):
        held like the signals, per kind."""
        if (self._file is None and self._viewer is None) or not len(batch.time_s):
            return
        if self._file is not None:
            held = self._file.hold(batch)
            self._saw(batch)
            if held.samples >= self._chunk and self._room(batch, held.samples):
                self._file.send_held(held)
        if self._viewer is not None:
            self._viewer.hold(batch)
            self._feed_viewer()

    def _saw(self, batch: SampleBatch) -> None:
        """Each kind of batch widens the run's tables (what ``RecordingSpace`` keeps room for)."""
        if self._space is not None:
            self._space.saw(tuple(batch.columns))

    def _room(self, batch: SampleBatch, samples: int) -> bool:
        """Whether the disk has room for ``samples`` more of ``batch``'s kind beside what the
        run's tables still need; if not, the recording stops (``_drop``)."""
        return self._fits(samples * len(batch.columns))

    def _fits(self, values: int) -> bool:
        assert self._space is not None
        why = self._space.lacks(self._last_time, values)
        if why is not None:
            self._drop(f"{why} (stopped at {self._last_time:.0f} s)")
        return why is None

    def _drop(self, why: str) -> None:
        """No recording in the run folder (nor its ``--rrd`` copy): what was written of it is
        removed, for the tables' sake and because a recording cut short is not one."""
        rec, self.rec, self._file = self.rec, None, None
        if rec is not None:
            with contextlib.suppress(RuntimeError):
                rec.disconnect()
        for path in (self.path, self.extra_rrd):
            if path is not None:
                with contextlib.suppress(OSError):
                    Path(path).unlink(missing_ok=True)
        self.dropped = self.dropped or why
        if self.live is not None:
            send_events(self.live, [self._last_time], [why], ["warning"])

    def _feed_viewer(self) -> None:
        assert self._viewer is not None
        now = self._clock()
        if now - self._sent_at >= LIVE_SEND_S:
            self._sent_at = now
            self._viewer.send_all()

    def on_event(self, level: Literal["info", "warning", "error"], text: str) -> None:
        self.mark(level, text, self._last_time)

    def mark(self, level: str, text: str, sim_time_s: float) -> None:
        """An event or operator marker as a text log entry at ``sim_time_s``; any thread."""
        for rec in (self.rec, self.live):
            if rec is not None:
                send_events(rec, [sim_time_s], [text], [level])

    def on_finish(self, status: str, reason: str | None) -> None:
        """Send what is held, close the streams. Raises ``RunStoreError`` (one line) if the
        run's folder is kept but its recording is not whole — stopped for room, or Rerun's
        file writer failed — having removed it; a failed run with no ``reason`` is discarded
        anyway."""
        if self._space is None:
            return  # never started, or finished already
        if self._file is not None and self._fits(self._file.held_values()):
            self._file.send_all()
        if self._viewer is not None:
            self._viewer.send_all()
        self.on_event("info", f"run {status}" + (f": {reason}" if reason else ""))
        if self.live is not None:
            with contextlib.suppress(RuntimeError):  # a viewer gone is not the run's fault
                self.live.flush()
                self.live.disconnect()
        if self.rec is not None:
            try:
                self.rec.flush()
                self.rec.disconnect()
                if self.verify and self.path is not None:
                    from console.rrd_check import verify_rrd

                    verify_rrd(self.path, [self._run_id])
            except (RuntimeError, RunStoreError) as err:
                note = _free_note(self._space)
                self._drop(f"recording.rrd not written: {_first_line(err)}{note}")
        self.rec = self.live = None
        self._file = self._viewer = self._space = None
        if self.dropped is not None and (status != "failed" or reason is not None):
            raise RunStoreError(self.dropped)


def _free_note(space: RecordingSpace) -> str:
    try:
        return f" ({space.free() / MIB:.1f} MiB free)"
    except OSError:
        return ""


def _first_line(err: BaseException) -> str:
    text = str(err)
    return text.splitlines()[0] if text else type(err).__name__


def send_batch(rec: rr.RecordingStream, time_s: np.ndarray, columns: dict[str, np.ndarray]) -> None:
    """Send consecutive samples of several signals, one ``send_columns`` per signal."""
    index = [rr.TimeColumn(TIMELINE, duration=time_s)]
    for name, values in columns.items():
        rec.send_columns(
            entity_for(name),
            indexes=index,
            columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)),
        )


def send_events(
    rec: rr.RecordingStream, times_s: list[float], texts: list[str], levels: list[str]
) -> None:
    rec.send_columns(
        "/events",
        indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(times_s, dtype=np.float64))],
        columns=rr.TextLog.columns(text=texts, level=[lv.upper() for lv in levels]),
    )


def recorder_for(request: RunRequest) -> RerunRecorder:
    """The recorder a run request asks for (its viewer URL and extra ``.rrd`` copy)."""
    from link.configs import load_configurations

    viewer = None if request.viewer in (None, "", "none") else request.viewer
    try:
        config = load_configurations(request.config_file).get(request.config)
    except XilbenchError:
        config = None  # the run's own checks will say what is wrong with the file
    baseline, note = (
        load_baseline(request.runs_dir, config, request.cycle) if config else (None, None)
    )
    return RerunRecorder(
        viewer_url=viewer, extra_rrd=request.rrd, config=config, baseline=baseline,
        baseline_note=note if baseline is not None else None,
    )  # fmt: skip


def _stored_events(run: StoredRun, end_s: float) -> tuple[list[float], list[str], list[str]]:
    """What run.json says happened, as (times, texts, levels) for the text log."""
    meta = run.meta
    events: list[tuple[float, str, str]] = [(0.0, f"run {run.run_id} started", "info")]
    for e in meta.get("events", []) or []:
        if isinstance(e, dict):
            events.append(
                (float(e.get("t", 0.0)), str(e.get("text", "")), str(e.get("level", "info")))
            )
    wltp = meta.get("wltp") or {}
    for v in wltp.get("violations", []) if isinstance(wltp, dict) else []:
        events.append(
            (float(v["start_s"]), f"WLTP trace left the ±2 km/h band ({v['worst_kmh']:+.1f} km/h)",
             "warning")
        )  # fmt: skip
    end = float(meta.get("simulated_s") or end_s)
    status = str(meta.get("status", "?"))
    reason = meta.get("reason")
    events.append((end, f"run {status}" + (f": {reason}" if reason else ""),
                   "info" if status == "complete" else "error"))  # fmt: skip
    events.sort(key=lambda e: e[0])
    return [e[0] for e in events], [e[1] for e in events], [e[2] for e in events]


def export_run(run: StoredRun, path: Path) -> Path:
    """Write a recording of a stored run at ``path`` from its tables; returns ``path``.

    Works whether or not the run was recorded live. The file is written under a temporary
    name, verified (``console.rrd_check``) and only then renamed, so a failed or interrupted
    export never leaves half a recording.
    """
    from console.rrd_check import verify_rrd

    path = Path(path)
    if not run.has("signals"):
        raise RunStoreError(f"run {run.run_id}: signals.parquet is missing, nothing to export")
    signals = run.signals
    if "time_s" not in signals.columns:
        raise RunStoreError(f"run {run.run_id}: signals.parquet has no time_s column")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise RunStoreError(f"{path.parent}: cannot create folder: {err.strerror}") from err

    def write(tmp: Path) -> None:
        rec = rr.RecordingStream(APP_ID, recording_id=run.run_id)
        config = run.meta.get("config")
        rec.save(tmp, default_blueprint=blueprint(bench=_is_bench(config)))
        rec.send_recording_name(f"{run.run_id} ({run.config})")
        _send_stored(rec, run, signals)
        mean = reference_rtt_s(config)
        if mean is not None and len(signals):
            style_reference(rec)
            send_reference(rec, mean, 0.0, float(signals["time_s"].iloc[-1]))

    write_atomic(path, write, verify=lambda tmp: verify_rrd(tmp, [run.run_id]))
    return path


def _send_stored(rec: rr.RecordingStream, run: StoredRun, signals: pd.DataFrame) -> None:
    t = signals["time_s"].to_numpy(np.float64)
    cols = {
        c: signals[c].to_numpy(np.float64) for c in signals.columns if c not in ("time_s", "rtt_s")
    }
    send_batch(rec, t, cols)
    if run.has("link") and "rtt_s" in run.link.columns:
        link = run.link
        tcol = next((c for c in ("sent_s", "send_time_s", "time_s") if c in link.columns), None)
        if tcol is not None:
            rtt = link["rtt_s"].to_numpy(np.float64)
            ok = np.isfinite(rtt)
            if "lost" in link.columns:
                ok &= ~link["lost"].to_numpy(bool)
            send_batch(rec, link[tcol].to_numpy(np.float64)[ok], {"rtt_s": rtt[ok]})
    send_events(rec, *_stored_events(run, float(t[-1]) if len(t) else 0.0))
