"""How samples go into a recording: in large chunks into the run's file, thinned and paced to a
live viewer; batches and events as ``send_columns`` on the ``sim_time`` timeline (per-sample
logging is a thousand times slower).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import rerun as rr

from console.overlay import (
    LEVELS,
    Baseline,
    DeviationTracker,
)
from console.rerun.names import TIMELINE
from link.run import SampleBatch
from sim.units import EXCHANGE_DT

if TYPE_CHECKING:
    pass

from console.rerun.names import entity_for, unit_of

FILE_CHUNK_SAMPLES = 6000


"""Samples per entity sent at once into the run's files (60 s of a run's signals)."""


LIVE_SEND_S = 0.5


"""With a viewer: held samples go out to it this often (wall time). An accelerated run makes a
batch every millisecond, and a send per batch made streaming cost four fifths of the run's
speed; each send is some forty ``send_columns`` (~0.5 ms each on the run's thread), and the
web viewer trails the stream by over a second anyway."""


LIVE_RATE_HZ = 20.0
"""A viewer gets each signal at most at 20 Hz of simulated time (every 5th exchange): a 60 s
window is then 1,200 points a series, more than a plot is wide, and a viewer on the run's own
two cores (a browser without a GPU) keeps up; the run's files get every exchange."""
LIVE_MIN_STEP = max(1, round(1 / (LIVE_RATE_HZ * EXCHANGE_DT)))

LIVE_MAX_SAMPLES = 200


"""Per entity and send to a live viewer at most this many samples (800 per second of wall
time): a real-time run's 100 Hz go whole; an accelerated run at 1,000× makes 100,000 a second,
more than a screen shows, and decoding them cost the viewer — on the same cores — most of the
run's speed. The run's files always get every sample."""


OVERLAY_EVERY = 10


"""The baseline overlay goes into the run's file at every 10th exchange (10 Hz of simulated
time): the baseline's trace, the running RMSE (computed over every exchange) and the deviation
of the exchange farthest off in each 0.1 s. At every exchange it cost the run a quarter of its
speed (nine more full-rate entities beside some thirty signals); the baseline has every
exchange in its own run, and ``compare`` uses all of them."""


def every_nth(n: int, at_most: int | None, min_step: int = 1) -> np.ndarray | slice:
    """Which of ``n`` consecutive samples to send so that at most ``at_most`` go, and no more
    than every ``min_step``-th: every k-th, the newest always (all without a limit)."""
    step = max(min_step, math.ceil(n / at_most) if at_most is not None else 1)
    if step <= 1:
        return slice(None)
    return np.arange(n - 1, -1, -step)[::-1]


def worst_of_bins(values: np.ndarray, step: int) -> np.ndarray:
    """For each bin of ``step`` consecutive samples, ending with the newest, the index of the
    one farthest from zero (the first, if all are NaN): a decimated deviation keeps its peaks."""
    n = len(values)
    pad = -n % step
    a = np.abs(np.concatenate([np.full(pad, np.nan), values])).reshape(-1, step)
    j = np.argmax(np.where(np.isnan(a), -1.0, a), axis=1)
    return np.maximum(np.arange(len(a)) * step + j - pad, 0)


class _Held:
    """Batches of one kind (the same columns) held until they are sent as one."""

    def __init__(self) -> None:
        self.batches: list[SampleBatch] = []
        self.samples = 0

    def add(self, batch: SampleBatch) -> None:
        self.batches.append(batch)
        self.samples += len(batch.time_s)

    def take(self) -> tuple[np.ndarray, dict[str, np.ndarray]] | None:
        """What is held as one block (and nothing held any more)."""
        held, self.batches, self.samples = self.batches, [], 0
        if not held:
            return None
        if len(held) == 1:
            return held[0].time_s, held[0].columns
        t = np.concatenate([b.time_s for b in held])
        names = held[0].columns
        return t, {name: np.concatenate([b.columns[name] for b in held]) for name in names}


class _Stream:
    """One destination of a run's recording — its files, or a live viewer — and what is held
    for it, per kind (the signals, each kind of link batch, each derived entity).

    The Table 9 line and the baseline overlay are derived from the signals when these go out,
    in one vectorized pass per chunk, and are held like any other kind: each ``send_columns``
    costs the run's thread about 0.2 ms however few its rows, and the overlay derived and sent
    per batch cost the run a quarter of its speed. Each stream keeps its own
    ``DeviationTracker`` and so its own level events."""

    def __init__(
        self,
        rec: rr.RecordingStream,
        *,
        at_most: int | None,
        overlay_every: int,
        reference: float | None,
        baseline: Baseline | None,
        min_step: int = 1,
        only: frozenset[str] | None = None,
    ) -> None:
        self.rec = rec
        self.at_most = at_most
        self.min_step = min_step
        """A viewer: at most every ``min_step``-th exchange (``LIVE_RATE_HZ``)."""
        self.only = only
        """A viewer: only the signals its views draw (``None``: all, the run's files)."""
        self.overlay_every = overlay_every
        self.reference = reference
        self.baseline = baseline
        self.tracker = DeviationTracker(baseline) if baseline is not None else None
        self.levels: dict[str, str] = {}
        self.signals = _Held()
        self.other: dict[tuple[str, ...], _Held] = {}

    def hold(self, batch: SampleBatch) -> _Held:
        """Hold a batch of any kind but the signals (``signals.add``)."""
        held = self.other.get(key := tuple(batch.columns))
        if held is None:
            held = self.other[key] = _Held()
        held.add(batch)
        return held

    def send_full(self, chunk: int) -> None:
        """Send each kind that holds ``chunk`` samples or more."""
        if self.signals.samples >= chunk:
            self.send_signals()
        for held in self.other.values():
            if held.samples >= chunk:
                self.send_held(held)

    def held_values(self) -> int:
        """Samples × columns held, all kinds."""
        return sum(
            h.samples * len(h.batches[0].columns)
            for h in (self.signals, *self.other.values())
            if h.batches
        )

    def send_all(self) -> None:
        self.send_signals()
        for held in self.other.values():
            self.send_held(held)

    def send_held(self, held: _Held) -> None:
        block = held.take()
        if block is not None:
            t, columns = block
            keep = every_nth(len(t), self.at_most, self.min_step)
            send_batch(self.rec, t[keep], {n: v[keep] for n, v in columns.items()})

    def send_signals(self) -> None:
        """Send the held signals, and hold what is derived from them."""
        block = self.signals.take()
        if block is None:
            return
        t, columns = block
        keep = every_nth(len(t), self.at_most, self.min_step)
        drawn = columns if self.only is None else {n: columns[n] for n in columns if n in self.only}
        send_batch(self.rec, t[keep], {n: v[keep] for n, v in drawn.items()})
        if self.reference is not None:  # with the samples, never ahead of them
            ends = np.array([t[0], t[-1]])
            self.hold(SampleBatch(ends, {"link_table9_mean_s": np.full(2, self.reference)}))
        if self.tracker is not None:
            self._hold_overlay(t, columns)

    def _hold_overlay(self, t: np.ndarray, columns: dict[str, np.ndarray]) -> None:
        """Every ``overlay_every``-th exchange (the newest always; fewer for a viewer) the
        baseline and the running RMSE (of every exchange), the deviation of the exchange
        farthest off in each bin; and an event where a signal's level so far changes."""
        assert self.tracker is not None and self.baseline is not None
        step = max(self.overlay_every, math.ceil(len(t) / (self.at_most or len(t))))
        at = np.arange(len(t) - 1, -1, -step)[::-1]
        k = np.rint(t[at] / EXCHANGE_DT).astype(np.int64)
        inside = (k >= 0) & (k < len(self.baseline))
        if inside.any():
            base = {f"baseline_{n}": v[k[inside]] for n, v in self.baseline.columns.items()}
            self.hold(SampleBatch(t[at][inside], base))
        for name, (dev, rmse) in self.tracker.running(t, columns).items():
            worst = worst_of_bins(dev, step)
            self.hold(SampleBatch(t[worst], {f"deviation_{name}/value": dev[worst]}))
            t_r, r = t[at], rmse[at]
            ok = np.isfinite(r)
            if ok.any():
                self.hold(SampleBatch(t_r[ok], {f"deviation_{name}/rmse": r[ok]}))
            self._level_events(name, t, rmse)

    def _level_events(self, name: str, t: np.ndarray, rmse: np.ndarray) -> None:
        """An event where a signal's level so far changes, judged at every exchange: so the
        run's file and a viewer (which get the samples in other chunks, and thinned) tell
        the same story, event for event."""
        assert self.baseline is not None
        ok = np.isfinite(rmse)
        t_r, r = t[ok], rmse[ok]
        code = self.baseline.level_codes(name, r) if len(r) else None
        if code is None:
            return
        before = LEVELS.index(self.levels[name]) if name in self.levels else -1
        changes = np.flatnonzero(code != np.concatenate([[before], code[:-1]]))
        unit = unit_of(name)
        tau = self.baseline.tolerances[name]
        for i in changes.tolist():
            level = self.levels[name] = LEVELS[code[i]]
            text = (
                f"level so far {name}: {level.upper()} (RMSE {r[i]:.4g} {unit} vs "
                f"τ {tau:.4g} {unit}, against baseline {self.baseline.run_id})"
            )
            send_events(self.rec, [float(t_r[i])], [text], ["info"])


def send_batch(rec: rr.RecordingStream, time_s: np.ndarray, columns: dict[str, np.ndarray]) -> None:
    """Send consecutive samples of several signals, one ``send_columns`` per signal."""
    index = [rr.TimeColumn(TIMELINE, duration=time_s)]
    for name, values in columns.items():
        rec.send_columns(
            entity_for(name),
            indexes=index,
            columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)),
        )


def send_events(
    rec: rr.RecordingStream, times_s: list[float], texts: list[str], levels: list[str]
) -> None:
    rec.send_columns(
        "/events",
        indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(times_s, dtype=np.float64))],
        columns=rr.TextLog.columns(text=texts, level=[lv.upper() for lv in levels]),
    )
