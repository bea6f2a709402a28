"""Autocorrelation-robust confidence intervals for the deviation trace d = run − baseline.

The level of a configuration is a decision on the deviation's RMS (and the report gives the
mean and the deviation SD of Tables 10–13 with the same machinery). At 100 Hz the samples of d
are far from independent: a vehicle speed deviation can stay on one side for minutes. So the
sampling variance of a time average is the *long-run* variance Ω = Σ_k γ_k, estimated here with
the equal-weighted cosine estimator (EWC; Müller 2007, Lazarus, Lewis, Stock & Watson 2018):

    Λ_j = √(2/n) Σ_t y_t cos(π j (t − ½) / n),  j = 1..ν,      Ω̂ = (1/ν) Σ_j Λ_j²,

under which √n (ȳ − μ) / √Ω̂ is Student t with ν degrees of freedom (fixed-ν asymptotics). The
bandwidth ν is data-driven, an AR(1) plug-in in the spirit of Andrews (1991): an AR(1) fitted
to d gives the spectrum's curvature at zero, and ν is the largest number of cosines whose
bias on Ω stays within ``BIAS_MAX`` (few cosines for a slow trace, up to 0.4 n^⅔ for a fast
one). For the mean, that bias is then removed rather than tolerated: Ω̂ is divided by its
expectation relative to Ω under the same AR(1) (``plugin_bias``, at most ``BIAS_MAX``).
The mean square (RMS²) is a positive, right-skewed average; its interval is the score-type
one (the standard error in units of the hypothesised value), and its variance the larger of
the EWC estimate on d² and Bartlett's Gaussian form (2/n) Σ_h γ_h² from the whole periodogram
of d: with few cosines the EWC estimate shrinks together with RMS² in a quiet
stretch, which alone makes "shown within τ" too easy (8 % instead of 5 % at φ = 0.999). The
deviation SD's interval is the projection of the RMS and mean intervals (each at α/2):
σ² = RMS² − mean². The error rates are measured in ``analysis.calibration``.

Every function works on the last axis and broadcasts over the leading ones, so the
calibration (``analysis.calibration``) runs the very code a comparison runs, on many seeded
pairs at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import special

from analysis.fourier import cosine_coefficients, sum_squared_autocovariances

BIAS_MAX = 0.02
"""Largest relative bias of Ω̂ the plug-in bandwidth accepts (AR(1) approximation)."""


def nu_max(n: int) -> int:
    """The most cosines used: 0.4 n^⅔ (the recommendation of Lazarus et al. 2018)."""
    return max(2, min(n - 1, int(0.4 * n ** (2.0 / 3.0))))


def lag1_autocorrelation(y: np.ndarray) -> np.ndarray:
    """ρ̂₁ of each series with Kendall's O(1/n) bias correction, clipped to [0, 1)."""
    yc = y - y.mean(axis=-1, keepdims=True)
    den = np.einsum("...i,...i->...", yc, yc)
    num = np.einsum("...i,...i->...", yc[..., 1:], yc[..., :-1])
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
    n = y.shape[-1]
    return np.clip(rho + (1.0 + 3.0 * rho) / n, 0.0, 1.0 - 1e-9)


def plugin_df(rho: np.ndarray, n: int) -> np.ndarray:
    """Degrees of freedom ν (number of cosines) from the AR(1) plug-in ρ.

    For an AR(1), f(ω)/f(0) ≈ 1 − ρ ω² / (1 − ρ)²; averaged over ω_j = π j / n, j ≤ ν, the
    relative bias of Ω̂ is c ν² with c = ρ (π / n)² / (3 (1 − ρ)²). ν = √(BIAS_MAX / c).
    """
    c = rho * (np.pi / n) ** 2 / (3.0 * (1.0 - rho) ** 2)
    with np.errstate(divide="ignore"):
        nu = np.where(c > 0, np.sqrt(BIAS_MAX / np.where(c > 0, c, 1.0)), np.inf)
    return np.clip(np.floor(nu), 2.0, float(nu_max(n)))


def plugin_bias(rho: np.ndarray, nu: np.ndarray, n: int) -> np.ndarray:
    """E[Ω̂] / Ω of the EWC estimate from ν cosines under the plug-in's AR(1) ρ,
    (1/ν) Σ_{j≤ν} f(ω_j) / f(0) with ω_j = π j / n and f(ω) ∝ 1 / (1 − 2ρ cos ω + ρ²),
    but never below 1 − ``BIAS_MAX``.

    A positively autocorrelated trace's spectrum has already fallen at the cosines' frequencies,
    so Ω̂ is low by about the ``BIAS_MAX`` the bandwidth rule accepts (2 % wherever ν is chosen
    freely); the mean test divides Ω̂ by this ratio instead of tolerating the bias (a t test on
    a variance 2 % low rejects ~0.25 points too often). Where ν is forced to its minimum the
    ratio would fall further, but there the AR(1) is no longer trusted: as ρ̂ → 1 the ratio
    goes to 0 (a smooth deviation, such as a delayed vehicle speed, fits ρ̂ ≈ 1 without being
    a random walk), so only the bias the rule accepts is removed.
    """
    rho = np.asarray(rho, dtype=np.float64)
    nu = np.asarray(nu, dtype=np.float64)
    j = np.arange(1, max(2, int(np.max(nu))) + 1)
    r = rho[..., None]
    # 1 − 2ρ cos ω + ρ² = (1 − ρ)² + 4ρ sin²(ω/2), without cancellation at small ω
    ratio = (1.0 - r) ** 2 / ((1.0 - r) ** 2 + 4.0 * r * np.sin(0.5 * np.pi * j / n) ** 2)
    used = j <= nu[..., None]
    mean_ratio = np.einsum("...i,...i->...", ratio, used) / nu
    return np.asarray(np.maximum(mean_ratio, 1.0 - BIAS_MAX))


def ewc_variance(lam: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Ω̂ from the first ν of the coefficients ``lam`` (ν per series)."""
    j = np.arange(1, lam.shape[-1] + 1)
    used = j <= np.asarray(nu)[..., None]
    return np.einsum("...i,...i->...", lam * lam, used) / nu


@dataclass(frozen=True)
class DeviationIntervals:
    """Intervals of the deviation trace's mean, RMS and SD (arrays: one value per series).

    ``*_low`` / ``*_high`` bound the quantity each with one-sided error ≤ α, so together they
    are a (1 − 2α) interval: the one a decision against ±τ at error rate α needs.
    """

    n: int
    df: np.ndarray
    """ν: degrees of freedom of the long-run variance (number of cosines)."""
    rho: np.ndarray
    """The AR(1) plug-in's lag-1 autocorrelation of d."""
    mean: np.ndarray
    mean_se: np.ndarray
    mean_low: np.ndarray
    mean_high: np.ndarray
    mean_t: np.ndarray
    mean_p: np.ndarray
    """Two-sided p of mean = 0 (t with ν degrees of freedom)."""
    ms: np.ndarray
    """Mean square of d (RMS²)."""
    ms_se: np.ndarray
    """Standard error of ``ms`` (long-run variance of d²)."""
    rms_low: np.ndarray
    rms_high: np.ndarray
    sd_low: np.ndarray
    sd_high: np.ndarray


def _ms_bounds(ms: np.ndarray, se: np.ndarray, cv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Score-type bounds of a positive mean: {μ : |m − μ| ≤ cv · μ · se/m}."""
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.where(ms > 0, se / np.where(ms > 0, ms, 1.0), 0.0)
        w = cv * rel
        low = ms / (1.0 + w)
        high = np.where(w < 1.0, ms / np.where(w < 1.0, 1.0 - w, 1.0), np.inf)
    return low, high


def deviation_intervals(d: np.ndarray, alpha: float) -> DeviationIntervals:
    """Mean, RMS and SD intervals of each deviation trace in ``d`` (last axis: time)."""
    d = np.asarray(d, dtype=np.float64)
    n = d.shape[-1]
    rho = lag1_autocorrelation(d)
    nu = plugin_df(rho, n)
    k = int(np.max(nu))
    lam_d = cosine_coefficients(d, k)
    lam_y = cosine_coefficients(d * d, k)
    mean = d.mean(axis=-1)
    ms = np.einsum("...i,...i->...", d, d) / n
    # Rounding in the transforms is ~1e-16 of the trace: below 1e-9 of it, a standard error
    # is zero (a constant offset is known exactly).
    scale = np.sqrt(ms)
    mean_se = np.sqrt(ewc_variance(lam_d, nu) / plugin_bias(rho, nu, n) / n)
    mean_se = np.where(mean_se <= 1e-9 * scale, 0.0, mean_se)
    # Var(RMS²) two ways, the larger kept: EWC on d² (no model, but its ν cosines of d² shrink
    # with the level of d² in a quiet stretch: too small exactly when RMS² is) and the
    # Gaussian form (2/n) Σ_h γ_h² of Bartlett, from the whole periodogram (scale-free,
    # stable), plus the mean's part 4 mean² Var(mean).
    var_gauss = 2.0 * sum_squared_autocovariances(d) / n
    var_gauss += 4.0 * mean * mean * mean_se * mean_se
    ms_se = np.sqrt(np.maximum(ewc_variance(lam_y, nu) / n, var_gauss))
    ms_se = np.where(ms_se <= 1e-9 * ms, 0.0, ms_se)
    t_a = special.stdtrit(nu, 1.0 - alpha)
    t_half = special.stdtrit(nu, 1.0 - alpha / 2.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(mean_se > 0, mean / np.where(mean_se > 0, mean_se, 1.0), 0.0)
        t = np.where((mean_se == 0) & (mean != 0), np.copysign(np.inf, mean), t)
    p = 2.0 * special.stdtr(nu, -np.abs(t))
    rms_low, rms_high = (np.sqrt(b) for b in _ms_bounds(ms, ms_se, t_a))
    # SD: σ² = RMS² − μ², projected from the RMS and mean intervals each at α/2.
    ms_lo2, ms_hi2 = _ms_bounds(ms, ms_se, t_half)
    m_lo2, m_hi2 = mean - t_half * mean_se, mean + t_half * mean_se
    mu2_max = np.maximum(m_lo2 * m_lo2, m_hi2 * m_hi2)
    mu2_min = np.where((m_lo2 <= 0) & (m_hi2 >= 0), 0.0, np.minimum(m_lo2 * m_lo2, m_hi2 * m_hi2))
    sd_low = np.sqrt(np.clip(ms_lo2 - mu2_max, 0.0, None))
    sd_high = np.sqrt(np.clip(ms_hi2 - mu2_min, 0.0, None))
    return DeviationIntervals(
        n=n,
        df=nu,
        rho=rho,
        mean=mean,
        mean_se=mean_se,
        mean_low=mean - t_a * mean_se,
        mean_high=mean + t_a * mean_se,
        mean_t=t,
        mean_p=p,
        ms=ms,
        ms_se=ms_se,
        rms_low=rms_low,
        rms_high=rms_high,
        sd_low=sd_low,
        sd_high=sd_high,
    )


@dataclass(frozen=True)
class ExcessInterval:
    """RMS of the deviation beyond the baseline's own run-to-run deviation (the noise floor):
    √(RMS² − floor²), floor² the mean RMS² of k ≥ 3 repeated baseline runs against it."""

    floor_ms: float
    floor_se: float
    excess_ms: float
    df: float
    low: float
    high: float
    """Bounds of √max(0, RMS² − floor²), each with one-sided error ≤ α."""


def excess_bounds(
    ms: np.ndarray, ms_se: np.ndarray, df: np.ndarray, repeat_ms: np.ndarray, alpha: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Welch–Satterthwaite interval of RMS² − floor², vectorised: the configuration's mean
    square with its long-run standard error, less the repeats' mean (last axis of
    ``repeat_ms``: k ≥ 3 runs) with its between-run standard error.

    Returns (floor², its standard error, RMS² − floor², degrees of freedom, and the bounds of
    √max(0, RMS² − floor²) as a pair) — see ``excess_interval``.
    """
    k = repeat_ms.shape[-1]
    floor = repeat_ms.mean(axis=-1)
    v_f = repeat_ms.var(axis=-1, ddof=1) / k
    v_c = ms_se * ms_se
    v = v_c + v_f
    with np.errstate(invalid="ignore", divide="ignore"):
        den = v_c * v_c / df + v_f * v_f / (k - 1)
        dof = np.where(den > 0, v * v / np.where(den > 0, den, 1.0), df)
    cv = special.stdtrit(dof, 1.0 - alpha)
    e = ms - floor
    half = cv * np.sqrt(v)
    bounds = np.sqrt(np.clip(e - half, 0.0, None)), np.sqrt(np.clip(e + half, 0.0, None))
    return floor, np.sqrt(v_f), e, dof, np.stack(bounds)


def excess_interval(
    ms: float, ms_se: float, df: float, repeat_ms: np.ndarray, alpha: float
) -> ExcessInterval:
    """``excess_bounds`` of one configuration."""
    floor, floor_se, e, dof, (low, high) = excess_bounds(
        np.asarray(ms, float),
        np.asarray(ms_se, float),
        np.asarray(df, float),
        np.asarray(repeat_ms, float),
        alpha,
    )
    return ExcessInterval(
        floor_ms=float(floor),
        floor_se=float(floor_se),
        excess_ms=float(e),
        df=float(dof),
        low=float(low),
        high=float(high),
    )


@dataclass(frozen=True)
class MeanDiffTest:
    """Is the mean of run − baseline zero? t on the long-run variance (secondary to the level:
    a delay hardly moves the mean)."""

    mean_diff: float
    n: int
    df: float
    """ν of the long-run variance."""
    statistic: float
    pvalue: float
    """Two-sided, t with ν degrees of freedom."""
    ci_low: float
    ci_high: float
    """1 − 2α interval of the mean difference."""
    note: str = ""


def mean_test(iv: DeviationIntervals) -> MeanDiffTest:
    """The mean test of a single trace's intervals."""
    mean, se = float(iv.mean), float(iv.mean_se)
    note = ""
    if se == 0.0:
        note = "traces are identical" if mean == 0.0 else "difference is a constant offset"
    return MeanDiffTest(
        mean_diff=mean,
        n=iv.n,
        df=float(iv.df),
        statistic=float(iv.mean_t),
        pvalue=float(iv.mean_p) if se > 0 or mean != 0 else 1.0,
        ci_low=float(iv.mean_low),
        ci_high=float(iv.mean_high),
        note=note,
    )
