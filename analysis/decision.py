"""The transparency decision: a level high/middle/low per signal and configuration, and the rule
in the words a report prints (the applied rule and the printed one live side by side here, so
they cannot drift apart)."""

from __future__ import annotations

from typing import Literal

from analysis.timeseries import ErrorMetrics, LagResult, MeanDiffTest
from analysis.tolerances import Tolerances

Level = Literal["high", "middle", "low"]
LEVEL_RANK: dict[Level, float] = {"low": 0.0, "middle": 1.0, "high": 2.0}
"""A level as a number, for scalar logs and bar charts."""


def decision_rule(tol: Tolerances, alpha: float) -> str:
    """The transparency rule in words, exactly as ``transparency_level`` applies it."""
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


def is_equivalent(test: MeanDiffTest, tol: float) -> bool:
    """TOST: the (1 − 2α) interval of the mean difference lies strictly inside ±τ."""
    return -tol < test.ci_low and test.ci_high < tol


def transparency_level(
    err: ErrorMetrics,
    lag: LagResult,
    *,
    equivalent: bool,
    tol: float,
    floor: float | None,
    middle_factor: float,
) -> tuple[Level, str]:
    """The level and the reason in one line, first matching clause of ``decision_rule`` wins."""
    f = middle_factor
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
