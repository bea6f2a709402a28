"""Rendering of a ``StudyReport``: the paper's Tables 9–21 and Figure 18 as one Markdown file,
plus CSV (long format) and JSON."""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping

from analysis.inputs import unit_of
from analysis.report import csv_cell, csv_rows, json_document, level_matrix, to_jsonable
from analysis.rows import (
    BOX_HEADER,
    PAIRWISE_HEADER,
    box_cells,
    deviation_cells,
    pairwise_cells,
    repeat_sd_rows,
    roundtrip_cells,
)
from analysis.study import StudyReport
from analysis.text import fmt, fmt_p, grid

# The paper's table numbers per signal.
_TABLES = {
    "vehicle_speed_mps": ("vehicle speed", 10, 14, 18, 14),
    "fc_power_w": ("fuel cell power", 11, 15, 19, 15),
    "battery_power_w": ("battery power", 12, 16, 20, 16),
    "motor_torque_nm": ("electric motor torque", 13, 17, 21, 17),
}


def _title(signal: str) -> tuple[str, str, str, str, str]:
    """(name, deviation table, Levene table, pairwise table, box figure) for a signal."""
    if signal in _TABLES:
        name, dev, lev, pair, fig = _TABLES[signal]
        return name, f"Table {dev}", f"Table {lev}", f"Table {pair}", f"Figure {fig}"
    return signal, "Table", "Table", "Table", "Figure"


# Columns of the shared rows (``analysis.rows``) that the study's tables show, in order.
_ROUNDTRIP_COLUMNS = ("runs", "packets", "lost", "min_s", "max_s", "mean_s", "std_s", "note")
_BOX_COLUMNS = "label n median q1 q3 whisker_low whisker_high outliers extremes".split()
_BEYOND_COLUMNS = (
    "rmse rms_ci judged tolerance level nrmse lag_s rmse_at_lag df p_autocorr vd_a reason".split()
)


def _intro(study: StudyReport) -> list[str]:
    """What was run, what was skipped, the method and the rule."""
    out: list[str] = []
    dur = "whole cycle" if study.duration_s is None else f"{study.duration_s:g} s"
    out.append(
        f"Configurations {', '.join(study.configs)}; each run {study.repeat}× "
        f"(accelerated, emulated links where a site is remote); cycle {study.cycle}, {dur}; "
        f"alpha {study.alpha:g}"
        + (
            f"; delay compensation {study.compensations[0]} (configurations with a link delay)."
            if study.compensations[0] != "none"
            else "."
        )
    )
    run_rows = [[c, str(len(ids)), ", ".join(ids) or "—"] for c, ids in study.runs.items()]
    out.append(grid(["Config", "Runs", "Run ids (Test 1, 2, …)"], run_rows, markdown=True))
    if study.identical:
        out.append("**Identical tests:**\n\n" + "\n".join(f"- {i.text()}" for i in study.identical))
    if study.skipped:
        out.append(
            "**Skipped:**\n\n" + "\n".join(f"- {s.config}: {s.reason}" for s in study.skipped)
        )
    first = next((g.report for g in study.groups if g.report), None)
    if first is not None:
        out.append("## Method\n\n" + first.method + f"\n\nCorrection: {first.correction}.")
        out.append("## Decision rule (Figure 18)\n\n" + first.decision_rule)
    for g in study.groups:
        if g.report is None:
            out.append(f"*Group {g.criterion}: {g.note}*")
    return out


def _roundtrip(study: StudyReport) -> list[str]:
    """Table 9."""
    out: list[str] = []
    out.append("## Table 9. Roundtrip delay parameters (s)")
    rt_rows = [
        [f"Configuration {c['config']}", *[c[k] for k in _ROUNDTRIP_COLUMNS]]
        for c in map(roundtrip_cells, study.roundtrip)
    ]
    out.append(
        grid(
            [
                "Configuration Type",
                "Runs",
                "Number of Packets",
                "Lost",
                "Min Delay",
                "Max Delay",
                "Average Delay",
                "Standard Deviation",
                "Note",
            ],
            rt_rows,
            markdown=True,
        )
    )
    return out


def _deviation_tables(study: StudyReport) -> list[str]:
    """Tables 10–13: deviation SD per test and configuration."""
    out: list[str] = []
    signals = study.signals()
    for s in signals:
        name, t_dev, _, _, _ = _title(s)
        res = study.signal_results(s)
        if not res:
            continue
        out.append(
            f"## {t_dev}. The standard deviation of {name} under different "
            f"configurations (unit: {unit_of(s)})"
        )
        headers = ["Test"]
        cols = []
        for crit, r in res:
            for d in r.deviations:
                headers.append(f"{d.config} (criterion {crit})")
                cols.append(d)
        out.append(grid(headers, repeat_sd_rows(cols), markdown=True))
    return out


def _variance_tables(study: StudyReport) -> list[str]:
    """Tables 14–17 with the ANOVA and Kruskal–Wallis over each group."""
    out: list[str] = []
    signals = study.signals()
    for s in signals:
        name, _, t_lev, _, _ = _title(s)
        res = study.signal_results(s)
        if not res:
            continue
        out.append(f"## {t_lev}. Variance homogeneity test result of {name}")
        rows = [
            [
                f"Configuration {crit}",
                fmt(r.levene.statistic),
                str(r.levene.df1),
                f"{r.levene.df2:,}",
                fmt_p(r.levene.pvalue),
                r.levene.note,
            ]
            for crit, r in res
        ]
        out.append(
            grid(["Criterion", "Levene", "df1", "df2", "Significance", "Note"], rows, markdown=True)
        )
        rows = [
            [
                f"{r.labels[0]}–{r.labels[-1]}",
                fmt(r.anova.statistic),
                fmt_p(r.anova.pvalue),
                fmt(r.kruskal.statistic),
                str(r.kruskal.df),
                fmt_p(r.kruskal.pvalue),
                f"{r.kruskal.epsilon_squared:.2e}",
                r.kruskal.note or r.anova.note,
            ]
            for _crit, r in res
        ]
        out.append(
            f"One-way ANOVA and Kruskal–Wallis of {name} (Section 4.2–4.5):\n\n"
            + grid(
                [
                    "Configurations",
                    "ANOVA F",
                    "ANOVA p",
                    "Kruskal–Wallis H",
                    "df",
                    "p",
                    "ε²",
                    "Note",
                ],
                rows,
                markdown=True,
            )
        )
    return out


def _pairwise_and_boxes(study: StudyReport, images: Mapping[str, str]) -> list[str]:
    """Tables 18–21 and Figures 14–17 (the box plots' numbers)."""
    out: list[str] = []
    signals = study.signals()
    for s in signals:
        name, _, _, t_pair, t_fig = _title(s)
        res = study.signal_results(s)
        if not res:
            continue
        out.append(f"## {t_pair}. Comparison of two configurations: {name}")
        rows = [
            [f"Configuration {p.sample1}–{p.sample2}", *pairwise_cells(p)]
            for _c, r in res
            for p in r.pairs
        ]
        out.append(grid(list(PAIRWISE_HEADER), rows, markdown=True))
        out.append(f"## {t_fig}. Box charts of {name} ({unit_of(s)})")
        if s in images:
            out.append(f"![{t_fig}: {name}]({images[s]})")
        rows = [
            [cells[k] for k in _BOX_COLUMNS] for _c, r in res for cells in map(box_cells, r.boxes)
        ]
        out.append(grid([BOX_HEADER[k] for k in _BOX_COLUMNS], rows, markdown=True))
    return out


def _figure18(study: StudyReport) -> list[str]:
    """Figure 18: the level per signal and configuration."""
    out: list[str] = []
    out.append("## Figure 18. Summary of transparency types (high, middle, low)")
    levels = study.levels()
    if levels:
        taus = {s: f"±{t.value:g} {unit_of(s)}".rstrip() for s, t in study.tolerances().items()}
        out.append(level_matrix(levels, taus, markdown=True))
    else:
        out.append("No configuration could be compared with its criterion.")
    return out


def _compensation(study: StudyReport) -> list[str]:
    """The delayed configurations under each compensation, side by side, and the ratio of each
    deviation SD to the first compensation's."""
    if len(study.compensations) < 2:
        return []
    kinds = study.compensations
    cell = {(c.config, c.signal, c.compensation): c for c in study.compensation}
    keys = list(dict.fromkeys((c.config, c.signal) for c in study.compensation))
    rows = []
    for config, signal in keys:
        got = [cell.get((config, signal, k)) for k in kinds]
        first = got[0]
        row = [config, signal]
        row += [f"{c.deviation_sd:.4g} ({c.level})" if c else "—" for c in got]
        row += [
            fmt(c.deviation_sd / first.deviation_sd, 2)
            if c and first and first.deviation_sd > 0
            else "—"
            for c in got[1:]
        ]
        rows.append(row)
    head = ["Config", "Signal", *[f"{k}: SD (level)" for k in kinds]]
    head += [f"{k} / {kinds[0]}" for k in kinds[1:]]
    return [
        "## Beyond the paper: delay compensation at the coupling point",
        "Deviation SD against the criterion (as Tables 10–13, mean over the repeats) and the "
        f"level, per compensation (`--compensation {','.join(kinds)}`); the tables above are of "
        f"`{kinds[0]}`. Configurations without a link delay ran once, without compensation.",
        grid(head, rows, markdown=True) if rows else "No delayed configuration was compared.",
    ]


def _beyond_the_paper(study: StudyReport) -> list[str]:
    """Time-aligned errors and the autocorrelation-aware test per signal."""
    out: list[str] = []
    signals = study.signals()
    out.append("## Beyond the paper: time-aligned error and autocorrelation-aware significance")
    for s in signals:
        res = study.signal_results(s)
        rows = []
        notes: list[str] = []
        for crit, r in res:
            for c in map(deviation_cells, r.deviations):
                rows.append([c["config"], crit, *[c[k] for k in _BEYOND_COLUMNS]])
            notes.append(f"{crit}: {r.noise_floor.text}")
        if rows:
            tol = res[0][1].tolerance
            out.append(
                f"**{s}** (unit {unit_of(s)}, tolerance τ = {tol.value:g}: {tol.source}):\n\n"
                + grid(
                    [
                        "Config",
                        "Criterion",
                        "RMS",
                        "90 % CI RMS" if study.alpha == 0.05 else "CI RMS",
                        "Judged [CI]",
                        "τ",
                        "Level",
                        "NRMSE",
                        "Lag (s)",
                        "RMS at lag",
                        "ν",
                        "p (mean, autocorr.)",
                        "VD A",
                        "Reason",
                    ],
                    rows,
                    markdown=True,
                )
                + "".join(f"\n\n- {n}" for n in notes)
            )
    return out


def _weaknesses(study: StudyReport) -> list[str]:
    """What weakens the comparisons, once each."""
    out: list[str] = []
    weak = [w for g in study.groups if g.report for w in g.report.weaknesses]
    out.append(
        "## Weaknesses\n\n" + ("\n".join(f"- {w}" for w in dict.fromkeys(weak)) or "- none found")
    )
    return out


def render_study_markdown(study: StudyReport, images: Mapping[str, str] | None = None) -> str:
    """The paper's Tables 9–21 and Figure 18 in its order; ``images`` maps a signal to its box
    plot picture."""
    out = ["# Transparency study (Niu et al. 2018, Section 4, reproduced)"]
    out += _intro(study)
    out += _roundtrip(study)
    out += _deviation_tables(study)
    out += _variance_tables(study)
    out += _pairwise_and_boxes(study, images or {})
    out += _figure18(study)
    out += _compensation(study)
    out += _beyond_the_paper(study)
    out += _weaknesses(study)
    return "\n\n".join(out) + "\n"


def render_study_csv(study: StudyReport) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(("group", "section", "signal", "unit", "subject", "metric", "value"))
    for r in study.roundtrip:
        for k in ("runs", "packets", "lost", "late", "min_s", "max_s", "mean_s", "std_s"):
            w.writerow(("", "roundtrip", "rtt_s", "s", r.config, k, to_jsonable(getattr(r, k))))
    for g in study.groups:
        if g.report is None:
            continue
        for row in csv_rows(g.report):
            w.writerow((g.criterion, *[csv_cell(c) for c in row]))
    for c in study.compensation:
        u = unit_of(c.signal)
        for metric, value in (("deviation_sd", csv_cell(c.deviation_sd)), ("level", c.level)):
            w.writerow((c.criterion, "compensation", c.signal, u, c.config,
                        f"{metric}:{c.compensation}", value))  # fmt: skip
    return buf.getvalue()


def render_study_json(study: StudyReport) -> str:
    return json_document(study, study.levels(), study.summary_text(), study.tolerances())
