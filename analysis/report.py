"""Rendering of a ``ComparisonReport``: terminal table, Markdown, JSON, CSV.

Pure text; the numbers come from ``analysis.transparency``. Tables follow the paper's layout
(Tables 10–21) so a reader can put them side by side.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from dataclasses import asdict, is_dataclass
from typing import Any, Literal

from analysis.transparency import ComparisonReport, SignalResult

Format = Literal["table", "md", "json", "csv"]


def fmt(v: float | None, digits: int = 3) -> str:
    """Fixed decimals like SPSS; ``inf`` and missing values in words."""
    if v is None:
        return "n/a"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if math.isnan(v):
        return "undefined"
    text = f"{v:.{digits}f}"
    return text[1:] if text.startswith("-") and not text.strip("-0.") else text  # no "-0.000"


def fmt_p(p: float) -> str:
    """p as SPSS prints it (0.000 when below 0.0005), with a scientific form for small ones."""
    if p < 0.0005:
        return f"0.000 ({p:.1e})" if p > 0 else "0.000"
    return f"{p:.3f}"


def grid(headers: Sequence[str], rows: Sequence[Sequence[str]], *, markdown: bool) -> str:
    """A text table: pipes for Markdown, aligned columns for a terminal."""
    if markdown:
        out = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
        out.extend("| " + " | ".join(r) + " |" for r in rows)
        return "\n".join(out)
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)
    ]
    line = "  ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True))
    out = [line, "  ".join("-" * w for w in widths)]
    for r in rows:
        cells = [
            c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True))
        ]
        out.append("  ".join(cells))
    return "\n".join(out)


def _heading(text: str, level: int, markdown: bool) -> str:
    if markdown:
        return "#" * level + " " + text
    return text + "\n" + ("=" if level <= 2 else "-") * len(text)


def signal_tables(r: SignalResult, *, markdown: bool, alpha: float) -> list[str]:
    """The paper's tables for one signal, then the tables beyond the paper."""
    u = r.unit
    parts = []
    dev_headers = ["Test", *[d.config for d in r.deviations]]
    n_tests = max((len(d.repeat_sd) for d in r.deviations), default=0)
    dev_rows = []
    for k in range(n_tests):
        row = [f"Test {k + 1}"]
        for d in r.deviations:
            row.append(fmt(d.repeat_sd[k], 4) if k < len(d.repeat_sd) else "")
        dev_rows.append(row)
    dev_rows.append(["Average value", *[fmt(d.mean_repeat_sd, 4) for d in r.deviations]])
    parts.append(
        f"Deviation from the criterion {r.labels[0]} (SD of run − criterion, {u}):\n\n"
        + grid(dev_headers, dev_rows, markdown=markdown)
    )
    lv, an, kw = r.levene, r.anova, r.kruskal
    tests = [
        ["Levene (mean)", fmt(lv.statistic), f"{lv.df1}", f"{lv.df2:,}", fmt_p(lv.pvalue), lv.note],
        [
            "One-way ANOVA",
            fmt(an.statistic),
            f"{an.df_between}",
            f"{an.df_within:,}",
            fmt_p(an.pvalue),
            an.note
            or ("" if lv.pvalue >= alpha else "variances not homogeneous: ANOVA not applicable"),
        ],
        [
            "Kruskal–Wallis H",
            fmt(kw.statistic),
            f"{kw.df}",
            "",
            fmt_p(kw.pvalue),
            (kw.note + "; " if kw.note else "") + f"ε² = {kw.epsilon_squared:.2e}",
        ],
    ]
    parts.append(
        "Tests over "
        + ", ".join(r.labels)
        + ":\n\n"
        + grid(["Test", "Statistic", "df1", "df2", "Sig.", "Note"], tests, markdown=markdown)
    )
    pair_rows = [
        [
            f"{p.sample1}–{p.sample2}",
            fmt(p.test_statistic),
            fmt(p.std_error),
            fmt(p.std_test_statistic),
            fmt_p(p.sig),
            fmt(p.adj_sig),
            fmt(p.vd_a),
        ]
        for p in r.pairs
    ]
    parts.append(
        "Pairwise comparisons (Test Statistic = mean rank 1 − mean rank 2):\n\n"
        + grid(
            [
                "Sample1–Sample2",
                "Test Statistic",
                "Std. Error",
                "Std. Test Statistic",
                "Sig.",
                "Adj. Sig.",
                "VD A",
            ],
            pair_rows,
            markdown=markdown,
        )
    )
    box_rows = [
        [
            b.label,
            fmt(b.median),
            fmt(b.q1),
            fmt(b.q3),
            fmt(b.whisker_low),
            fmt(b.whisker_high),
            f"{b.n_outliers}",
            f"{b.n_extremes}",
        ]
        for b in r.boxes
    ]
    parts.append(
        f"Box plot ({u}; Tukey hinges, whiskers at 1.5 IQR):\n\n"
        + grid(
            ["Config", "Median", "Q1", "Q3", "Whisker low", "Whisker high", "Outliers", "Extremes"],
            box_rows,
            markdown=markdown,
        )
    )
    ts_rows = []
    for d in r.deviations:
        e, m = d.errors, d.mean_test
        ts_rows.append(
            [
                d.config,
                fmt(e.mean_diff, 4),
                fmt(e.rmse, 4),
                fmt(e.nrmse, 4),
                f"{d.lag.lag_s:g}",
                fmt(d.lag.rmse_aligned, 4),
                f"{100 * e.within_band:.1f} %",
                f"{m.n_eff:.0f}",
                fmt_p(m.pvalue),
                f"[{fmt(m.ci_low, 4)}, {fmt(m.ci_high, 4)}]",
                "yes" if d.equivalent else "no",
                d.level.upper(),
            ]
        )
    floor = (
        f"noise floor (max RMSE of {r.noise_floor_runs} repeated {r.labels[0]} runs): "
        f"{fmt(r.noise_floor_rmse, 4)} {u}"
        if r.noise_floor_rmse is not None
        else "no noise floor (no repeated baseline runs)"
    )
    parts.append(
        f"Against the baseline (tolerance τ = {r.tolerance:g} {u}; {floor}):\n\n"
        + grid(
            [
                "Config",
                f"Mean diff ({u})",
                f"RMSE ({u})",
                "NRMSE",
                "Lag (s)",
                f"RMSE at lag ({u})",
                "Within ±τ",
                "n_eff",
                "p (autocorr.)",
                f"{100 * (1 - 2 * alpha):.0f} % CI mean diff",
                "Equivalent",
                "Level",
            ],
            ts_rows,
            markdown=markdown,
        )
    )
    parts.append("\n".join(f"- {d.config}: {d.level} — {d.reason}" for d in r.deviations))
    return parts


def level_matrix(report: ComparisonReport, *, markdown: bool) -> str:
    """Figure 18: transparency level per signal (rows) and configuration (columns)."""
    levels = report.levels()
    configs = list(dict.fromkeys(c for s in levels.values() for c in s))
    rows = [[s, *[levels[s].get(c, "").upper() for c in configs]] for s in levels]
    return grid(["Signal", *configs], rows, markdown=markdown)


def render_text(report: ComparisonReport, *, markdown: bool) -> str:
    out = [_heading("Transparency comparison", 1 if markdown else 2, markdown)]
    b = report.baseline
    out.append(
        f"Baseline: {b.run_id} ({b.config}); cycle {b.cycle}; {report.samples:,} samples per run "
        f"at {report.dt_s:g} s; alpha {report.alpha:g}; correction: {report.correction}; "
        f"seed {report.seed}."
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
        out.append(_heading("Roundtrip delay (Table 9, s)", 2, markdown))
        out.append(
            grid(
                ["Config", "Runs", "Packets", "Lost", "Late", "Min", "Max", "Average", "SD"],
                [
                    [
                        r.config,
                        str(r.runs),
                        f"{r.packets:,}",
                        str(r.lost),
                        str(r.late),
                        fmt(r.min_s, 4),
                        fmt(r.max_s, 4),
                        fmt(r.mean_s, 4),
                        fmt(r.std_s, 4),
                    ]
                    for r in report.roundtrip
                ],
                markdown=markdown,
            )
        )
    out.append(_heading("Method", 2, markdown))
    out.append(report.method)
    out.append(_heading("Decision rule", 2, markdown))
    out.append(report.decision_rule)
    out.append(_heading("Transparency levels", 2, markdown))
    out.append(level_matrix(report, markdown=markdown))
    out.append(_heading("Weaknesses", 2, markdown))
    out.append("\n".join(f"- {w}" for w in report.weaknesses) or "- none found")
    for s, r in report.results.items():
        out.append(_heading(f"{s} ({r.unit})", 2, markdown))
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


def render_json(report: ComparisonReport) -> str:
    data = to_jsonable(report)
    data["levels"] = report.levels()
    data["summary"] = report.summary_text()
    return json.dumps(data, indent=2, ensure_ascii=False) + "\n"


CSV_HEADER = ("section", "signal", "unit", "subject", "metric", "value")


def csv_rows(report: ComparisonReport) -> list[tuple[str, str, str, str, str, object]]:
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
            rows.append(("baseline", s, "s", d.config, "lag_s", d.lag.lag_s))
            rows.append(("baseline", s, u, d.config, "rmse_at_lag", d.lag.rmse_aligned))
            for k in ("n_eff", "pvalue", "ci_low", "ci_high", "boot_low", "boot_high"):
                rows.append(("baseline", s, "", d.config, k, getattr(d.mean_test, k)))
            rows.append(("baseline", s, "", d.config, "vd_a", d.vd_a))
            rows.append(("baseline", s, "", d.config, "equivalent", d.equivalent))
            rows.append(("baseline", s, "", d.config, "level", d.level))
    return rows


def render_csv(report: ComparisonReport) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_HEADER)
    for row in csv_rows(report):
        w.writerow([to_jsonable(c) if isinstance(c, float) else c for c in row])
    return buf.getvalue()


def render(report: ComparisonReport, fmt_name: Format = "table") -> str:
    if fmt_name == "json":
        return render_json(report)
    if fmt_name == "csv":
        return render_csv(report)
    return render_text(report, markdown=fmt_name == "md")
