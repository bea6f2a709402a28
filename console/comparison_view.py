"""The on-the-spot comparison as the TUI shows it: one call into the analysis library, plus the
raw samples for terminal box plots and a Markdown report to export.

``compare(run, baseline)`` is the only place the console calls the transparency analysis
(``analysis.transparency.compare_runs``); the analysis is imported when a comparison is asked
for, so the console starts without loading scipy.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from store import StoredRun, load_run

BOX_SIGNALS = ("vehicle_speed_mps", "fc_power_w", "battery_power_w", "motor_torque_nm")
"""The four signals the paper analyses (Figures 14–17)."""


@dataclass(frozen=True)
class ComparisonView:
    title: str
    verdict: str
    """One line a reader can act on (the transparency levels per signal)."""
    tables: list[tuple[str, pd.DataFrame]] = field(default_factory=list)
    boxes: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    """signal -> run label -> samples, for the box plots."""
    report_md: str = ""
    rule: str = ""
    """The decision rule the levels follow, as the report prints it."""
    saved: Path | None = None
    """The comparison's own folder (``runs/comparisons/...``: .rrd, .json, .md)."""


def box_data(runs: list[tuple[str, StoredRun]]) -> dict[str, dict[str, np.ndarray]]:
    """Per paper signal, each run's samples (only signals every run has)."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for name in BOX_SIGNALS:
        if all(run.has("signals") and name in run.signals.columns for _, run in runs):
            out[name] = {label: run.signals[name].to_numpy(float) for label, run in runs}
    return out


def compare(run_ref: str | Path, baseline_ref: str | Path, runs_dir: Path) -> ComparisonView:
    """Compare one run against a baseline; ``AnalysisError`` if it cannot be done."""
    from analysis.report import render
    from analysis.tolerances import load_tolerances, project_tolerances
    from analysis.transparency import compare_runs

    run = load_run(run_ref, runs_dir)
    baseline = load_run(baseline_ref, runs_dir)
    # The console has no --truncate to give: runs of different lengths are compared over
    # their common first span, and the verdict says so before anything else.
    span = length_note(run, baseline)
    # The project's tolerances (<runs_dir>/tolerances.toml) apply here as on the command line.
    report = compare_runs(
        [run],
        baseline,
        tolerances=load_tolerances(project_tolerances(runs_dir)),
        truncate=bool(span),
    )
    from console.comparison_artefact import save_comparison

    saved = save_comparison(report, runs_dir)  # its own folder: run folders stay as they were
    return ComparisonView(
        title=f"{run.run_id} ({run.config}) vs baseline {baseline.run_id} ({baseline.config})",
        verdict=span + verdict_text(report, run.config),
        tables=result_tables(report),
        boxes=box_data([(f"{baseline.config} base", baseline), (run.config, run)]),
        report_md=render(report, "md"),
        rule=report.decision_rule,
        saved=saved,
    )


def _length_s(run: StoredRun) -> tuple[int, float]:
    """Samples of the run's signals and the time they span (0 s without signals)."""
    if not run.has("signals"):
        return 0, 0.0
    t = run.table("signals", ["time_s"])["time_s"].to_numpy(float)
    return len(t), float(t[-1] - t[0]) if len(t) else 0.0


def length_note(run: StoredRun, baseline: StoredRun) -> str:
    """``""`` for runs of one length; else the line that opens the verdict."""
    (n_run, s_run), (n_base, s_base) = _length_s(run), _length_s(baseline)
    if n_run == n_base:
        return ""
    common = s_run if n_run < n_base else s_base
    return (
        f"on the common first {common:.1f} s only (run {s_run:.1f} s, baseline "
        f"{s_base:.1f} s): the rest of the longer one is not compared\n"
    )


def verdict_text(report: Any, config: str) -> str:
    """Transparency level per signal for ``config`` (Figure 18's row) with the τ it is judged
    against, then the weaknesses."""
    levels = report.levels()
    parts = []
    for sig, by in levels.items():
        r = report.results[sig]
        tau = f"τ ±{r.tolerance.value:g} {r.unit}".rstrip()
        parts.append(f"{_short(sig)} {by.get(config, '?').upper()} ({tau})")
    text = f"{config}: " + " · ".join(parts)
    if report.weaknesses:
        text += "\n" + "\n".join(f"weakness: {w}" for w in report.weaknesses)
    return text


def _short(signal: str) -> str:
    return {
        "vehicle_speed_mps": "speed",
        "fc_power_w": "FC power",
        "battery_power_w": "battery power",
        "motor_torque_nm": "motor torque",
    }.get(signal, signal)


# The screen's columns of ``ConfigDeviation.values`` (the numbers every report table shares).
# p(ac): the autocorrelation-aware test of the mean difference; VD A: Vargha–Delaney A.
_DEVIATION_COLUMNS = {
    "tolerance": "τ",
    "rmse": "RMSE",
    "rms_low": "RMS low",
    "rms_high": "RMS high",
    "deviation_sd": "SD diff",
    "nrmse": "NRMSE",
    "lag_s": "lag s",
    "p_autocorr": "p(ac)",
    "vd_a": "VD A",
    "adj_sig": "Adj.Sig",
}


def result_tables(report: Any) -> list[tuple[str, pd.DataFrame]]:
    """The report's results as tables the screen shows (the full text goes to the export)."""
    dev_rows, test_rows = [], []
    for sig, r in report.results.items():
        test_rows.append(
            {
                "signal": _short(sig),
                "Levene F": r.levene.statistic,
                "Levene p": r.levene.pvalue,
                "KW H": r.kruskal.statistic,
                "KW p": r.kruskal.pvalue,
                "ε²": r.kruskal.epsilon_squared,
            }
        )
        for d in r.deviations:
            values = d.values()
            dev_rows.append(
                {
                    "signal [unit]": f"{_short(sig)} [{r.unit}]",
                    "config": d.config,
                    **{
                        title: "n/a" if values[metric] is None else values[metric]
                        for metric, title in _DEVIATION_COLUMNS.items()
                    },
                    "level": d.level.upper(),
                }
            )
    return [
        (
            "Deviation from the baseline, per signal (Tables 10–13 and beyond)",
            pd.DataFrame(dev_rows),
        ),
        ("Variance and distribution tests (Tables 14–17)", pd.DataFrame(test_rows)),
    ]
