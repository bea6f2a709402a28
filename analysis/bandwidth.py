"""A data-driven memory scale of a series, for choosing how many cosines its long-run variance
may use: the Politis–White (2004) automatic block length with the correction of Patton,
Politis & White (2009), vectorised over series.

The estimator is exactly the one of ``arch.bootstrap.optimal_block_length`` (a test holds the
two to the same numbers), computed on all series at once from FFT autocovariances instead of
one Python loop per series and lag (which costs ~0.4 s per trace of 30,001 samples: too slow
for a comparison). Its ingredients are a flat-top lag window up to the first run of ``kn``
insignificant autocorrelations,

    Ĝ = Σ_{|k|≤m} h(k/m) |k| γ̂_k,   Ω̂ = Σ_{|k|≤m} h(k/m) γ̂_k,   h(x) = min(1, 2(1 − |x|)),

and the circular block length b = (2 Ĝ² / (4/3 Ω̂²))^{1/3} n^{1/3}. ``Ĝ / Ω̂`` is a memory scale
in samples (1/(1 − φ) for an AR(1)); the level rule reads it off d² itself, the quantity a
mean square averages. The one departure from ``arch``'s defaults is the longest lag searched
(``m_max``): ``arch`` stops at √n + kn (1.8 s of a 100 Hz run), where a slow deviation's d² is
still correlated, so the rule searches up to n / 8.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from analysis.fourier import next_fast_len


def autocovariances(y: np.ndarray, max_lag: int) -> np.ndarray:
    """γ̂_0..γ̂_max_lag of each mean-removed series (divisor n), by one zero-padded FFT."""
    n = y.shape[-1]
    yc = y - y.mean(axis=-1, keepdims=True)
    length = next_fast_len(n + max_lag + 1)
    spec = np.fft.rfft(yc, length, axis=-1)
    acv = np.fft.irfft(spec.real**2 + spec.imag**2, length, axis=-1)[..., : max_lag + 1]
    return np.asarray(acv / n)


def default_m_max(n: int) -> int:
    """``arch``'s longest lag: ⌈√n⌉ + kn."""
    return int(np.ceil(np.sqrt(n))) + max(5, int(np.log10(n)))


@dataclass(frozen=True)
class BlockLength:
    """Per series: the Politis–White ingredients and block lengths."""

    m: np.ndarray
    """Flat-top window length (lags)."""
    g: np.ndarray
    """Ĝ, in units of the series over its largest |value| squared (as Ω̂)."""
    lrv: np.ndarray
    """Ω̂: the flat-top long-run variance (can be ≤ 0 for an oscillating series), of the series
    over its largest |value|: every block length is free of the scale."""
    stationary: np.ndarray
    circular: np.ndarray

    @property
    def memory(self) -> np.ndarray:
        """|Ĝ| / Ω̂ in samples; infinite where Ω̂ ≤ 0 (no usable scale: fewest cosines), and 0
        for a constant series (nothing varies, nothing is remembered)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = np.abs(self.g) / np.where(self.lrv > 0, self.lrv, 1.0)
        flat = (self.lrv == 0) & (self.g == 0)
        return np.where(self.lrv > 0, scale, np.where(flat, 0.0, np.inf))


def _first_quiet_run(abs_acorr: np.ndarray, cv: float, kn: int) -> np.ndarray:
    """Per series: the first s with |ρ̂_s..ρ̂_{s+kn−1}| all < cv, or −1 if none."""
    quiet = (abs_acorr < cv).astype(np.int64)
    c = np.concatenate([np.zeros((*quiet.shape[:-1], 1), np.int64), np.cumsum(quiet, -1)], -1)
    runs = (c[..., kn:] - c[..., :-kn]) == kn  # runs[s]: lags s..s+kn−1 all quiet
    # arch tests the run ending at lag i − 1 for i = kn..m_max: starts s = 0..m_max − kn.
    runs = runs[..., : abs_acorr.shape[-1] - kn]
    found = runs.any(axis=-1)
    return np.where(found, np.argmax(runs, axis=-1), -1)


def block_length(y: np.ndarray, m_max: int | None = None) -> BlockLength:
    """Politis–White–Patton block lengths of each series on the last axis."""
    y = np.asarray(y, dtype=np.float64)
    # On the series over its largest |value|: a diverging run (an unstable loop's 1e76, whose
    # d² is then 1e152) squares and multiplies without overflow, and nothing here has a scale.
    peak = np.max(np.abs(y), axis=-1, keepdims=True) if y.shape[-1] else np.ones((*y.shape[:-1], 1))
    y = y / np.where(np.isfinite(peak) & (peak > 0), peak, 1.0)
    n = y.shape[-1]
    kn = max(5, int(np.log10(n)))
    m_max = default_m_max(n) if m_max is None else max(kn + 1, min(int(m_max), n - 2))
    acv = autocovariances(y, m_max + 1) * n  # cross products Σ e_t e_{t−k}
    # arch's autocorrelation: the cross product over the two partial sums of squares.
    e = y - y.mean(axis=-1, keepdims=True)
    sq = np.cumsum(e * e, axis=-1)
    total = sq[..., -1:]
    i = np.arange(m_max + 1)
    v1 = total - sq[..., i]  # Σ_{t > i} e_t²
    v2 = sq[..., n - i - 2]  # Σ_{t < n − i − 1} e_t²
    with np.errstate(invalid="ignore", divide="ignore"):
        abs_acorr = np.abs(acv[..., : m_max + 1]) / np.sqrt(v1 * v2)
    abs_acorr = np.nan_to_num(abs_acorr, nan=0.0)
    cv = 2.0 * np.sqrt(np.log10(n) / n)
    start = _first_quiet_run(abs_acorr, cv, kn)
    m = np.where(start >= 0, 2 * np.maximum(start, 1), m_max)
    m = np.minimum(m, m_max)
    k = np.arange(1, m_max + 1)
    ratio = k / m[..., None]
    lam = np.where(ratio <= 0.5, 1.0, 2.0 * (1.0 - ratio)) * (k <= m[..., None])
    gam = acv[..., 1 : m_max + 1] / n
    g = np.einsum("...k,...k->...", 2.0 * lam * k, gam)
    lrv = acv[..., 0] / n + np.einsum("...k,...k->...", 2.0 * lam, gam)
    b_max = np.ceil(min(3.0 * np.sqrt(n), n / 3.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        base = 2.0 * g * g / (lrv * lrv)
        b_sb = np.minimum((base / 2.0) ** (1 / 3) * n ** (1 / 3), b_max)
        b_cb = np.minimum((base / (4.0 / 3.0)) ** (1 / 3) * n ** (1 / 3), b_max)
    return BlockLength(m=m, g=g, lrv=lrv, stationary=b_sb, circular=b_cb)
