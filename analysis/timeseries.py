"""Time-aligned comparison of a run's trace with the baseline's trace.

The samples of a run are a time series, not independent draws: at 100 Hz a vehicle speed
sample says almost nothing its neighbour did not. So besides the distribution tests this module
measures what an engineer means by "the same test": the pointwise error (RMSE, NRMSE), the
delay that best aligns the traces (a network delay shifts a trace), and a significance of the
mean difference that accounts for autocorrelation (effective sample size after Geyer 1992,
and a seeded moving-block bootstrap, Künsch 1989).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import fft as sfft
from scipy import stats as sps


@dataclass(frozen=True)
class ErrorMetrics:
    """Pointwise error of a run against the baseline, in the signal's unit."""

    mean_diff: float
    """Mean of run − baseline."""
    sd_diff: float
    """Standard deviation (n − 1) of run − baseline: the paper's Tables 10–13."""
    rmse: float
    nrmse: float | None
    """RMSE / (max − min of the baseline); ``None`` if the baseline is constant."""
    within_band: float
    """Share of samples with |run − baseline| ≤ tolerance (0..1)."""


def error_metrics(x: np.ndarray, b: np.ndarray, tolerance: float) -> ErrorMetrics:
    d = x - b
    rmse = float(np.sqrt(np.mean(d * d)))
    span = float(b.max() - b.min())
    sd = float(d.std(ddof=1)) if d.size > 1 else 0.0
    return ErrorMetrics(
        mean_diff=float(d.mean()),
        sd_diff=sd,
        rmse=rmse,
        nrmse=rmse / span if span > 0 else None,
        within_band=float(np.mean(np.abs(d) <= tolerance)),
    )


@dataclass(frozen=True)
class LagResult:
    """Best-aligning shift of the run against the baseline."""

    lag_samples: int
    """Positive: the run lags behind the baseline (run(t) ≈ baseline(t − lag))."""
    lag_s: float
    correlation: float
    """Pearson correlation of the overlapping parts at that lag (NaN-free; 0 if constant)."""
    rmse_aligned: float
    """RMSE over the overlap after the shift, in the signal's unit."""


class BaselineSpectrum:
    """The baseline's FFT and running sums, computed once and reused for every run."""

    def __init__(self, b: np.ndarray, max_lag: int) -> None:
        self.b = b
        self.max_lag = max(0, min(max_lag, b.size - 2))
        self.nfft = sfft.next_fast_len(b.size + self.max_lag, real=True)
        self.mean = float(b.mean())
        bc = b - self.mean
        self.spec = sfft.rfft(bc, self.nfft)
        self.cum = np.concatenate(([0.0], np.cumsum(bc)))
        self.cum2 = np.concatenate(([0.0], np.cumsum(bc * bc)))


def best_lag(x: np.ndarray, base: BaselineSpectrum, dt: float) -> LagResult:
    """Lag in ±max_lag maximising the Pearson correlation of the overlapping parts.

    The raw cross-correlation (FFT, O(n log n)) is normalised per lag with the overlap's own
    means and variances (running sums): a drive-cycle trace is not stationary, and the raw
    product sum would prefer the lag that best lines up the trend, not the detail.
    """
    n, m = x.size, base.max_lag
    # Centre both on the baseline's mean: one offset keeps the sums small, local means fix it.
    xc = x - base.mean
    cc = sfft.irfft(sfft.rfft(xc, base.nfft) * np.conj(base.spec), base.nfft)
    lags = np.arange(-m, m + 1)
    sxy = np.concatenate((cc[base.nfft - m :], cc[: m + 1])) if m > 0 else cc[:1]
    cx = np.concatenate(([0.0], np.cumsum(xc)))
    cx2 = np.concatenate(([0.0], np.cumsum(xc * xc)))
    cb, cb2 = base.cum, base.cum2
    # lag k ≥ 0 pairs x[k:] with b[:n-k]; k < 0 pairs x[:n+k] with b[-k:].
    k = lags
    x_lo = np.where(k >= 0, k, 0)
    x_hi = np.where(k >= 0, n, n + k)
    b_lo = np.where(k >= 0, 0, -k)
    b_hi = np.where(k >= 0, n - k, n)
    cnt = (n - np.abs(k)).astype(np.float64)
    sx, sx2 = cx[x_hi] - cx[x_lo], cx2[x_hi] - cx2[x_lo]
    sb, sb2 = cb[b_hi] - cb[b_lo], cb2[b_hi] - cb2[b_lo]
    cov = sxy - sx * sb / cnt
    var = np.clip(sx2 - sx * sx / cnt, 0, None) * np.clip(sb2 - sb * sb / cnt, 0, None)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(var > 0, cov / np.sqrt(var), 0.0)
    # Ties (e.g. constant traces) resolve to the smallest |lag|.
    order = np.argsort(np.abs(lags), kind="stable")
    i = order[int(np.argmax(r[order]))]
    best = int(lags[i])
    if best >= 0:
        xs, bs = x[best:], base.b[: n - best]
    else:
        xs, bs = x[: n + best], base.b[-best:]
    d = xs - bs
    return LagResult(best, round(best * dt, 9), float(r[i]), float(np.sqrt(np.mean(d * d))))


def autocorrelation(d: np.ndarray, max_lag: int | None = None) -> np.ndarray:
    """Sample autocorrelation ρ_0..ρ_L (biased estimator, as used for ESS); ρ_0 = 1.

    Zero padding to ≥ n + L makes the FFT's circular correlation exact for lags ≤ L, so a
    short lag range costs a shorter transform.
    """
    n = d.size
    lag = n - 1 if max_lag is None else max(0, min(max_lag, n - 1))
    dc = d - d.mean()
    nfft = sfft.next_fast_len(n + lag, real=True)
    f = sfft.rfft(dc, nfft)
    acov = sfft.irfft(f * np.conj(f), nfft)[: lag + 1]
    if acov[0] <= 0:
        out = np.zeros(lag + 1)
        out[0] = 1.0
        return out
    return acov / acov[0]


def _geyer_tau(rho: np.ndarray) -> tuple[float, bool]:
    """(1 + 2 Σρ_k by Geyer's initial positive sequence, whether the sequence ended)."""
    m = (rho.size - 1) // 2
    gam = rho[0 : 2 * m : 2] + rho[1 : 2 * m + 1 : 2]
    neg = np.flatnonzero(gam <= 0)
    stop = int(neg[0]) if neg.size else gam.size
    gam = np.minimum.accumulate(gam[:stop])
    return -1.0 + 2.0 * float(gam.sum()), bool(neg.size)


def effective_sample_size(d: np.ndarray) -> float:
    """n / (1 + 2 Σρ_k), the sum truncated by Geyer's initial positive sequence.

    Pairs Γ_m = ρ_{2m} + ρ_{2m+1} are summed while positive (and kept non-increasing), which
    is robust for the smooth, long-memory traces of a drive cycle. The autocorrelation is
    first computed for n/16 lags (ample for 100 Hz traces) and for all lags only if needed.
    """
    n = d.size
    if n < 4:
        return float(n)
    short = max(2048, n // 16)
    rho = autocorrelation(d, short if short < n - 1 else None)
    if not np.any(rho[1:]):
        return float(n)
    tau, ended = _geyer_tau(rho)
    if not ended and rho.size < n:
        tau, _ = _geyer_tau(autocorrelation(d))
    tau = max(tau, 1.0 / n)
    return float(min(n, n / tau))


@dataclass(frozen=True)
class MeanDiffTest:
    """Is the mean of run − baseline zero? With autocorrelation taken into account."""

    mean_diff: float
    n: int
    n_eff: float
    """Effective number of independent samples of the difference series."""
    statistic: float
    """t = mean / (sd / √n_eff)."""
    pvalue: float
    """Two-sided, t distribution with n_eff − 1 degrees of freedom."""
    ci_low: float
    ci_high: float
    """1 − 2α interval of the mean difference from the same t (the TOST interval)."""
    boot_low: float
    boot_high: float
    """Moving-block bootstrap percentile interval at 1 − 2α: a cross-check that needs no model of
    the autocorrelation (liberal when the series holds few blocks)."""
    block_len: int
    note: str = ""


def mean_difference_test(
    d: np.ndarray, *, alpha: float = 0.05, reps: int = 500, seed: int = 0
) -> MeanDiffTest:
    """ESS t test and moving-block bootstrap interval of the mean of ``d``."""
    n = d.size
    mean = float(d.mean())
    sd = float(d.std(ddof=1)) if n > 1 else 0.0
    if sd <= 1e-12 * max(abs(mean), 1e-300) or sd == 0.0:
        if mean == 0.0:
            return MeanDiffTest(
                0.0, n, float(n), 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1, "traces are identical"
            )
        return MeanDiffTest(
            mean,
            n,
            float(n),
            math.copysign(math.inf, mean),
            0.0,
            mean,
            mean,
            mean,
            mean,
            1,
            "difference is a constant offset",
        )
    n_eff = effective_sample_size(d)
    t = mean / (sd / math.sqrt(n_eff))
    df = max(n_eff - 1.0, 1.0)
    p = float(2.0 * sps.t.sf(abs(t), df))
    half = float(sps.t.isf(alpha, df)) * sd / math.sqrt(n_eff)
    # Blocks about twice the integrated autocorrelation time keep the dependence inside a block.
    block = int(min(max(math.ceil(2.0 * n / n_eff), math.ceil(n ** (1 / 3)), 1), max(n // 4, 1)))
    csum = np.concatenate(([0.0], np.cumsum(d)))
    block_means = (csum[block:] - csum[:-block]) / block
    n_blocks = math.ceil(n / block)
    rng = np.random.default_rng(seed)
    starts = rng.integers(0, block_means.size, size=(reps, n_blocks))
    boot = block_means[starts].mean(axis=1)
    lo, hi = np.quantile(boot, [alpha, 1.0 - alpha])
    note = "few effectively independent samples" if n_eff < 30 else ""
    return MeanDiffTest(
        mean, n, n_eff, t, p, mean - half, mean + half, float(lo), float(hi), block, note
    )
