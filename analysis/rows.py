"""The rows of the comparison and study tables, as text: built here once, so ``compare`` and
``study`` print the same number the same way. A table is a choice of columns of these rows."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from analysis.effect import BoxSummary
from analysis.posthoc import PairwiseRow
from analysis.results import ConfigDeviation
from analysis.roundtrip import RoundtripRow
from analysis.text import fmt, fmt_p


def deviation_cells(d: ConfigDeviation) -> dict[str, str]:
    """One configuration against the baseline, every cell a table may show."""
    e, m, dec = d.errors, d.mean_test, d.decision
    return {
        "config": d.config,
        "mean_diff": fmt(e.mean_diff, 4),
        "rmse": fmt(e.rmse, 4),
        "rms_ci": f"[{fmt(d.rms_low, 4)}, {fmt(d.rms_high, 4)}]",
        "sd_ci": f"[{fmt(d.sd_low, 4)}, {fmt(d.sd_high, 4)}]",
        "judged": f"{fmt(dec.estimate, 4)} [{fmt(dec.low, 4)}, {fmt(dec.high, 4)}]",
        "tolerance": f"{dec.tolerance:g}",
        "nrmse": fmt(e.nrmse, 4),
        "lag_s": f"{d.lag.lag_s:g}",
        "rmse_at_lag": fmt(d.lag.rmse_aligned, 4),
        "within_band": f"{100 * e.within_band:.1f} %",
        "df": f"{m.df:.0f}",
        "p_autocorr": fmt_p(m.pvalue),
        "ci": f"[{fmt(m.ci_low, 4)}, {fmt(m.ci_high, 4)}]",
        "vd_a": fmt(d.vd_a),
        "level": d.level.upper(),
        "reason": d.reason,
        "missing": dec.missing,
    }


def repeat_sd_rows(deviations: Sequence[ConfigDeviation]) -> list[list[str]]:
    """Tables 10–13: a row per test (run), a column per configuration, then the average."""
    n_tests = max((len(d.repeat_sd) for d in deviations), default=0)
    rows = [
        [
            f"Test {k + 1}",
            *[fmt(d.repeat_sd[k], 4) if k < len(d.repeat_sd) else "" for d in deviations],
        ]
        for k in range(n_tests)
    ]
    rows.append(["Average value", *[fmt(d.mean_repeat_sd, 4) for d in deviations]])
    return rows


PAIRWISE_HEADER = (
    "Sample1–Sample2",
    "Test Statistic",
    "Std. Error",
    "Std. Test Statistic",
    "Sig.",
    "Adj. Sig.",
    "Vargha–Delaney A",
)
"""SPSS's header of Tables 18–21 (the pair, then ``pairwise_cells``), and the effect size."""

BOX_HEADER = {
    "label": "Config",
    "n": "n",
    "median": "Median",
    "q1": "Q1 (hinge)",
    "q3": "Q3 (hinge)",
    "whisker_low": "Whisker low",
    "whisker_high": "Whisker high",
    "outliers": "Outliers",
    "extremes": "Extremes",
}
"""Column of ``box_cells`` -> its title (Figures 14–17 as numbers)."""


def pairwise_cells(p: PairwiseRow) -> list[str]:
    """Tables 18–21 after the pair's name: statistic, error, standardised, Sig., Adj. Sig., A."""
    return [
        fmt(p.test_statistic),
        fmt(p.std_error),
        fmt(p.std_test_statistic),
        fmt_p(p.sig),
        fmt(p.adj_sig),
        fmt(p.vd_a),
    ]


def box_cells(b: BoxSummary) -> dict[str, str]:
    """Figures 14–17 as numbers: Tukey hinges, whiskers, outliers and extremes."""
    return {
        "label": b.label,
        "n": f"{b.n:,}",
        "median": fmt(b.median),
        "q1": fmt(b.q1),
        "q3": fmt(b.q3),
        "whisker_low": fmt(b.whisker_low),
        "whisker_high": fmt(b.whisker_high),
        "outliers": str(b.n_outliers),
        "extremes": str(b.n_extremes),
    }


def roundtrip_cells(r: RoundtripRow) -> dict[str, str]:
    """Table 9: packets and the roundtrip delay of one configuration (s)."""
    return {
        "config": r.config,
        "runs": str(r.runs),
        "packets": f"{r.packets:,}",
        "lost": str(r.lost),
        "late": str(r.late),
        "min_s": fmt(r.min_s, 4),
        "max_s": fmt(r.max_s, 4),
        "mean_s": fmt(r.mean_s, 4),
        "std_s": fmt(r.std_s, 4),
        "note": r.note,
    }


def level_rows(
    levels: Mapping[str, Mapping[str, str]], taus: Mapping[str, str]
) -> tuple[list[str], list[list[str]]]:
    """Figure 18: the configurations (columns) and a row per signal: its τ, then the levels."""
    configs = list(dict.fromkeys(c for row in levels.values() for c in row))
    return configs, [
        [s, taus.get(s, ""), *[row.get(c, "").upper() for c in configs]]
        for s, row in levels.items()
    ]
