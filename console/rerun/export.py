"""``export_run``: a recording rebuilt from a stored run's tables (runs recorded without one, and
recovered runs).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import rerun as rr

from console.rerun.names import APP_ID
from sim.errors import RunStoreError
from store import StoredRun
from store.files import write_atomic

if TYPE_CHECKING:
    import pandas as pd

from console.rerun.blueprint import (
    _is_bench,
    blueprint,
    reference_rtt_s,
    send_reference,
    style_reference,
)
from console.rerun.streams import send_batch, send_events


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
    name, verified (``console.rerun.verify``) and only then renamed, so a failed or interrupted
    export never leaves half a recording.
    """
    from console.rerun.verify import verify_rrd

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
