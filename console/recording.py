"""Rerun recordings of runs: the run folder's ``recording.rrd``, and live viewers.

Entities mirror the signal names (DESIGN.md): ``/signals/<name>``, the roundtrip delay at
``/link/rtt_s``, events at ``/events``; all on the ``sim_time`` timeline (a duration).
Samples go out in batches with ``send_columns`` — per-sample logging is a thousand times
slower (API-NOTES).
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from link.run import SampleBatch

TIMELINE = "sim_time"
APP_ID = "xilbench"
_VIEWS = (
    ("Speed", ("vehicle_speed_mps", "vehicle_speed_ref_mps")),
    ("Powers", ("fc_power_w", "battery_power_w", "motor_power_w")),
    ("Torque", ("motor_torque_nm", "torque_demand_nm")),
    ("Battery", ("battery_soc_pct", "battery_temp_c")),
)


def entity_for(signal: str) -> str:
    if signal == "rtt_s":
        return "/link/rtt_s"
    if signal.startswith("health_"):
        return f"/health/{signal.removeprefix('health_')}"
    return f"/signals/{signal}"


def blueprint(window_s: float | None = None) -> rrb.Blueprint:
    """Time-series views grouped by quantity; ``window_s`` makes them follow the newest data."""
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
            contents=[f"+ /signals/{s}" for s in signals],
            time_ranges=ranges,
        )
        for name, signals in _VIEWS
    ]
    views.append(rrb.TimeSeriesView(name="Roundtrip delay", origin="/link", time_ranges=ranges))
    views.append(rrb.TimeSeriesView(name="Loop health", origin="/health", time_ranges=ranges))
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Grid(*views), rrb.TextLogView(name="Events", origin="/events"), row_shares=[4, 1]
        ),
        collapse_panels=True,
    )


class RerunRecorder:
    """A ``RunObserver`` that writes the run's recording (and optionally streams it live)."""

    def __init__(
        self,
        viewer_url: str | None = None,
        extra_rrd: Path | None = None,
        window_s: float | None = None,
    ) -> None:
        self.viewer_url = viewer_url
        self.extra_rrd = extra_rrd
        self.window_s = window_s
        self.rec: rr.RecordingStream | None = None
        self._last_time = 0.0

    def on_start(self, run_id: str, run_dir: Path, duration_s: float) -> None:
        rec = rr.RecordingStream(APP_ID, recording_id=run_id)
        sinks: list[rr.FileSink | rr.GrpcSink] = [rr.FileSink(str(run_dir / "recording.rrd"))]
        if self.extra_rrd is not None:
            sinks.append(rr.FileSink(str(self.extra_rrd)))
        if self.viewer_url:
            sinks.append(rr.GrpcSink(self.viewer_url))
        rec.set_sinks(*sinks, default_blueprint=blueprint(self.window_s))
        rec.send_recording_name(run_id)
        self.rec = rec
        self.on_event("info", f"run {run_id} started ({duration_s:g} s)")

    def on_samples(self, batch: SampleBatch) -> None:
        if self.rec is None or len(batch.time_s) == 0:
            return
        send_batch(self.rec, batch.time_s, batch.columns)
        self._last_time = float(batch.time_s[-1])

    def on_event(self, level: Literal["info", "warning", "error"], text: str) -> None:
        if self.rec is None:
            return
        self.rec.set_time(TIMELINE, duration=self._last_time)
        self.rec.log("/events", rr.TextLog(text, level=level.upper()))

    def on_finish(self, status: str, reason: str | None) -> None:
        if self.rec is None:
            return
        self.on_event("info", f"run {status}" + (f": {reason}" if reason else ""))
        self.rec.flush()
        self.rec.disconnect()
        self.rec = None


def send_batch(rec: rr.RecordingStream, time_s: np.ndarray, columns: dict[str, np.ndarray]) -> None:
    """Send consecutive samples of several signals, one ``send_columns`` per signal."""
    index = [rr.TimeColumn(TIMELINE, duration=time_s)]
    for name, values in columns.items():
        rec.send_columns(
            entity_for(name),
            indexes=index,
            columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)),
        )
