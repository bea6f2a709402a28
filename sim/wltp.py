"""WLTP speed-trace check (UN GTR No. 15): the ±2 km/h band within ±1 s, and RMSSE.

The actual speed must lie between the lowest trace point within ±1.0 s minus 2.0 km/h and
the highest trace point within ±1.0 s plus 2.0 km/h. The trace here is the cycle sampled at
the run's 100 Hz (linear between the 1 Hz points). RMSSE is the root mean square of the
speed error over the run.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

BAND_KMH = 2.0
WINDOW_S = 1.0


@dataclass(frozen=True)
class Violation:
    start_s: float
    end_s: float
    worst_kmh: float
    """Largest distance outside the band [km/h], signed: > 0 too fast, < 0 too slow."""


@dataclass(frozen=True)
class TraceCheck:
    violations: list[Violation] = field(default_factory=list)
    violation_time_s: float = 0.0
    rmsse_kmh: float = 0.0
    max_error_kmh: float = 0.0

    @property
    def passed(self) -> bool:
        return not self.violations

    def as_dict(self, limit: int = 50) -> dict[str, object]:
        return {
            "passed": self.passed,
            "violation_count": len(self.violations),
            "violation_time_s": round(self.violation_time_s, 3),
            "rmsse_kmh": self.rmsse_kmh,
            "max_error_kmh": self.max_error_kmh,
            "violations": [
                {"start_s": v.start_s, "end_s": v.end_s, "worst_kmh": round(v.worst_kmh, 3)}
                for v in self.violations[:limit]
            ],
            "violations_listed": min(limit, len(self.violations)),
        }


def band(reference_kmh: np.ndarray, sample_dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) tolerance band around a reference sampled every ``sample_dt`` [km/h]."""
    half = round(WINDOW_S / sample_dt)
    padded = np.pad(reference_kmh, half, mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1)
    return windows.min(axis=1) - BAND_KMH, windows.max(axis=1) + BAND_KMH


def check_trace(time_s: np.ndarray, speed_kmh: np.ndarray, reference_kmh: np.ndarray) -> TraceCheck:
    """Check an actual speed trace against its reference, both on the same uniform times."""
    if len(time_s) < 2:
        return TraceCheck()
    dt = float(time_s[1] - time_s[0])
    lower, upper = band(reference_kmh, dt)
    outside = np.where(speed_kmh > upper, speed_kmh - upper, 0.0)
    outside = np.where(speed_kmh < lower, speed_kmh - lower, outside)
    bad = outside != 0.0
    violations = []
    if bad.any():
        edges = np.flatnonzero(np.diff(np.concatenate(([0], bad.astype(np.int8), [0]))))
        for start, stop in zip(edges[::2], edges[1::2], strict=True):
            seg = outside[start:stop]
            worst = float(seg[np.argmax(np.abs(seg))])
            violations.append(Violation(float(time_s[start]), float(time_s[stop - 1]), worst))
    error = speed_kmh - reference_kmh
    return TraceCheck(
        violations=violations,
        violation_time_s=float(bad.sum() * dt),
        rmsse_kmh=float(np.sqrt(np.mean(error**2))),
        max_error_kmh=float(np.max(np.abs(error))),
    )


class LiveTraceCheck:
    """Finds band violations batch by batch during a run (for the operator's log)."""

    def __init__(self, time_s: np.ndarray, reference_kmh: np.ndarray) -> None:
        dt = float(time_s[1] - time_s[0]) if len(time_s) > 1 else 1.0
        self.time_s = time_s
        self.lower, self.upper = band(reference_kmh, dt)
        self._inside = True

    def update(self, start: int, speed_kmh: np.ndarray) -> list[tuple[float, float]]:
        """Samples ``start..`` of the actual speed; returns (time, km/h outside) per new entry."""
        end = start + len(speed_kmh)
        lo, hi = self.lower[start:end], self.upper[start:end]
        bad = (speed_kmh < lo) | (speed_kmh > hi)
        entries = []
        for i in np.flatnonzero(bad != np.concatenate(([not self._inside], bad[:-1]))):
            if bad[i]:
                off = speed_kmh[i] - (hi[i] if speed_kmh[i] > hi[i] else lo[i])
                entries.append((float(self.time_s[start + i]), float(off)))
        if len(bad):
            self._inside = not bool(bad[-1])
        return entries
