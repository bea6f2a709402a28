"""Autocorrelation-robust intervals of the deviation trace, and their calibration on seeded AR(1)
pairs (the full table: ``benchmarks/calibrate_levels.py``)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from analysis.calibration import ar1, calibrate, calibrate_floor, mean_variance
from analysis.intervals import (
    BIAS_MAX,
    DeviationIntervals,
    deviation_intervals,
    excess_interval,
    mean_test,
    plugin_bias,
    plugin_df,
)

ALPHA = 0.05


def test_white_noise_uses_many_cosines_and_a_slow_trace_few() -> None:
    assert plugin_df(np.array(0.0), 30_001) == 386  # 0.4 n^(2/3)
    assert 2 <= plugin_df(np.array(0.999), 30_001) <= 6


def test_intervals_of_white_noise_match_the_textbook() -> None:
    rng = np.random.default_rng(3)
    d = rng.standard_normal(20_000) + 0.1
    iv = deviation_intervals(d, ALPHA)
    half = stats.norm.ppf(1 - ALPHA) / np.sqrt(d.size)
    assert float(iv.mean_high - iv.mean_low) == pytest.approx(2 * half * d.std(), rel=0.05)
    assert iv.rms_low < np.sqrt(np.mean(d * d)) < iv.rms_high
    assert iv.sd_low < d.std(ddof=1) < iv.sd_high
    assert iv.df == 294  # 0.4 · 20000^(2/3), the most cosines


def test_identical_and_offset_traces_are_defined() -> None:
    same = mean_test(deviation_intervals(np.zeros(100), ALPHA))
    assert (same.pvalue, same.note) == (1.0, "traces are identical")
    iv = deviation_intervals(np.full(100, 0.5), ALPHA)
    off = mean_test(iv)
    assert off.pvalue == 0.0 and off.ci_low == off.ci_high == 0.5
    assert "constant offset" in off.note
    assert float(iv.rms_low) == float(iv.rms_high) == 0.5  # a deterministic offset is exact


def test_a_slow_trace_gets_a_wide_interval() -> None:
    rng = np.random.default_rng(5)
    fast = deviation_intervals(ar1(rng, 1, 30_001, 0.5)[0], ALPHA)
    slow = deviation_intervals(ar1(rng, 1, 30_001, 0.999)[0], ALPHA)

    def rel(iv: DeviationIntervals) -> float:
        return float((iv.rms_high - iv.rms_low) / np.sqrt(iv.ms))

    assert rel(slow) > 10 * rel(fast)


def test_vectorised_rows_equal_single_series() -> None:
    rng = np.random.default_rng(8)
    d = ar1(rng, 3, 5000, 0.9)
    many = deviation_intervals(d, ALPHA)
    for i in range(3):
        one = deviation_intervals(d[i], ALPHA)
        assert float(one.rms_high) == pytest.approx(float(many.rms_high[i]), rel=1e-12)
        assert float(one.mean_p) == pytest.approx(float(many.mean_p[i]), rel=1e-12)


def test_excess_over_the_noise_floor() -> None:
    ex = excess_interval(4.0, 0.1, 16.0, 3200.0, np.array([1.0, 1.1, 0.9]), ALPHA)
    assert ex.floor_ms == pytest.approx(1.0) and ex.excess_ms == pytest.approx(3.0)
    assert ex.low < np.sqrt(3.0) < ex.high
    none = excess_interval(1.0, 0.1, 16.0, 200.0, np.array([1.0, 1.1, 0.9]), ALPHA)
    assert none.low == 0.0
    # The run's skew carries over: the excess (RMS² − floor²) reaches further up than down.
    assert ex.high**2 - 3.0 > 3.0 - ex.low**2


@pytest.mark.parametrize("phi", [0.9, 0.99, 0.999])
def test_calibration_on_ar1_pairs(phi: float) -> None:
    """200 seeded pairs of n = 30,001: every error rate ≤ 1.5 α (the shift's power is in
    ``benchmarks/calibrate_levels.py``, 1000 pairs)."""
    r = calibrate(phi, pairs=200, seed=0, shift=False)
    for name, rate in r.errors().items():
        assert rate <= 1.5 * ALPHA, (phi, name, rate)
    # The mean test's own error beyond the pairs' luck: within 2 points (4 of 200 pairs) of
    # the exact test (true variance) on the same pairs.
    assert abs(r.null_mean_reject - r.null_mean_exact) <= 0.02, r
    # A delay hardly moves the mean (the mean test cannot see it), but the RMS level does.
    assert r.delay_low >= 0.9 and r.delay_mean_reject <= 1.5 * ALPHA


def test_noise_floor_rule_on_ar1_quintuples() -> None:
    """A baseline, 3 repeats and a run of one process (φ = 0.99, 200 seeded quintuples): with
    the run shifted so that its excess over the floor is exactly τ, HIGH and LOW stay ≤ 1.5 α;
    an unshifted twin is shown within τ (without the floor it would sit at the boundary)."""
    r = calibrate_floor(0.99, pairs=200, seed=0)
    for name, rate in r.errors().items():
        assert rate <= 1.5 * ALPHA, (name, rate)
    assert r.twin_high >= 0.9 and r.twin_high_without_floor <= 1.5 * ALPHA


def test_the_mean_tests_bias_correction_is_the_plugins_and_bounded() -> None:
    """Ω̂ from ν cosines is low by the spectrum's fall over them: ≈ BIAS_MAX where ν is chosen
    freely (the rule's own bound), none for white noise, and never more than BIAS_MAX is
    removed (a smooth trace fits ρ̂ ≈ 1, where the AR(1) ratio would go to 0)."""
    n = 30_001
    rho = np.array([0.0, 0.9, 0.99, 1.0 - 1e-9])
    b = plugin_bias(rho, plugin_df(rho, n), n)
    assert b[0] == 1.0
    assert b[1] == pytest.approx(1.0 - BIAS_MAX, abs=0.002) and b[1] >= 1.0 - BIAS_MAX
    assert b[2] == pytest.approx(1.0 - BIAS_MAX, abs=0.002)
    assert b[3] == 1.0 - BIAS_MAX
    # An AR(1) of φ = 0.9: the corrected variance of the mean is the true one within 1 %
    # (without the correction it comes out 1.3 % low on these series).
    rng = np.random.default_rng(11)
    d = ar1(rng, 200, n, 0.9)
    se = deviation_intervals(d, ALPHA).mean_se
    assert float(np.mean(se * se)) == pytest.approx(mean_variance(0.9, n), rel=0.01)
