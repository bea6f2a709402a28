"""The on-the-spot comparison as the TUI shows it: one call into the analysis library, plus the
raw samples for terminal box plots and a Markdown report to export.

``compare(run, baseline)`` is the only place the console calls the transparency analysis
(``analysis.transparency.compare_runs``). Until that library is in the build, it raises
``AnalysisUnavailableError`` and the Compare screen says so.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from analysis.runstore import StoredRun, load_run
from sim.errors import AnalysisError

BOX_SIGNALS = ("vehicle_speed_mps", "fc_power_w", "battery_power_w", "motor_torque_nm")
"""The four signals the paper analyses (Figures 14–17)."""


class AnalysisUnavailableError(AnalysisError):
    """The transparency analysis is not part of this build yet."""


@dataclass(frozen=True)
class ComparisonView:
    title: str
    verdict: str
    """One line a reader can act on (the transparency levels per signal)."""
    tables: list[tuple[str, pd.DataFrame]] = field(default_factory=list)
    boxes: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    """signal -> run label -> samples, for the box plots."""
    report_md: str = ""


def box_data(runs: list[tuple[str, StoredRun]]) -> dict[str, dict[str, np.ndarray]]:
    """Per paper signal, each run's samples (only signals every run has)."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for name in BOX_SIGNALS:
        if all(run.has("signals") and name in run.signals.columns for _, run in runs):
            out[name] = {label: run.signals[name].to_numpy(float) for label, run in runs}
    return out


def compare(run_ref: str | Path, baseline_ref: str | Path, runs_dir: Path) -> ComparisonView:
    """Compare one run against a baseline; ``AnalysisError`` if it cannot be done."""
    try:
        from analysis import transparency  # type: ignore[attr-defined,unused-ignore]
    except ImportError as err:
        raise AnalysisUnavailableError("analysis not available in this build") from err
    run = load_run(run_ref, runs_dir)
    baseline = load_run(baseline_ref, runs_dir)
    result = transparency.compare_runs([baseline, run], baseline=baseline)
    return _view(result, run, baseline)


def _view(result: Any, run: StoredRun, baseline: StoredRun) -> ComparisonView:
    tables = [(str(k), v) for k, v in dict(getattr(result, "tables", {})).items()]
    return ComparisonView(
        title=f"{run.run_id} ({run.config}) vs baseline {baseline.run_id} ({baseline.config})",
        verdict=str(getattr(result, "verdict", "")),
        tables=tables,
        boxes=box_data([(f"{baseline.config} base", baseline), (run.config, run)]),
        report_md=str(result.to_markdown()) if hasattr(result, "to_markdown") else "",
    )
