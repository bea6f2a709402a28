"""The transparency verdict inside the compared runs' recordings, for reviewers of the .rrd.

A comparison is written as a small recording with the run's own recording id (a text summary
at ``/comparison/summary``, every statistic as a scalar under ``/comparison/<signal>/...``, and
bar charts of level, RMSE, deviation and lag per configuration) and merged into the run's
``recording.rrd`` with the pinned Rerun CLI (``rerun rrd merge``). The merged file replaces the
old one atomically; a failed merge leaves the old recording as it was.
"""

from __future__ import annotations

import os
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from console.recording import APP_ID, TIMELINE
from console.viewer import rerun_binary
from sim.errors import RunStoreError
from store import RECORDING


def _write_comparison(path: Path, run_id: str, end_s: float, report: Any) -> None:
    rec = rr.RecordingStream(APP_ID, recording_id=run_id)
    rec.save(str(path))
    rec.set_time(TIMELINE, duration=end_s)
    rec.log("/comparison/summary", rr.TextDocument(report.summary_text()))
    rec.log("/events", rr.TextLog(report.verdict, level="INFO"))
    for name, value in report.scalars().items():
        if value is not None and np.isfinite(value):
            rec.log(f"/comparison/{name}", rr.Scalars(float(value)))
    for name, per_config in report.bars().items():
        values = np.array([v if v is not None else np.nan for v in per_config.values()], float)
        rec.log(f"/comparison/bars/{name}", rr.BarChart(values), static=True)
        rec.log(
            f"/comparison/bars/{name}/configs", rr.TextDocument(", ".join(per_config)), static=True
        )
    rec.flush()
    rec.disconnect()


def log_comparison(report: Any) -> list[Path]:
    """Merge ``report`` into the recording of every compared (non-baseline) run."""
    written = []
    for info in report.runs:
        if info.role == "baseline":
            continue
        run_dir = Path(info.path)
        target = run_dir / RECORDING
        end_s = (info.samples - 1) * report.dt_s
        with tempfile.TemporaryDirectory(dir=run_dir) as tmp:
            part = Path(tmp) / "comparison.rrd"
            _write_comparison(part, info.run_id, end_s, report)
            if not target.exists():
                os.replace(part, target)
            else:
                merged = Path(tmp) / RECORDING
                proc = subprocess.run(
                    [rerun_binary(), "rrd", "merge", str(target), str(part), "-o", str(merged)],
                    capture_output=True,
                    text=True,
                    check=False,
                )
                if proc.returncode != 0:
                    raise RunStoreError(
                        f"run {info.run_id}: could not add the comparison to {target}: "
                        f"{proc.stderr.strip().splitlines()[-1:] or proc.returncode}"
                    )
                os.replace(merged, target)
        written.append(target)
    return written
