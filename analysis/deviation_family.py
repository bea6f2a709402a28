"""Seeded deviation traces of known true RMS (1), for calibrating the level rule on the shapes
a link delay makes, not on one model: bursty (an AR switched on and off), resonant, slowly
oscillating, long-memory and smooth (band-limited) traces, and stationary AR(1)s.

Each generator returns ``rows`` traces of ``n`` samples at 100 Hz whose *ensemble* RMS is
exactly 1 (each run's own RMS scatters around it, as a real run's does).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from analysis.fourier import next_fast_len

HZ = 100.0
Generator = Callable[[np.random.Generator, int, int], np.ndarray]


def _ar1(rng: np.random.Generator, rows: int, n: int, phi: float) -> np.ndarray:
    """Stationary AR(1) with unit variance (exact start)."""
    from scipy.signal import lfilter

    e = rng.standard_normal((rows, n)) * np.sqrt(1.0 - phi * phi)
    y, _ = lfilter([1.0], [1.0, -phi], e, axis=-1, zi=phi * rng.standard_normal((rows, 1)))
    return np.asarray(y)


def ar1(phi: float) -> Generator:
    return lambda rng, rows, n: _ar1(rng, rows, n, phi)


def two_state_gate(
    rng: np.random.Generator, rows: int, n: int, duty: float, on_s: float
) -> np.ndarray:
    """0/1 gate of a stationary two-state Markov process: mean on-spell ``on_s`` seconds, on
    a share ``duty`` of the time (exponential spells, rounded up to whole samples)."""
    on_mean, off_mean = on_s * HZ, on_s * HZ * (1.0 - duty) / duty
    gate = np.zeros((rows, n), dtype=np.float64)
    for r in range(rows):
        state = rng.random() < duty
        t = 0
        # The first spell of a stationary two-state process is exponential too (memoryless).
        while t < n:
            length = int(np.ceil(rng.exponential(on_mean if state else off_mean)))
            if state:
                gate[r, t : t + length] = 1.0
            t += length
            state = not state
    return gate


def gated(duty: float, on_s: float, phi: float = 0.95) -> Generator:
    """An AR(1) (φ) switched on and off by ``two_state_gate``: a deviation that comes in
    bursts and is zero in between."""

    def make(rng: np.random.Generator, rows: int, n: int) -> np.ndarray:
        gate = two_state_gate(rng, rows, n, duty, on_s)
        return gate * _ar1(rng, rows, n, phi) / np.sqrt(duty)

    return make


def resonant(period_s: float = 2.0, radius: float = 0.995) -> Generator:
    """AR(2) with complex poles radius·e^{±iω₀}: a ringing deviation (burn-in 10 decay times)."""
    from scipy.signal import lfilter

    w0 = 2.0 * np.pi / (period_s * HZ)
    p1, p2 = 2.0 * radius * np.cos(w0), -radius * radius
    var = (1.0 - p2) / ((1.0 + p2) * ((1.0 - p2) ** 2 - p1 * p1))
    burn = int(10.0 / (1.0 - radius))

    def make(rng: np.random.Generator, rows: int, n: int) -> np.ndarray:
        e = rng.standard_normal((rows, n + burn))
        y = lfilter([1.0], [1.0, -p1, -p2], e, axis=-1)
        return np.asarray(y[:, burn:] / np.sqrt(var))

    return make


def oscillation(period_s: float = 60.0, share: float = 0.5, phi: float = 0.9) -> Generator:
    """A slow sine of random phase (``share`` of the mean square) plus AR(1) noise."""

    def make(rng: np.random.Generator, rows: int, n: int) -> np.ndarray:
        t = np.arange(n) / HZ
        phase = rng.uniform(0.0, 2.0 * np.pi, (rows, 1))
        wave = np.sqrt(2.0 * share) * np.sin(2.0 * np.pi * t / period_s + phase)
        return wave + np.sqrt(1.0 - share) * _ar1(rng, rows, n, phi)

    return make


def fractional(d: float, taps: int = 1 << 16) -> Generator:
    """Fractionally integrated noise (1 − B)^{−d} ε, its MA(∞) weights ψ_k = ψ_{k−1}(k − 1 + d)/k
    truncated at ``taps`` (longer than any trace: on its span a long-memory process)."""
    k = np.arange(1, taps)
    psi = np.concatenate([[1.0], np.cumprod((k - 1 + d) / k)])
    scale = np.sqrt(np.sum(psi * psi))

    def make(rng: np.random.Generator, rows: int, n: int) -> np.ndarray:
        length = next_fast_len(n + taps)
        e = rng.standard_normal((rows, n + taps))
        y = np.fft.irfft(np.fft.rfft(e, length) * np.fft.rfft(psi, length), length)
        return np.asarray(y[:, taps : taps + n] / scale)

    return make


def smooth(scale_s: float) -> Generator:
    """White noise through a Gaussian filter of SD ``scale_s`` seconds: band-limited, lag-1
    autocorrelation ≈ 1 at 100 Hz whatever the scale (what a delayed smooth signal's deviation
    looks like)."""
    sigma = scale_s * HZ

    def make(rng: np.random.Generator, rows: int, n: int) -> np.ndarray:
        pad = int(8 * sigma)
        length = next_fast_len(n + pad)
        e = rng.standard_normal((rows, length))
        w = np.fft.rfftfreq(length) * 2.0 * np.pi
        gain = np.exp(-0.5 * (w * sigma) ** 2)
        # Circular filtering on a padded span; unit variance: Σ kernel² = mean of gain².
        norm = np.sqrt(np.sum(np.concatenate([gain, gain[1:-1]]) ** 2) / length)
        y = np.fft.irfft(np.fft.rfft(e) * gain, length)[:, :n] / norm
        return np.asarray(y)

    return make


@dataclass(frozen=True)
class Case:
    name: str
    make: Generator


def family() -> list[Case]:
    """The calibration family of ``benchmarks/calibrate_levels.py``."""
    cases = [Case(f"AR(1) φ = {p:g}", ar1(p)) for p in (0.9, 0.99, 0.999)]
    cases += [
        Case(f"gated AR, duty {100 * duty:.0f} %, on {on:g} s", gated(duty, on))
        for duty in (0.05, 0.2, 0.5)
        for on in (0.3, 1.0, 3.0, 10.0)
    ]
    cases += [
        Case("resonant AR(2), 2 s period", resonant()),
        Case("60 s oscillation + AR(1) noise", oscillation()),
        Case("fractional d = 0.3", fractional(0.3)),
        Case("fractional d = 0.4", fractional(0.4)),
    ]
    cases += [Case(f"smooth, scale {s:g} s", smooth(s)) for s in (0.3, 1.0, 5.0)]
    return cases
