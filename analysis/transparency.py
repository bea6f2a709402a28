"""The transparency comparison: runs against a baseline run, per signal (paper Section 4, and more).

``compare_runs(runs, baseline)`` is the library entry point the CLI and the TUI call; it returns
a ``ComparisonReport`` (pure data) that ``analysis.report`` renders. Groups for the paper's tests
are configurations: the first run of each configuration (the baseline itself for its own) is that
configuration's sample, further runs are repeats (Tables 10–13) and, for the baseline's
configuration, the noise floor.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from analysis.effect import BoxSummary, box_summary
from analysis.posthoc import PairwiseRow, pairwise_comparisons
from analysis.roundtrip import RoundtripRow, roundtrip_row
from analysis.stats import (
    AnovaResult,
    KruskalResult,
    LeveneResult,
    anova_oneway,
    kruskal_from_ranks,
    levene_mean,
    rank_groups,
)
from analysis.timeseries import (
    BaselineSpectrum,
    ErrorMetrics,
    LagResult,
    MeanDiffTest,
    best_lag,
    error_metrics,
    mean_difference_test,
)
from analysis.tolerances import Tolerances, load_tolerances
from sim.errors import AnalysisError, RunStoreError
from store import SIGNALS, StoredRun, load_run

DEFAULT_SIGNALS = ("vehicle_speed_mps", "fc_power_w", "battery_power_w", "motor_torque_nm")
Level = Literal["high", "middle", "low"]
_UNITS = {"_mps": "m/s", "_w": "W", "_nm": "N·m", "_pct": "%", "_s": "s", "_a": "A", "_v": "V"}


def unit_of(signal: str) -> str:
    """The unit from the signal name's suffix (``fc_power_w`` → ``W``)."""
    for suffix, unit in _UNITS.items():
        if signal.endswith(suffix):
            return unit
    return ""


def decision_rule(tol: Tolerances, alpha: float) -> str:
    """The transparency rule in words, exactly as applied."""
    f = tol.middle_factor
    return (
        "Per signal and configuration, against the baseline run, with τ the signal's tolerance: "
        f"HIGH if RMSE ≤ τ and the {100 * (1 - 2 * alpha):.0f} % interval of the mean difference "
        "(autocorrelation-aware, effective sample size) lies inside ±τ (equivalence, TOST at "
        f"α = {alpha:g}), or if RMSE is no larger than the baseline's own run-to-run RMSE "
        f"(noise floor, when repeated baseline runs exist); MIDDLE if not high but RMSE ≤ {f:g}τ, "
        "or RMSE ≤ τ once the run is shifted by its best-aligning lag (the difference is mostly "
        "delay); LOW otherwise. Significance tests are reported but do not set the level: with "
        "many autocorrelated samples they flag differences far below any tolerance."
    )


METHOD = (
    "Paper's method (SPSS): Levene's test centred on the mean; one-way ANOVA; Kruskal–Wallis H "
    "with tie correction; pairwise comparisons of mean ranks (Dunn, tie-corrected standard error, "
    "two-sided normal p) with Bonferroni adjustment (p × number of pairs, capped at 1); "
    "deviation from the criterion as SD (n − 1) of the time-aligned difference of each run "
    "and the baseline run (the criterion's Test 1). Each configuration's group is its first "
    "run. "
    "Beyond the paper: epsilon-squared for H, Vargha–Delaney A per pair, RMSE and NRMSE "
    "(RMSE / baseline range), best-aligning lag by cross-correlation, a t test of the mean "
    "difference on the effective sample size (Geyer initial positive sequence) with a seeded "
    "moving-block bootstrap as cross-check, equivalence against the tolerance, and the noise "
    "floor from repeated baseline runs."
)
CORRECTION = "Bonferroni (Adj. Sig. = min(1, Sig. × number of pairs))"


@dataclass(frozen=True)
class RunInfo:
    """What the report says about one input run."""

    run_id: str
    config: str
    criterion: str
    cycle: str
    status: str
    samples: int
    role: str
    """``baseline``, ``group`` (its configuration's sample), ``repeat`` or ``baseline repeat``."""
    path: str


@dataclass(frozen=True)
class ConfigDeviation:
    """One configuration against the baseline, for one signal."""

    config: str
    run_id: str
    errors: ErrorMetrics
    lag: LagResult
    mean_test: MeanDiffTest
    vd_a: float
    """Vargha–Delaney A of this configuration over the baseline (0.5: no shift)."""
    adj_sig: float
    """Adj. Sig. of the pair (baseline, this configuration)."""
    repeat_sd: tuple[float, ...]
    """Deviation SD of every run of this configuration (Test 1, 2, ...)."""
    equivalent: bool
    level: Level
    reason: str

    @property
    def mean_repeat_sd(self) -> float:
        return float(np.mean(self.repeat_sd))


@dataclass(frozen=True)
class SignalResult:
    """Everything computed for one signal."""

    signal: str
    unit: str
    tolerance: float
    labels: tuple[str, ...]
    """Configurations in group order (baseline's first)."""
    run_ids: tuple[str, ...]
    levene: LeveneResult
    anova: AnovaResult
    kruskal: KruskalResult
    pairs: tuple[PairwiseRow, ...]
    boxes: tuple[BoxSummary, ...]
    deviations: tuple[ConfigDeviation, ...]
    noise_floor_rmse: float | None
    """Largest RMSE of a repeated baseline run against the baseline; ``None`` without repeats."""
    noise_floor_runs: int


@dataclass(frozen=True)
class ComparisonReport:
    """A whole comparison: inputs, method, rule, results and what weakens them."""

    runs: tuple[RunInfo, ...]
    baseline: RunInfo
    signals: tuple[str, ...]
    alpha: float
    seed: int
    tolerances: dict[str, float]
    decision_rule: str
    results: dict[str, SignalResult]
    weaknesses: tuple[str, ...]
    method: str = METHOD
    correction: str = CORRECTION
    samples: int = 0
    dt_s: float = 0.01
    roundtrip: tuple[RoundtripRow, ...] = ()
    """Table 9 per configuration of the compared runs."""

    def levels(self) -> dict[str, dict[str, Level]]:
        """signal → configuration → transparency level (the Figure 18 matrix)."""
        return {s: {d.config: d.level for d in r.deviations} for s, r in self.results.items()}

    def scalars(self) -> dict[str, float]:
        """Flat ``signal/config/metric`` → number, for logging (e.g. into a Rerun recording)."""
        out: dict[str, float] = {}
        rank = {"low": 0.0, "middle": 1.0, "high": 2.0}
        for s, r in self.results.items():
            out[f"{s}/kruskal_h"] = r.kruskal.statistic
            out[f"{s}/kruskal_p"] = r.kruskal.pvalue
            out[f"{s}/epsilon_squared"] = r.kruskal.epsilon_squared
            out[f"{s}/levene_f"] = r.levene.statistic
            out[f"{s}/levene_p"] = r.levene.pvalue
            for d in r.deviations:
                p = f"{s}/{d.config}"
                out[f"{p}/deviation_sd"] = d.errors.sd_diff
                out[f"{p}/rmse"] = d.errors.rmse
                if d.errors.nrmse is not None:
                    out[f"{p}/nrmse"] = d.errors.nrmse
                out[f"{p}/lag_s"] = d.lag.lag_s
                out[f"{p}/p_autocorr"] = d.mean_test.pvalue
                out[f"{p}/n_eff"] = d.mean_test.n_eff
                out[f"{p}/vd_a"] = d.vd_a
                out[f"{p}/adj_sig"] = d.adj_sig
                out[f"{p}/level"] = rank[d.level]
        return out

    def bars(self) -> dict[str, dict[str, float]]:
        """``signal/metric`` → configuration → value: ready for bar charts (level: 0/1/2)."""
        rank = {"low": 0.0, "middle": 1.0, "high": 2.0}
        out: dict[str, dict[str, float]] = {}
        for s, r in self.results.items():
            out[f"{s}/level"] = {d.config: rank[d.level] for d in r.deviations}
            out[f"{s}/rmse"] = {d.config: d.errors.rmse for d in r.deviations}
            out[f"{s}/deviation_sd"] = {d.config: d.errors.sd_diff for d in r.deviations}
            out[f"{s}/lag_s"] = {d.config: d.lag.lag_s for d in r.deviations}
        return out

    @property
    def verdict(self) -> str:
        """One line: the transparency level per signal and configuration."""
        parts = []
        for s, r in self.results.items():
            levels = ", ".join(f"{d.config} {d.level}" for d in r.deviations)
            parts.append(f"{s}: {levels}")
        return f"Verdict vs {self.baseline.config} ({self.baseline.run_id}): " + "; ".join(parts)

    def to_markdown(self) -> str:
        from analysis.report import render

        return render(self, "md")

    @property
    def tables(self) -> dict[str, pd.DataFrame]:
        """The main tables as DataFrames (for a UI): levels, per-signal pairs and errors."""
        out = {
            "Transparency levels": pd.DataFrame(self.levels()).T.rename_axis("signal"),
        }
        for s, r in self.results.items():
            out[f"{s}: against the baseline"] = pd.DataFrame(
                [
                    {
                        "config": d.config,
                        "level": d.level,
                        f"rmse ({r.unit})": d.errors.rmse,
                        "nrmse": d.errors.nrmse,
                        "lag (s)": d.lag.lag_s,
                        f"deviation sd ({r.unit})": d.errors.sd_diff,
                        "p (autocorr.)": d.mean_test.pvalue,
                        "Adj. Sig.": d.adj_sig,
                        "VD A": d.vd_a,
                    }
                    for d in r.deviations
                ]
            )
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

    def summary_text(self) -> str:
        """A few lines a reviewer reads first."""
        lines = [
            f"Transparency against baseline {self.baseline.run_id} ({self.baseline.config}), "
            f"{len(self.runs)} runs, alpha {self.alpha:g}."
        ]
        for s, r in self.results.items():
            verdicts = ", ".join(f"{d.config} {d.level}" for d in r.deviations)
            lines.append(
                f"{s}: {verdicts} (KW H={r.kruskal.statistic:.3f}, p={r.kruskal.pvalue:.3g})"
            )
        lines.extend(f"weakness: {w}" for w in self.weaknesses)
        return "\n".join(lines)


def _meta_name(meta: dict[str, object], key: str) -> str:
    v = meta.get(key)
    if isinstance(v, dict):
        return str(v.get("name", "?"))
    return str(v) if v is not None else "?"


def _criterion(run: StoredRun) -> str:
    cfg = run.meta.get("config")
    if isinstance(cfg, dict) and cfg.get("criterion"):
        return str(cfg["criterion"])
    return "?"


def _run_weaknesses(run: StoredRun) -> list[str]:
    """Aborted runs, lost or late packets, loop overruns: said per run."""
    tag = f"run {run.run_id} ({run.config})"
    out = []
    if run.status != "complete":
        reason = run.meta.get("reason") or run.meta.get("abort_reason") or "no reason recorded"
        out.append(f"{tag} is {run.status}: {reason}")
    link = run.meta.get("link")
    lost = late = None
    if isinstance(link, dict) and "lost" in link:  # the link summary of link/record.py
        lost, late = link.get("lost"), link.get("late")
    elif run.has("link"):
        table = run.link
        if "lost" in table.columns:
            lost = int(table["lost"].sum())
        if "late" in table.columns:
            late = int(table["late"].sum())
    if lost:
        out.append(f"{tag}: {lost} packets lost")
    if late:
        out.append(f"{tag}: {late} packets late")
    health = run.meta.get("health")
    overruns = None
    if isinstance(health, dict) and health:
        # link/summary.py: one summary per node, each with its "overruns".
        per_node = [v.get("overruns") for v in health.values() if isinstance(v, dict)]
        if any(isinstance(v, int) for v in per_node):
            overruns = sum(v for v in per_node if isinstance(v, int))
    if overruns is None and run.has("health"):
        table = run.health
        for col in ("overrun", "overruns"):
            if col in table.columns:
                overruns = int(table[col].sum())
    if overruns:
        out.append(f"{tag}: {overruns} loop overruns (real time not kept)")
    return out


def _setting_differences(baseline: StoredRun, others: Sequence[StoredRun]) -> list[str]:
    """Runs that differ from the baseline in preset or time mode: said, not refused."""
    out = []
    for key in ("preset", "mode"):
        base = _meta_name(baseline.meta, key)
        for r in others:
            v = _meta_name(r.meta, key)
            if v != base:
                out.append(f"run {r.run_id} ({r.config}) has {key} {v!r}, the baseline {base!r}")
    return out


def _read_signal_table(run: StoredRun, columns: list[str]) -> pd.DataFrame:
    """Only the columns needed (a real run has two dozen); errors name the run and file."""
    if "signals" in run._tables:  # already read by someone: use it
        frame = run.signals
    else:
        path = run.path / SIGNALS
        if not path.exists():
            raise RunStoreError(f"run {run.run_id}: {SIGNALS} is missing")
        try:
            names = pq.read_schema(path).names
            want = [c for c in columns if c in names]
            frame = pq.read_table(path, columns=want).to_pandas()
        except Exception as err:  # pyarrow raises several unrelated types
            first = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise RunStoreError(f"run {run.run_id}: {SIGNALS} is corrupt: {first}") from err
    return frame


def _load_signals(
    run: StoredRun, signals: Sequence[str]
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    frame = _read_signal_table(run, ["time_s", *signals])
    if "time_s" not in frame.columns:
        raise AnalysisError(f"run {run.run_id}: signals.parquet has no time_s column")
    missing = [s for s in signals if s not in frame.columns]
    if missing:
        raise AnalysisError(f"run {run.run_id} has no signal {missing[0]!r}")
    out = {}
    for s in signals:
        arr = frame[s].to_numpy(dtype=np.float64)
        if not np.all(np.isfinite(arr)):
            raise AnalysisError(f"run {run.run_id}: signal {s!r} has NaN or infinite values")
        out[s] = arr
    return frame["time_s"].to_numpy(dtype=np.float64), out


def _level(
    err: ErrorMetrics,
    lag: LagResult,
    *,
    equivalent: bool,
    tol: float,
    floor: float | None,
    f: float,
) -> tuple[Level, str]:
    if err.rmse <= tol and equivalent:
        return "high", f"RMSE {err.rmse:.4g} ≤ τ {tol:g} and mean difference equivalent to 0"
    if floor is not None and err.rmse <= floor:
        return "high", f"RMSE {err.rmse:.4g} within the baseline's noise floor {floor:.4g}"
    if err.rmse <= f * tol:
        return "middle", f"RMSE {err.rmse:.4g} ≤ {f:g}τ = {f * tol:g}"
    if lag.rmse_aligned <= tol:
        return "middle", (
            f"RMSE {lag.rmse_aligned:.4g} ≤ τ after shifting by {lag.lag_s:g} s (mostly delay)"
        )
    return "low", f"RMSE {err.rmse:.4g} > {f:g}τ = {f * tol:g}"


def compare_paths(
    refs: Sequence[str | Path], baseline: str | Path, runs_dir: Path | None = None, **kw: Any
) -> ComparisonReport:
    """``compare_runs`` from run folders or run ids (what the CLI and the TUI have in hand)."""
    base = load_run(baseline, runs_dir)
    runs = [load_run(r, runs_dir) for r in refs]
    # The same folder named as a run and as the baseline is one run, not two.
    runs = [r for r in runs if r.path.resolve() != base.path.resolve()]
    return compare_runs(runs, base, **kw)


def compare_runs(
    runs: Sequence[StoredRun],
    baseline: StoredRun,
    *,
    signals: Sequence[str] | None = None,
    alpha: float = 0.05,
    tolerances: Tolerances | None = None,
    seed: int = 0,
    truncate: bool = False,
    bootstrap_reps: int = 500,
) -> ComparisonReport:
    """Compare ``runs`` (the baseline is added if absent) with ``baseline``, per signal."""
    if not 0 < alpha < 0.5:
        raise AnalysisError(f"alpha must be in (0, 0.5), got {alpha}")
    tol = tolerances or load_tolerances()
    sigs = tuple(signals or DEFAULT_SIGNALS)
    if not sigs:
        raise AnalysisError("no signals to compare")
    runs = list(runs)
    if all(r.run_id != baseline.run_id for r in runs):
        runs.insert(0, baseline)
    seen: set[str] = set()
    for r in runs:
        if r.run_id in seen:
            raise AnalysisError(f"run {r.run_id} is given twice")
        seen.add(r.run_id)

    base_cycle = _meta_name(baseline.meta, "cycle")
    for r in runs:
        cycle = _meta_name(r.meta, "cycle")
        if cycle != base_cycle:
            raise AnalysisError(
                f"run {r.run_id} drove cycle {cycle!r} but baseline {baseline.run_id} drove "
                f"{base_cycle!r}: not comparable"
            )
        crit = _criterion(r)
        if r.config != baseline.config and crit not in ("?", baseline.config):
            raise AnalysisError(
                f"run {r.run_id} ({r.config}) has criterion {crit}, but baseline "
                f"{baseline.run_id} is {baseline.config}: the baseline is not in its group"
            )

    weaknesses: list[str] = []
    # Configurations in order, the baseline's first; its first run is the baseline itself.
    by_config: dict[str, list[StoredRun]] = {baseline.config: [baseline]}
    others = [r for r in runs if r.run_id != baseline.run_id]
    if not others:
        raise AnalysisError(f"only the baseline {baseline.run_id} is given: nothing to compare")
    if all(r.config == baseline.config for r in others):
        # Reruns of one configuration (another preset, seed, day): each run is its own group.
        for k, r in enumerate(others, start=2):
            by_config[f"{r.config}#{k}"] = [r]
        weaknesses.append(
            f"all runs are configuration {baseline.config}: compared run by run "
            f"({baseline.config} is the baseline, {baseline.config}#2… the others)"
        )
    else:
        for r in others:
            by_config.setdefault(r.config, []).append(r)
    weaknesses.extend(_setting_differences(baseline, others))

    data: dict[str, dict[str, np.ndarray]] = {}
    times: dict[str, np.ndarray] = {}
    for r in runs:
        times[r.run_id], data[r.run_id] = _load_signals(r, sigs)
        weaknesses.extend(_run_weaknesses(r))
    for s in sigs:
        tol.of(s)
    n_base = times[baseline.run_id].size
    lengths = {rid: t.size for rid, t in times.items()}
    n = min(lengths.values())
    if n < 10:
        raise AnalysisError(f"runs have only {n} samples: too short to compare")
    if any(v != n_base for v in lengths.values()):
        odd = next(rid for rid, v in lengths.items() if v != n_base)
        if not truncate:
            raise AnalysisError(
                f"run {odd} has {lengths[odd]} samples but baseline {baseline.run_id} has "
                f"{n_base}: different lengths (use --truncate to compare the common span)"
            )
        weaknesses.append(f"runs differ in length; compared the common first {n} samples")
    t_base = times[baseline.run_id][:n]
    for rid, t in times.items():
        if not np.allclose(t[:n], t_base, rtol=0, atol=1e-6):
            raise AnalysisError(
                f"run {rid}: time_s does not match baseline {baseline.run_id}'s time grid"
            )
    dt = float(np.median(np.diff(t_base))) if n > 1 else 0.01

    labels = tuple(by_config)
    primaries = [by_config[c][0] for c in labels]
    base_repeats = by_config[baseline.config][1:]
    if not base_repeats:
        weaknesses.append(
            f"no repeated {baseline.config} runs: no noise floor for the run-to-run spread"
        )
    max_lag = round(tol.max_lag_s / dt) if dt > 0 else 0

    results: dict[str, SignalResult] = {}
    for si, s in enumerate(sigs):
        arrays = [data[r.run_id][s][:n] for r in primaries]
        ranked = rank_groups(arrays)
        kw = kruskal_from_ranks(ranked)
        pairs = pairwise_comparisons(ranked, list(labels))
        boxes = tuple(box_summary(c, ranked.group_sorted(i)) for i, c in enumerate(labels))
        b = arrays[0]
        spectrum = BaselineSpectrum(b, max_lag)
        floor = None
        if base_repeats:
            floor = max(
                error_metrics(data[r.run_id][s][:n], b, tol.of(s)).rmse for r in base_repeats
            )
        pair_of = {(p.sample1, p.sample2): p for p in pairs}
        devs = []
        tau = tol.of(s)
        for ci, c in enumerate(labels[1:], start=1):
            x = arrays[ci]
            err = error_metrics(x, b, tau)
            lag = best_lag(x, spectrum, dt)
            mt = mean_difference_test(
                x - b, alpha=alpha, reps=bootstrap_reps, seed=seed + 1000 * si + ci
            )
            equivalent = -tau < mt.ci_low and mt.ci_high < tau
            level, reason = _level(
                err, lag, equivalent=equivalent, tol=tau, floor=floor, f=tol.middle_factor
            )
            pr = pair_of[(labels[0], c)]
            repeat_sd = tuple(
                float(np.std(data[r.run_id][s][:n] - b, ddof=1)) for r in by_config[c]
            )
            devs.append(
                ConfigDeviation(
                    config=c,
                    run_id=primaries[ci].run_id,
                    errors=err,
                    lag=lag,
                    mean_test=mt,
                    vd_a=1.0 - pr.vd_a,
                    adj_sig=pr.adj_sig,
                    repeat_sd=repeat_sd,
                    equivalent=equivalent,
                    level=level,
                    reason=reason,
                )
            )
            if mt.note == "few effectively independent samples":
                weaknesses.append(f"{s}, {c}: only {mt.n_eff:.0f} effectively independent samples")
        results[s] = SignalResult(
            signal=s,
            unit=unit_of(s),
            tolerance=tau,
            labels=labels,
            run_ids=tuple(r.run_id for r in primaries),
            levene=levene_mean(arrays),
            anova=anova_oneway(arrays),
            kruskal=kw,
            pairs=tuple(pairs),
            boxes=boxes,
            deviations=tuple(devs),
            noise_floor_rmse=floor,
            noise_floor_runs=len(base_repeats),
        )

    infos = []
    primary_ids = {r.run_id for r in primaries}
    for r in runs:
        if r.run_id == baseline.run_id:
            role = "baseline"
        elif r.run_id in primary_ids:
            role = "group"
        else:
            role = "baseline repeat" if r.config == baseline.config else "repeat"
        infos.append(
            RunInfo(
                run_id=r.run_id,
                config=r.config,
                criterion=_criterion(r),
                cycle=_meta_name(r.meta, "cycle"),
                status=r.status,
                samples=lengths[r.run_id],
                role=role,
                path=str(r.path),
            )
        )
    base_info = next(i for i in infos if i.role == "baseline")
    return ComparisonReport(
        runs=tuple(infos),
        baseline=base_info,
        signals=sigs,
        alpha=alpha,
        seed=seed,
        tolerances={s: tol.of(s) for s in sigs},
        decision_rule=decision_rule(tol, alpha),
        results=results,
        weaknesses=tuple(dict.fromkeys(weaknesses)),
        roundtrip=tuple(roundtrip_row(c, rs) for c, rs in by_config.items()),
        samples=n,
        dt_s=dt if math.isfinite(dt) else 0.01,
    )
