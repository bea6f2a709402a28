"""Rendering of a comparison (``analysis.results.ComparisonResult``): terminal table, Markdown,
JSON, CSV, and the main tables as DataFrames for a UI (``result_frames``).

Pure text; the numbers come from ``analysis.transparency`` as an ``analysis.results`` value.
Tables follow the paper's layout (Tables 10–21) so a reader can put them side by side.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping
from dataclasses import asdict, is_dataclass
from typing import TYPE_CHECKING, Any, Literal

from analysis.results import ComparisonResult, SignalResult
from analysis.rows import (
    BOX_HEADER,
    PAIRWISE_HEADER,
    box_cells,
    deviation_cells,
    level_rows,
    pairwise_cells,
    repeat_sd_rows,
    roundtrip_cells,
)
from analysis.text import fmt, fmt_p, grid, heading

if TYPE_CHECKING:  # pandas loads only when a UI asks for the tables
    import pandas as pd

Format = Literal["table", "md", "json", "csv"]


# Columns of the per-configuration DataFrame: metric of ``ConfigDeviation.values`` → title.
_FRAME_COLUMNS = {
    "tolerance": "τ ({unit})",
    "rmse": "rmse ({unit})",
    "rms_low": "rms low ({unit})",
    "rms_high": "rms high ({unit})",
    "nrmse": "nrmse",
    "lag_s": "lag (s)",
    "deviation_sd": "deviation sd ({unit})",
    "p_autocorr": "p (autocorr.)",
    "adj_sig": "Adj. Sig.",
    "vd_a": "VD A",
}


def result_frames(report: ComparisonResult) -> dict[str, pd.DataFrame]:
    """Levels, then per signal the configurations against the baseline and the SPSS pairs."""
    import pandas as pd

    out = {"Transparency levels": pd.DataFrame(report.levels()).T.rename_axis("signal")}
    for s, r in report.results.items():
        rows = []
        for d in r.deviations:
            values = d.values()
            metrics = {t.format(unit=r.unit): values[k] for k, t in _FRAME_COLUMNS.items()}
            rows.append({"config": d.config, "level": d.level, **metrics})
        out[f"{s}: against the baseline"] = pd.DataFrame(rows)
        out[f"{s}: pairwise (SPSS)"] = pd.DataFrame(
            [
                {
                    "Sample1-Sample2": f"{p.sample1}-{p.sample2}",
                    "Test Statistic": p.test_statistic,
                    "Std. Error": p.std_error,
                    "Std. Test Statistic": p.std_test_statistic,
                    "Sig.": p.sig,
                    "Adj. Sig.": p.adj_sig,
                }
                for p in r.pairs
            ]
        )
    return out


_TS_COLUMNS = (
    "config",
    "rmse",
    "rms_ci",
    "judged",
    "level",
    "sd_ci",
    "mean_diff",
    "ci",
    "p_autocorr",
    "df",
    "nrmse",
    "lag_s",
    "rmse_at_lag",
    "within_band",
)
_BOX_COLUMNS = (
    "label",
    "median",
    "q1",
    "q3",
    "whisker_low",
    "whisker_high",
    "outliers",
    "extremes",
)


def signal_tables(r: SignalResult, *, markdown: bool, alpha: float) -> list[str]:
    """The paper's tables for one signal, then the tables beyond the paper."""
    dev_headers = ["Test", *[d.config for d in r.deviations]]
    pair_rows = [[f"{p.sample1}–{p.sample2}", *pairwise_cells(p)] for p in r.pairs]
    box_rows = [[cells[k] for k in _BOX_COLUMNS] for cells in map(box_cells, r.boxes)]
    return [
        f"Deviation from the criterion {r.labels[0]} (SD of run − criterion, {r.unit}):\n\n"
        + grid(dev_headers, repeat_sd_rows(r.deviations), markdown=markdown),
        "Tests over "
        + ", ".join(r.labels)
        + ":\n\n"
        + grid(
            ["Test", "Statistic", "df1", "df2", "Sig.", "Note"],
            _test_rows(r, alpha),
            markdown=markdown,
        ),
        "Pairwise comparisons (Test Statistic = mean rank 1 − mean rank 2):\n\n"
        + grid(list(PAIRWISE_HEADER), pair_rows, markdown=markdown),
        f"Box plot ({r.unit}; Tukey hinges, whiskers at 1.5 IQR):\n\n"
        + grid([BOX_HEADER[k] for k in _BOX_COLUMNS], box_rows, markdown=markdown),
        _baseline_table(r, markdown=markdown, alpha=alpha),
        _verdict_lines(r),
    ]


def _test_rows(r: SignalResult, alpha: float) -> list[list[str]]:
    """Levene, the one-way ANOVA and Kruskal–Wallis over the signal's groups (Tables 14–17)."""
    lv, an, kw = r.levene, r.anova, r.kruskal
    anova_note = an.note or (
        "" if lv.pvalue >= alpha else "variances not homogeneous: ANOVA not applicable"
    )
    kw_note = (kw.note + "; " if kw.note else "") + f"ε² = {kw.epsilon_squared:.2e}"
    return [
        ["Levene (mean)", fmt(lv.statistic), f"{lv.df1}", f"{lv.df2:,}", fmt_p(lv.pvalue), lv.note],
        [
            "One-way ANOVA",
            fmt(an.statistic),
            f"{an.df_between}",
            f"{an.df_within:,}",
            fmt_p(an.pvalue),
            anova_note,
        ],
        ["Kruskal–Wallis H", fmt(kw.statistic), f"{kw.df}", "", fmt_p(kw.pvalue), kw_note],
    ]


def _baseline_table(r: SignalResult, *, markdown: bool, alpha: float) -> str:
    """Each configuration against the baseline: RMS with its interval, the level, the rest."""
    u = r.unit
    ts_rows = [[cells[k] for k in _TS_COLUMNS] for cells in map(deviation_cells, r.deviations)]
    pct = f"{100 * (1 - 2 * alpha):.0f} %"
    tau = r.tolerance
    header = [
        "Config",
        f"RMS ({u})",
        f"{pct} CI RMS",
        f"Judged ({u}) [{pct} CI]",
        f"Level (τ = {tau.value:g})",
        f"{pct} CI SD",
        f"Mean diff ({u})",
        f"{pct} CI mean diff",
        "p (mean, autocorr.)",
        "ν",
        "NRMSE",
        "Lag (s)",
        f"RMS at lag ({u})",
        "Within ±τ",
    ]
    return (
        f"Against the baseline — tolerance τ = {tau.value:g} {u} ({tau.source}); "
        f"{r.noise_floor.text}:\n\n" + grid(header, ts_rows, markdown=markdown)
    )


def _verdict_lines(r: SignalResult) -> str:
    lines = []
    for d in r.deviations:
        lines.append(f"- {d.config}: {d.level.upper()} — {d.reason}")
        if d.decision.missing:
            lines.append(f"  missing evidence: {d.decision.missing}")
    return "\n".join(lines)


def level_matrix(
    levels: Mapping[str, Mapping[str, str]], taus: Mapping[str, str], *, markdown: bool
) -> str:
    """Figure 18: transparency level per signal (rows) and configuration (columns), the τ
    each level is judged against beside it."""
    configs, rows = level_rows(levels, taus)
    return grid(["Signal", "τ", *configs], rows, markdown=markdown)


def tau_texts(report: ComparisonResult) -> dict[str, str]:
    """``signal`` → "τ unit" as printed beside its levels."""
    return {s: f"±{r.tolerance.value:g} {r.unit}".rstrip() for s, r in report.results.items()}


_ROUNDTRIP_COLUMNS = (
    "config",
    "runs",
    "packets",
    "lost",
    "late",
    "min_s",
    "max_s",
    "mean_s",
    "std_s",
)


def render_text(report: ComparisonResult, *, markdown: bool) -> str:
    out = [heading("Transparency comparison", 1 if markdown else 2, markdown)]
    b = report.baseline
    out.append(
        f"Baseline: {b.run_id} ({b.config}); cycle {b.cycle}; {report.samples:,} samples per run "
        f"at {report.dt_s:g} s; alpha {report.alpha:g}; correction: {report.correction}."
    )
    out.append(
        grid(
            ["Run", "Config", "Criterion", "Role", "Status", "Samples"],
            [
                [i.run_id, i.config, i.criterion, i.role, i.status, f"{i.samples:,}"]
                for i in report.runs
            ],
            markdown=markdown,
        )
    )
    if report.roundtrip:
        out.append(heading("Roundtrip delay (Table 9, s)", 2, markdown))
        out.append(
            grid(
                ["Config", "Runs", "Packets", "Lost", "Late", "Min", "Max", "Average", "SD"],
                [
                    [cells[k] for k in _ROUNDTRIP_COLUMNS]
                    for cells in map(roundtrip_cells, report.roundtrip)
                ],
                markdown=markdown,
            )
        )
    out.append(heading("Method", 2, markdown))
    out.append(report.method)
    out.append(heading("Decision rule", 2, markdown))
    out.append(report.decision_rule)
    out.append(heading("Transparency levels", 2, markdown))
    out.append(level_matrix(report.levels(), tau_texts(report), markdown=markdown))
    out.append("\n".join(f"- τ of {s}: {r.tolerance.source}" for s, r in report.results.items()))
    out.append(heading("Weaknesses", 2, markdown))
    out.append("\n".join(f"- {w}" for w in report.weaknesses) or "- none found")
    for s, r in report.results.items():
        out.append(heading(f"{s} ({r.unit})", 2, markdown))
        out.extend(signal_tables(r, markdown=markdown, alpha=report.alpha))
    return "\n\n".join(out) + "\n"


def to_jsonable(obj: Any) -> Any:
    """Dataclasses to dicts; inf/NaN to strings so the JSON is standard."""
    if is_dataclass(obj) and not isinstance(obj, type):
        return to_jsonable(asdict(obj))
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, float):
        if math.isnan(obj):
            return "undefined"
        if math.isinf(obj):
            return "inf" if obj > 0 else "-inf"
        return obj
    if hasattr(obj, "item"):
        return to_jsonable(obj.item())
    return obj


def json_document(
    result: Any,
    levels: Mapping[str, Mapping[str, str]],
    summary: str,
    taus: Mapping[str, Any] | None = None,
) -> str:
    """A comparison or study as standard JSON, its level matrix (with each signal's τ beside
    it) and summary added on top."""
    data = to_jsonable(result)
    data["levels"] = levels
    if taus is not None:
        data["level_tolerances"] = to_jsonable(taus)
    data["summary"] = summary
    return json.dumps(data, indent=2, ensure_ascii=False) + "\n"


def render_json(report: ComparisonResult) -> str:
    return json_document(report, report.levels(), report.summary_text(), report.tolerances)


CSV_HEADER = ("section", "signal", "unit", "subject", "metric", "value")


def csv_rows(report: ComparisonResult) -> list[tuple[str, str, str, str, str, object]]:
    """Long format: one number per row, so any tool can pivot it."""
    rows: list[tuple[str, str, str, str, str, object]] = []
    for s, r in report.results.items():
        u = r.unit
        for name, res in (("levene", r.levene), ("anova", r.anova), ("kruskal", r.kruskal)):
            for k, v in asdict(res).items():
                if k != "note":
                    rows.append(("test", s, "", name, k, v))
        for p in r.pairs:
            subj = f"{p.sample1}-{p.sample2}"
            for k in (
                "test_statistic",
                "std_error",
                "std_test_statistic",
                "sig",
                "adj_sig",
                "vd_a",
            ):
                rows.append(("pairwise", s, "", subj, k, getattr(p, k)))
        for bx in r.boxes:
            for k, v in asdict(bx).items():
                if k != "label":
                    rows.append(("box", s, u, bx.label, k, v))
        for d in r.deviations:
            for i, sd in enumerate(d.repeat_sd, start=1):
                rows.append(("deviation_sd", s, u, d.config, f"test_{i}", sd))
            for k, v in asdict(d.errors).items():
                rows.append(("baseline", s, u, d.config, k, v))
            for k in ("rms_low", "rms_high", "sd_low", "sd_high"):
                rows.append(("baseline", s, u, d.config, k, getattr(d, k)))
            rows.append(("baseline", s, "s", d.config, "lag_s", d.lag.lag_s))
            rows.append(("baseline", s, u, d.config, "rmse_at_lag", d.lag.rmse_aligned))
            for k in ("df", "pvalue", "ci_low", "ci_high"):
                rows.append(("baseline", s, "", d.config, k, getattr(d.mean_test, k)))
            rows.append(("baseline", s, "", d.config, "vd_a", d.vd_a))
            dec = d.decision
            rows.append(("level", s, u, d.config, "judged", dec.estimate))
            rows.append(("level", s, u, d.config, "judged_low", dec.low))
            rows.append(("level", s, u, d.config, "judged_high", dec.high))
            rows.append(("level", s, u, d.config, "tolerance", dec.tolerance))
            rows.append(("level", s, "", d.config, "level", d.level))
    return rows


def csv_cell(value: object) -> object:
    """A CSV value; inf and NaN in the JSON's words."""
    return to_jsonable(value) if isinstance(value, float) else value


def render_csv(report: ComparisonResult) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_HEADER)
    for row in csv_rows(report):
        w.writerow([csv_cell(c) for c in row])
    return buf.getvalue()


def render(report: ComparisonResult, fmt_name: Format = "table") -> str:
    if fmt_name == "json":
        return render_json(report)
    if fmt_name == "csv":
        return render_csv(report)
    return render_text(report, markdown=fmt_name == "md")
