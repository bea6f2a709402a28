"""The link as the Live view sees it: roundtrip statistics, the roundtrip plot window and link
spikes, from the echoes of a networked run (pure data, no Textual)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

WINDOW_S = 60.0
"""Seconds of history the live plots show."""
SPIKE_MIN_S = 0.05
"""A roundtrip delay counts as a spike above max(3 × median, median + 50 ms)."""


@dataclass
class LogLine:
    level: str
    text: str
    sim_time_s: float


@dataclass
class RttStats:
    current_s: float | None = None
    mean_s: float | None = None
    p99_s: float | None = None
    received: int = 0
    lost: int = 0

    @property
    def loss_pct(self) -> float:
        total = self.received + self.lost
        return 100.0 * self.lost / total if total else 0.0


class RttHistogram:
    """Approximate quantiles of all roundtrip delays so far in constant time per update.

    Log-spaced bins from 1 µs to 100 s, 1.5 % wide: good enough for the spike threshold
    (a median within 1.5 %), not for a figure on screen: a 1.5 % bin at 400 ms is 6 ms wide,
    wider than the spread of a steady link, so a p99 read from it can fall below the mean.
    """

    EDGES = np.geomspace(1e-6, 100.0, 1201)

    def __init__(self) -> None:
        self.counts = np.zeros(len(self.EDGES) + 1, dtype=np.int64)

    def add(self, values: np.ndarray) -> None:
        bins = np.searchsorted(self.EDGES, values, side="right")
        self.counts += np.bincount(bins, minlength=len(self.counts))

    def quantile(self, q: float) -> float | None:
        n = int(self.counts.sum())
        if n == 0:
            return None
        k = int(np.searchsorted(np.cumsum(self.counts), q * n))
        if k == 0:
            return 0.0  # below 1 µs: a direct coupling
        if k >= len(self.EDGES):
            return float(self.EDGES[-1])
        return float(np.sqrt(self.EDGES[k - 1] * self.EDGES[k]))  # the bin's geometric centre


class RttSamples:
    """Exact quantiles of all roundtrip delays so far, as ``numpy.quantile`` (linear) gives
    them and as run.json reports them (``link.record.runjson``).

    New values wait unsorted and are merged into one sorted array only when a quantile is
    read (a few times a second on screen), so an update costs an append, and a read one
    merge of O(n) (memory-bound: about a millisecond for a 30-minute run's 180,001 values).
    """

    def __init__(self) -> None:
        self._sorted = np.empty(0)
        self._pending: list[np.ndarray] = []

    def add(self, values: np.ndarray) -> None:
        self._pending.append(np.asarray(values, dtype=float))

    def __len__(self) -> int:
        return len(self._sorted) + sum(len(p) for p in self._pending)

    def _merge(self) -> np.ndarray:
        if self._pending:
            new = np.sort(np.concatenate(self._pending))
            self._pending = []
            if len(new) * 8 > len(self._sorted):  # many new values: one sort of all is cheaper
                self._sorted = np.sort(np.concatenate([self._sorted, new]), kind="stable")
            else:
                self._sorted = np.insert(self._sorted, np.searchsorted(self._sorted, new), new)
        return self._sorted

    def quantile(self, q: float) -> float | None:
        x = self._merge()
        if not len(x):
            return None
        h = (len(x) - 1) * q
        i = int(np.floor(h))
        j = min(i + 1, len(x) - 1)
        a, b, t = float(x[i]), float(x[j]), h - i
        # numpy's lerp: from the nearer end, so that the result stays within [a, b]
        return a + (b - a) * t if t < 0.5 else b - (b - a) * (1 - t)


@dataclass
class LinkView:
    """Roundtrip statistics over the whole run, the plot window of the echoes, link spikes."""

    rtt: RttStats = field(default_factory=RttStats)
    spikes: int = 0
    window: tuple[np.ndarray, np.ndarray] | None = None
    """Networked runs: (send time, roundtrip) of the echoed packets in the plot window."""
    _hist: RttHistogram = field(default_factory=RttHistogram, repr=False)
    _exact: RttSamples = field(default_factory=RttSamples, repr=False)
    _final: bool = False
    """run.json's statistics arrived: they stand (they count lost packets too)."""
    _sum: float = 0.0
    _in_spike: bool = False

    def summary(self, summary: object) -> None:
        """At the end, the roundtrip statistics of run.json (they also count the packets that
        never came back, which the live stream cannot); the newest live value is kept."""
        if not isinstance(summary, dict):
            return
        self._final = True

        def num(key: str) -> float | None:
            v = summary.get(key)
            return float(v) if isinstance(v, int | float) else None

        self.rtt = RttStats(
            current_s=self.rtt.current_s,
            mean_s=num("mean_s"),
            p99_s=num("p99_s"),
            received=int(num("received") or 0),
            lost=int(num("lost") or 0),
        )

    def stats(self) -> RttStats:
        """The roundtrip statistics, with the exact p99 of every echo so far."""
        if not self._final and len(self._exact):
            self.rtt.p99_s = self._exact.quantile(0.99)
        return self.rtt

    def append_window(self, t: np.ndarray, rtt: np.ndarray) -> None:
        if self.window is not None:
            t = np.concatenate([self.window[0], t])
            rtt = np.concatenate([self.window[1], rtt])
        order = np.argsort(t, kind="stable")  # echoes of several nodes' batches interleave
        t, rtt = t[order], rtt[order]
        keep = t >= t[-1] - WINDOW_S
        self.window = (t[keep], rtt[keep])

    def ingest(
        self, t: np.ndarray, rtt: np.ndarray, lost_flags: np.ndarray | None
    ) -> list[LogLine]:
        """Add roundtrips (NaN or ``lost_flags``: lost); returns a log line per new spike."""
        rtt = np.asarray(rtt, dtype=float)
        lost = ~np.isfinite(rtt)
        if lost_flags is not None:
            lost |= np.asarray(lost_flags) > 0
        got = rtt[~lost]
        self.rtt.lost += int(lost.sum())
        self.rtt.received += len(got)
        if not len(got):
            return []
        self._hist.add(got)
        self._exact.add(got)
        self._sum += float(got.sum())
        self.rtt.current_s = float(got[-1])
        self.rtt.mean_s = self._sum / self.rtt.received
        median = self._hist.quantile(0.5) or 0.0
        threshold = max(3 * median, median + SPIKE_MIN_S)
        over = (rtt > threshold) & ~lost
        starts, self._in_spike = _episode_starts(over, self._in_spike)
        self.spikes += len(starts)
        return [
            LogLine("warning", f"link spike: RTT {1e3 * rtt[k]:.0f} ms", float(t[k]))
            for k in starts
        ]


def _episode_starts(flags: np.ndarray, was_on: bool) -> tuple[list[int], bool]:
    """Indices where ``flags`` turns on (continuing from ``was_on``), and the final state."""
    if not len(flags):
        return [], was_on
    prev = np.concatenate([[was_on], flags[:-1]])
    return [int(k) for k in np.flatnonzero(flags & ~prev)], bool(flags[-1])
