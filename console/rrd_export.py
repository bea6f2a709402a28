"""Rebuild a Rerun recording from a stored run's tables (``xilbench runs export RUN --rrd``).

Works for every committed run, also one whose live recording was disabled: the signals come
from ``signals.parquet`` (``/signals/<name>``), the roundtrip delay from ``link.parquet``
(``/link/rtt_s``), events from ``run.json`` (``/events`` text log), all on the ``sim_time``
timeline (duration). The file is written beside its target and renamed, never half.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from analysis.runstore import StoredRun
from sim.errors import RunStoreError

TIMELINE = "sim_time"
LINK_TIME_COLUMNS = ("time_s", "send_time_s", "t_send_s", "sent_s", "send_s")


def review_blueprint(signals: list[str]) -> rrb.Blueprint:
    """Time-series views grouped as an engineer reads them: speed, powers, torque, delay."""
    groups = {
        "Speed": [s for s in signals if s.startswith("vehicle_speed")],
        "Powers": [s for s in signals if s.endswith("_power_w")],
        "Battery SOC": [s for s in signals if "soc" in s],
        "Motor torque": [s for s in signals if "torque" in s],
    }
    views: list[rrb.TimeSeriesView | rrb.TextLogView] = [
        rrb.TimeSeriesView(name=name, origin="/", contents=[f"+ /signals/{s}" for s in names])
        for name, names in groups.items()
        if names
    ]
    views.append(rrb.TimeSeriesView(name="Roundtrip delay", origin="/link"))
    views.append(rrb.TextLogView(name="Events", origin="/events"))
    return rrb.Blueprint(rrb.Grid(*views), collapse_panels=True)


def export_run(run: StoredRun, path: Path) -> Path:
    """Write ``run`` as a recording at ``path``; returns ``path``."""
    path = Path(path)
    if not run.has("signals"):
        raise RunStoreError(f"run {run.run_id}: signals.parquet is missing, nothing to export")
    signals = run.signals
    if "time_s" not in signals.columns:
        raise RunStoreError(f"run {run.run_id}: signals.parquet has no time_s column")
    names = [c for c in signals.columns if c != "time_s"]
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise RunStoreError(f"{path.parent}: cannot create folder: {err.strerror}") from err
    tmp = path.with_name(f".{path.name}.tmp")
    rec = rr.RecordingStream("xilbench", recording_id=run.run_id, send_properties=False)
    rec.save(tmp, default_blueprint=review_blueprint(names))
    rec.send_recording_name(f"{run.run_id} ({run.config}, exported)")
    t = signals["time_s"].to_numpy(float)
    for name in names:
        values = signals[name].to_numpy(float)
        rec.send_columns(
            f"/signals/{name}",
            indexes=[rr.TimeColumn(TIMELINE, duration=t)],
            columns=rr.Scalars.columns(scalars=values),
        )
    if run.has("link"):
        link = run.link
        tcol = next((c for c in LINK_TIME_COLUMNS if c in link.columns), None)
        if tcol is not None and "rtt_s" in link.columns:
            rtt = link["rtt_s"].to_numpy(float)
            ok = np.isfinite(rtt)
            rec.send_columns(
                "/link/rtt_s",
                indexes=[rr.TimeColumn(TIMELINE, duration=link[tcol].to_numpy(float)[ok])],
                columns=rr.Scalars.columns(scalars=rtt[ok]),
            )
    events = [e for e in run.meta.get("events", []) if isinstance(e, dict)]
    if events:
        rec.send_columns(
            "/events",
            indexes=[rr.TimeColumn(TIMELINE, duration=[float(e.get("t", 0.0)) for e in events])],
            columns=rr.TextLog.columns(
                text=[str(e.get("text", "")) for e in events],
                level=[str(e.get("level", "info")).upper() for e in events],
            ),
        )
    rec.flush()
    rec.disconnect()
    try:
        os.replace(tmp, path)
    except OSError as err:
        raise RunStoreError(f"{path}: cannot write recording: {err.strerror}") from err
    return path
