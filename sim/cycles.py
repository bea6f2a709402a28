"""Drive cycles: the shipped WLTC classes and a user's CSV (``time_s,speed_kmh``)."""

from __future__ import annotations

import csv
import hashlib
import io
from collections.abc import Iterator
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from sim.errors import ConfigError
from sim.textfile import decode_text, read_limited
from sim.units import EXCHANGE_DT, KMH_PER_MPS

SHIPPED = {
    "wltc-class1": "wltc_class1.csv",
    "wltc-class2": "wltc_class2.csv",
    "wltc-class3a": "wltc_class3a.csv",
    "wltc-class3b": "wltc_class3b.csv",
}


@dataclass(frozen=True)
class DriveCycle:
    """A speed trace over time."""

    name: str
    source: str
    time_s: np.ndarray
    """Strictly increasing, starting at 0 [s]."""
    speed_mps: np.ndarray
    """Speed at ``time_s`` [m/s], ≥ 0."""

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1])

    @property
    def speed_kmh(self) -> np.ndarray:
        return self.speed_mps * KMH_PER_MPS

    def checksum(self) -> str:
        """sha256 of the samples (float64, little-endian): equal traces, equal checksums."""
        h = hashlib.sha256()
        for arr in (self.time_s, self.speed_mps):
            h.update(np.ascontiguousarray(arr, dtype="<f8").tobytes())
        return h.hexdigest()

    def distance_m(self) -> float:
        """Distance of the trace (trapezoids; the data README's sum of speeds for 1 s steps)."""
        return float(np.trapezoid(self.speed_mps, self.time_s))

    def speed_at(self, t: np.ndarray) -> np.ndarray:
        """Reference speed at times ``t`` (linear between points) [m/s]."""
        return np.interp(t, self.time_s, self.speed_mps)

    def accel_at(self, t: np.ndarray) -> np.ndarray:
        """Reference acceleration at ``t``: the slope of the segment ``t`` falls in [m/s²]."""
        slopes = np.diff(self.speed_mps) / np.diff(self.time_s)
        idx = np.clip(np.searchsorted(self.time_s, t, side="right") - 1, 0, len(slopes) - 1)
        return slopes[idx]


MAX_CYCLE_S = 7200.0
"""Longest cycle accepted [s]: four WLTCs back to back (a range test). A run holds its tables
in memory, about 50 MB of signals per WLTC length; a longer test is a series of runs."""
MAX_CYCLE_ROWS = round(MAX_CYCLE_S / EXCHANGE_DT) + 1
"""Most samples accepted: one per exchange (10 ms) over the longest cycle; the loop reads the
trace only at exchanges, so finer samples carry nothing."""
MAX_CYCLE_BYTES = 64 << 20
"""Largest cycle file read: a row of two full-precision floats is under 50 bytes, so
``MAX_CYCLE_ROWS`` rows fit with room for spaces and CRLF line ends."""


def _shown(value: object) -> str:
    """A piece of the file as an error line shows it: at most 40 characters."""
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:37]}..."


def _parse_csv(source: str, text: str) -> tuple[np.ndarray, np.ndarray]:
    reader = csv.reader(io.StringIO(text))
    try:
        return _parse_rows(source, reader)
    except csv.Error as err:  # a NUL byte, a field past the csv module's limit
        raise ConfigError(f"{source}: line {reader.line_num}: {err}") from err


def _parse_rows(source: str, reader: Iterator[list[str]]) -> tuple[np.ndarray, np.ndarray]:
    header = next(reader, None)
    if header is None or [h.strip() for h in header] != ["time_s", "speed_kmh"]:
        raise ConfigError(f"{source}: header must be 'time_s,speed_kmh', got {_shown(header)}")
    times: list[float] = []
    speeds: list[float] = []
    for lineno, row in enumerate(reader, start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != 2:
            raise ConfigError(f"{source}: line {lineno}: expected 2 columns, got {len(row)}")
        try:
            t, v = float(row[0]), float(row[1])
        except ValueError as err:
            raise ConfigError(f"{source}: line {lineno}: not a number: {_shown(row)}") from err
        if not (np.isfinite(t) and np.isfinite(v)):
            raise ConfigError(f"{source}: line {lineno}: value is not finite")
        if v < 0:
            raise ConfigError(f"{source}: line {lineno}: negative speed {v}")
        if times and t <= times[-1]:
            raise ConfigError(f"{source}: line {lineno}: time {t} is not after {times[-1]}")
        if t > MAX_CYCLE_S:
            raise ConfigError(
                f"{source}: line {lineno}: time {t:g} s is past the longest cycle accepted "
                f"({MAX_CYCLE_S:g} s)"
            )
        if len(times) == MAX_CYCLE_ROWS:
            raise ConfigError(
                f"{source}: more than {MAX_CYCLE_ROWS:,} samples (one per 10 ms exchange "
                f"over {MAX_CYCLE_S:g} s)"
            )
        times.append(t)
        speeds.append(v)
    time_s, speed_mps = np.asarray(times), np.asarray(speeds) / KMH_PER_MPS
    _check_trace(source, time_s, speed_mps)
    return time_s, speed_mps


MAX_SPEED_KMH = 200.0
"""Fastest cycle speed accepted (WLTC class 3b peaks at 131.3 km/h)."""
MAX_ACCEL_MPS2 = 10.0
"""Steepest speed change between two cycle points accepted, about 1 g (WLTC: 1.75 m/s²)."""


def _check_trace(source: str, t: np.ndarray, v: np.ndarray) -> None:
    if len(t) < 2:
        raise ConfigError(f"{source}: a cycle needs at least two points")
    if len(t) > MAX_CYCLE_ROWS or t[-1] > MAX_CYCLE_S:
        raise ConfigError(
            f"{source}: a cycle has at most {MAX_CYCLE_ROWS:,} samples over at most "
            f"{MAX_CYCLE_S:g} s, got {len(t):,} over {t[-1]:g} s"
        )
    if t[0] != 0.0:
        raise ConfigError(f"{source}: the cycle must start at time_s = 0, got {t[0]}")
    too_fast = np.flatnonzero(v * KMH_PER_MPS > MAX_SPEED_KMH)
    if len(too_fast):
        i = int(too_fast[0])
        raise ConfigError(
            f"{source}: speed {v[i] * KMH_PER_MPS:g} km/h at time_s = {t[i]:g} is above "
            f"{MAX_SPEED_KMH:g} km/h"
        )
    accel = np.abs(np.diff(v) / np.diff(t))
    steep = np.flatnonzero(accel > MAX_ACCEL_MPS2)
    if len(steep):
        i = int(steep[0])
        raise ConfigError(
            f"{source}: speed changes by {accel[i]:.3g} m/s² between time_s = {t[i]:g} and "
            f"{t[i + 1]:g} (at most {MAX_ACCEL_MPS2:g} m/s²)"
        )


def cycle_from_samples(
    name: str, source: str, time_s: list[float], speed_mps: list[float]
) -> DriveCycle:
    """A cycle from samples sent by another site (a run plan), checked like a CSV file."""
    where = f"cycle {name}"
    if len(time_s) > MAX_CYCLE_ROWS:  # before numpy copies the lists
        raise ConfigError(f"{where}: more than {MAX_CYCLE_ROWS:,} samples")
    try:
        t = np.asarray(time_s, dtype=np.float64)
        v = np.asarray(speed_mps, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{where}: samples must be numbers") from err
    if t.ndim != 1 or t.shape != v.shape:
        raise ConfigError(f"{where}: time_s and speed_mps must be lists of equal length")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
        raise ConfigError(f"{where}: a value is not finite")
    if np.any(v < 0):
        raise ConfigError(f"{where}: negative speed")
    if np.any(np.diff(t) <= 0):
        raise ConfigError(f"{where}: time_s must increase strictly")
    _check_trace(where, t, v)
    return DriveCycle(name=name, source=source, time_s=t, speed_mps=v)


def load_cycle(ref: str = "wltc-class3b") -> DriveCycle:
    """A shipped cycle by name (``wltc-class1`` .. ``wltc-class3b``) or a CSV file by path."""
    if ref in SHIPPED:
        source = f"sim/cycles/{SHIPPED[ref]}"
        data = resources.files("sim").joinpath("cycles", SHIPPED[ref]).read_bytes()
        name = ref
    else:
        path = Path(ref)
        if path.suffix.lower() != ".csv":
            raise ConfigError(f"unknown cycle {ref!r}; shipped: {', '.join(SHIPPED)}, or a .csv")
        source, name = str(path), path.stem
        data = read_limited(path, MAX_CYCLE_BYTES, "cycle")
    t, v = _parse_csv(source, decode_text(source, data))
    return DriveCycle(name=name, source=source, time_s=t, speed_mps=v)
