"""Time-aligned errors, lag and the autocorrelation-aware significance."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal as sps_signal
from scipy import stats

from analysis.timeseries import (
    BaselineSpectrum,
    best_lag,
    effective_sample_size,
    error_metrics,
    mean_difference_test,
)


def _ar1(rng: np.random.Generator, n: int, phi: float) -> np.ndarray:
    """Stationary AR(1) with unit innovations, via an IIR filter (fast, exact recursion)."""
    e = rng.standard_normal(n + 200)
    return sps_signal.lfilter([1.0], [1.0, -phi], e)[200:]


def test_autocorrelation_aware_test_keeps_alpha_where_kruskal_does_not() -> None:
    """Two independent AR(1) series with the same law: H0 is true in every replicate."""
    rng = np.random.default_rng(12345)
    reps, n, phi, alpha = 300, 1000, 0.9, 0.05
    kw_rejects = ours_rejects = 0
    for i in range(reps):
        x, y = _ar1(rng, n, phi), _ar1(rng, n, phi)
        kw_rejects += stats.kruskal(x, y).pvalue < alpha
        ours_rejects += mean_difference_test(x - y, alpha=alpha, reps=50, seed=i).pvalue < alpha
    kw_rate, ours_rate = kw_rejects / reps, ours_rejects / reps
    # Plain KW treats 1000 samples as independent; only ~53 effectively are: it rejects a lot.
    assert kw_rate > 0.4
    # ± 2.5 binomial SD around α (SD ≈ 0.013 at 300 reps) plus a small estimation bias.
    assert ours_rate < 0.09, ours_rate
    print(f"false-positive rate: KW {kw_rate:.3f}, autocorrelation-aware {ours_rate:.3f}")


def test_autocorrelation_aware_test_still_detects_a_real_offset() -> None:
    rng = np.random.default_rng(7)
    d = _ar1(rng, 4000, 0.9) + 2.0  # offset of ~0.9 marginal SDs
    assert mean_difference_test(d).pvalue < 1e-3


def test_effective_sample_size() -> None:
    rng = np.random.default_rng(1)
    white = rng.standard_normal(20_000)
    assert effective_sample_size(white) == pytest.approx(20_000, rel=0.1)
    ar = _ar1(rng, 20_000, 0.8)
    # AR(1): n (1 − φ)/(1 + φ) = n/9.
    assert effective_sample_size(ar) == pytest.approx(20_000 / 9, rel=0.25)


def test_identical_and_offset_traces_are_defined() -> None:
    same = mean_difference_test(np.zeros(100))
    assert (same.pvalue, same.note) == (1.0, "traces are identical")
    off = mean_difference_test(np.full(100, 0.5))
    assert off.pvalue == 0.0 and off.ci_low == off.ci_high == 0.5
    assert "constant offset" in off.note


def test_bootstrap_interval_is_seeded() -> None:
    rng = np.random.default_rng(2)
    d = _ar1(rng, 3000, 0.7)
    a = mean_difference_test(d, seed=5)
    b = mean_difference_test(d, seed=5)
    c = mean_difference_test(d, seed=6)
    assert (a.boot_low, a.boot_high) == (b.boot_low, b.boot_high)
    assert (a.boot_low, a.boot_high) != (c.boot_low, c.boot_high)
    assert a.boot_low < a.mean_diff < a.boot_high


@pytest.mark.parametrize("shift", [0, 17, -23, 150])
def test_best_lag_finds_a_delay(shift: int) -> None:
    rng = np.random.default_rng(4)
    base = np.cumsum(rng.standard_normal(6000))  # a non-stationary trace, like a speed
    x = np.roll(base, shift)
    lag = best_lag(x, BaselineSpectrum(base, 300), 0.01)
    assert lag.lag_samples == shift
    assert lag.lag_s == pytest.approx(shift * 0.01)
    assert lag.correlation > 0.99


def test_best_lag_of_constant_traces_is_zero() -> None:
    c = np.full(500, 3.0)
    lag = best_lag(c, BaselineSpectrum(c, 50), 0.01)
    assert (lag.lag_samples, lag.rmse_aligned) == (0, 0.0)


def test_error_metrics_by_hand() -> None:
    b = np.array([0.0, 1.0, 2.0, 3.0])
    x = b + np.array([1.0, -1.0, 1.0, -1.0])
    e = error_metrics(x, b, tolerance=0.5)
    assert (e.mean_diff, e.rmse, e.nrmse, e.within_band) == (0.0, 1.0, 1.0 / 3.0, 0.0)
    assert e.sd_diff == pytest.approx(np.std([1, -1, 1, -1], ddof=1))
    assert error_metrics(x, np.zeros(4), 2.0).nrmse is None  # constant baseline


def test_short_lag_range_gives_the_same_ess_as_all_lags() -> None:
    from analysis.timeseries import _geyer_tau, autocorrelation

    rng = np.random.default_rng(11)
    for d in (_ar1(rng, 50_000, 0.95), np.cumsum(rng.standard_normal(40_000)) * 0.01 +
              np.sin(np.arange(40_000) / 700.0)):  # fmt: skip
        full_tau, _ = _geyer_tau(autocorrelation(d))
        assert effective_sample_size(d) == pytest.approx(d.size / max(full_tau, 1 / d.size))
