"""Calibration of the level's tests on seeded AR(1) pairs: error rates under the null, detection
rates under a true shift and under a delay.

A pair is a baseline b and a run x, two independent stationary AR(1) series with unit
innovations and the same φ: "two runs of one process". Their deviation d = x − b has mean 0
and RMS σ_d = √(2 / (1 − φ²)). Scenarios, each on the same seeded pairs:

* ``null`` — the tolerance τ set to σ_d, the boundary: ``high`` (shown within τ) and ``low``
  (shown above τ) are both errors there, each must stay ≤ α; the mean test's rejections of
  mean = 0 are errors too, and so are the SD interval's misses of σ_d on either side. Beside
  the mean test, the *exact* test on the same pairs: the z test with the true variance of an
  AR(1) mean, what a test that knew Ω would reject. The difference is the estimator's own
  error; the exact test's share is the pairs' luck (at 1000 pairs a 5 % rate has a Monte Carlo
  SD of 0.7 points, so per seed the rates scatter; ``pooled`` adds seeds up).
* ``shift`` — x + 0.5 σ_d: the mean test should reject, and with τ = σ_d (RMS = 1.12 τ) the
  level should be LOW.
* ``delay`` — x = b delayed by ``DELAY_SAMPLES`` (0.4 s at 100 Hz; the mean barely moves): the
  mean test cannot see it; with τ = RMS/1.25 the level should be LOW, with τ = 1.25 RMS HIGH.

Everything is vectorised over pairs and runs ``analysis.intervals`` — the comparison's code.
``benchmarks/calibrate_levels.py`` prints the full table (README); the test suite runs a
smaller seeded version.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import TypeVar

import numpy as np

from analysis.decision import MIN_EPISODES
from analysis.intervals import deviation_intervals

DELAY_SAMPLES = 40
SHIFT = 0.5
"""The true shift, in units of σ_d."""
MARGIN = 1.25
"""τ sits this factor below (LOW expected) or above (HIGH expected) the true RMS."""


def ar1(rng: np.random.Generator, rows: int, n: int, phi: float) -> np.ndarray:
    """Stationary AR(1) series with unit innovations, one per row (exact recursion)."""
    from scipy.signal import lfilter  # only the calibration needs it

    e = rng.standard_normal((rows, n))
    start = rng.standard_normal((rows, 1)) / np.sqrt(1.0 - phi * phi)
    y, _ = lfilter([1.0], [1.0, -phi], e, axis=-1, zi=phi * start)
    return np.asarray(y)


def mean_variance(phi: float, n: int) -> float:
    """Var of the mean of n samples of a stationary AR(1) with unit innovations:
    γ₀ [(1 + φ)/(1 − φ) − 2φ (1 − φⁿ) / (n (1 − φ)²)] / n, γ₀ = 1 / (1 − φ²)."""
    g0 = 1.0 / (1.0 - phi * phi)
    return g0 * ((1.0 + phi) / (1.0 - phi) - 2.0 * phi * (1.0 - phi**n) / (n * (1 - phi) ** 2)) / n


@dataclass(frozen=True)
class Rates:
    """Share of pairs with each outcome (0..1) for one φ."""

    phi: float
    n: int
    pairs: int
    alpha: float
    df_median: float
    null_mean_reject: float
    null_mean_exact: float
    """The exact test's rejections on the same pairs (true variance of the mean, normal)."""
    null_high: float
    """HIGH although RMS = τ (error, ≤ α)."""
    null_low: float
    """LOW although RMS = τ (error, ≤ α)."""
    null_sd_below: float
    """SD interval entirely below the true SD (error, ≤ α)."""
    null_sd_above: float
    shift_mean_reject: float
    shift_low: float
    delay_mean_reject: float
    delay_low: float
    delay_high: float

    def errors(self) -> dict[str, float]:
        """Every rate that is an error rate under its null (each must be ≤ α)."""
        return {
            "mean test": self.null_mean_reject,
            "HIGH at RMS = τ": self.null_high,
            "LOW at RMS = τ": self.null_low,
            "SD interval below σ": self.null_sd_below,
            "SD interval above σ": self.null_sd_above,
        }


def calibrate(
    phi: float, *, n: int = 30_001, pairs: int = 200, alpha: float = 0.05, seed: int = 0,
    chunk: int = 50, shift: bool = True,
) -> Rates:  # fmt: skip
    """All rates for one φ over ``pairs`` seeded pairs (in chunks, to bound memory); without
    ``shift`` its two rates are NaN (the test suite's shorter version)."""
    from scipy.special import ndtri

    rng = np.random.default_rng([seed, round(phi * 1e6)])
    sigma = float(np.sqrt(2.0 / (1.0 - phi * phi)))
    exact_cv = float(ndtri(1.0 - alpha / 2.0)) * np.sqrt(2.0 * mean_variance(phi, n))  # x − b
    delay_rms = float(np.sqrt(2.0 * (1.0 - phi**DELAY_SAMPLES) / (1.0 - phi * phi)))
    counts: dict[str, float] = {}
    dfs: list[np.ndarray] = []

    def add(key: str, hits: np.ndarray) -> None:
        counts[key] = counts.get(key, 0.0) + float(np.sum(hits))

    done = 0
    while done < pairs:
        rows = min(chunk, pairs - done)
        x = ar1(rng, rows, n + DELAY_SAMPLES, phi)
        b = ar1(rng, rows, n + DELAY_SAMPLES, phi)
        null = deviation_intervals(x[:, :n] - b[:, :n], alpha)
        dfs.append(null.df)
        add("null_mean_reject", null.mean_p < alpha)
        add("null_mean_exact", np.abs(null.mean) > exact_cv)
        # MIDDLE for too few independent episodes is never an error (as ``decide`` rules).
        ok = null.episodes >= MIN_EPISODES
        add("null_high", ok & (null.rms_high < sigma))
        add("null_low", ok & (null.rms_low > sigma))
        add("null_sd_below", null.sd_high < sigma)
        add("null_sd_above", null.sd_low > sigma)
        if shift:
            shifted = deviation_intervals(x[:, :n] + SHIFT * sigma - b[:, :n], alpha)
            add("shift_mean_reject", shifted.mean_p < alpha)
            add("shift_low", (shifted.episodes >= MIN_EPISODES) & (shifted.rms_low > sigma))
        # run(t) = baseline(t − L): the run's samples are the baseline's, L samples later.
        base = b[:, DELAY_SAMPLES:]
        late = b[:, :n]
        delayed = deviation_intervals(late - base, alpha)
        add("delay_mean_reject", delayed.mean_p < alpha)
        ok = delayed.episodes >= MIN_EPISODES
        add("delay_low", ok & (delayed.rms_low > delay_rms / MARGIN))
        add("delay_high", ok & (delayed.rms_high < delay_rms * MARGIN))
        done += rows
    rates = {k: v / pairs for k, v in counts.items()}
    rates.setdefault("shift_mean_reject", float("nan"))
    rates.setdefault("shift_low", float("nan"))
    return Rates(
        phi=phi,
        n=n,
        pairs=pairs,
        alpha=alpha,
        df_median=float(np.median(np.concatenate(dfs))),
        **rates,
    )


R = TypeVar("R", "Rates", "FloorRates")


def pooled(runs: list[R]) -> R:
    """Rates of several seeds' runs for one φ as one run over all their pairs (weighted by
    pairs; ν: the median of the runs' medians)."""
    total = sum(r.pairs for r in runs)
    shares: dict[str, float] = {
        f.name: sum(getattr(r, f.name) * r.pairs for r in runs) / total
        for f in fields(runs[0])
        if f.name.startswith(("null_", "shift_", "delay_", "boundary_", "twin_"))
    }
    medians = [r.df_median for r in runs if isinstance(r, Rates)]
    if medians:
        shares["df_median"] = float(np.median(medians))
    return replace(runs[0], **shares, pairs=total)  # type: ignore[arg-type]


def calibration_table(rates: list[Rates]) -> str:
    """The README's Markdown table."""
    head = (
        "| φ | ν (median) | mean test, null | exact test, null | HIGH at RMS = τ | "
        "LOW at RMS = τ | SD CI below σ | SD CI above σ | shift 0.5σ: mean test | shift: LOW | "
        "delay: mean test | delay: LOW (τ = RMS/1.25) | delay: HIGH (τ = 1.25 RMS) |"
    )
    rows = [head, "|" + "---|" * 13]
    for r in rates:
        cells = [
            f"{r.phi:g}",
            f"{r.df_median:.0f}",
            *(
                f"{100 * v:.1f} %"
                for v in (
                    r.null_mean_reject,
                    r.null_mean_exact,
                    r.null_high,
                    r.null_low,
                    r.null_sd_below,
                    r.null_sd_above,
                    r.shift_mean_reject,
                    r.shift_low,
                    r.delay_mean_reject,
                    r.delay_low,
                    r.delay_high,
                )
            ),
        ]
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


@dataclass(frozen=True)
class FloorRates:
    """The noise-floor rule on seeded AR(1) quintuples: a baseline, ``repeats`` repeated
    baseline runs and a run, all independent with the same law (a bench: every run its own
    noise). With the run shifted by c and τ = c, the excess √(RMS² − floor²) is exactly τ."""

    phi: float
    n: int
    pairs: int
    alpha: float
    repeats: int
    boundary_high: float
    """HIGH although the excess is τ (error, ≤ α)."""
    boundary_low: float
    """LOW although the excess is τ (error, ≤ α)."""
    twin_high: float
    """HIGH for an unshifted run (a twin of the baseline's process): the floor's power."""
    twin_low: float
    """LOW for the twin (error: its excess is 0 < τ)."""
    twin_high_without_floor: float
    """HIGH for the twin judged on its raw RMS (what the rule without a floor would say)."""

    def errors(self) -> dict[str, float]:
        return {
            "HIGH at excess = τ": self.boundary_high,
            "LOW at excess = τ": self.boundary_low,
            "LOW for a twin": self.twin_low,
        }


def calibrate_floor(
    phi: float, *, n: int = 30_001, pairs: int = 200, alpha: float = 0.05, seed: int = 0,
    repeats: int = 3, chunk: int = 25,
) -> FloorRates:  # fmt: skip
    """The floor rule's rates for one φ (the shift c = σ_d of two runs of the process)."""
    from analysis.intervals import excess_bounds

    rng = np.random.default_rng([seed, round(phi * 1e6), repeats])
    shift = float(np.sqrt(2.0 / (1.0 - phi * phi)))
    counts = dict.fromkeys(
        ("boundary_high", "boundary_low", "twin_high", "twin_low", "twin_high_without_floor"), 0.0
    )
    done = 0
    while done < pairs:
        rows = min(chunk, pairs - done)
        b = ar1(rng, rows, n, phi)
        x = ar1(rng, rows, n, phi)
        rep = np.stack([ar1(rng, rows, n, phi) for _ in range(repeats)], axis=-1)
        repeat_ms = np.mean((rep - b[..., None]) ** 2, axis=1)  # (rows, repeats)
        del rep
        for name, run in (("boundary", x + shift), ("twin", x)):
            iv = deviation_intervals(run - b, alpha)
            *_, (low, high) = excess_bounds(
                iv.ms, iv.ms_se, iv.ms_df, iv.episodes, repeat_ms, alpha
            )
            ok = iv.episodes >= MIN_EPISODES
            counts[f"{name}_high"] += float(np.sum(ok & (high < shift)))
            counts[f"{name}_low"] += float(np.sum(ok & (low > shift)))
            if name == "twin":
                counts["twin_high_without_floor"] += float(np.sum(ok & (iv.rms_high < shift)))
        done += rows
    return FloorRates(
        phi=phi, n=n, pairs=pairs, alpha=alpha, repeats=repeats,
        **{k: v / pairs for k, v in counts.items()},
    )  # fmt: skip


def floor_table(rates: list[FloorRates]) -> str:
    """The README's table for the noise-floor rule."""
    rows = [
        "| φ | HIGH at excess = τ | LOW at excess = τ | twin: HIGH | twin: LOW | "
        "twin: HIGH without the floor |",
        "|" + "---|" * 6,
    ]
    for r in rates:
        cells = [
            f"{100 * v:.1f} %"
            for v in (
                r.boundary_high,
                r.boundary_low,
                r.twin_high,
                r.twin_low,
                r.twin_high_without_floor,
            )
        ]
        rows.append(f"| {r.phi:g} | " + " | ".join(cells) + " |")
    return "\n".join(rows)
