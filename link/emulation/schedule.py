"""The accelerated loop's schedule: which received record is usable at which exchange (pure numpy).

A coupling record of exchange s is sent at s·10 ms and arrives at s·10 ms + d(s), d drawn by
the receiver from the seeded link model, so it becomes usable at exchange
``k_min(s) = s + ceil(d(s)/10 ms)``. At exchange k a module uses the newest record (by
sequence) with ``k_min ≤ k``, and the age of what it uses is ``(k − s)·10 ms``. All of it is
known from the draw before the run starts, which is what makes the accelerated loop
deterministic (conservative synchronization).

On an in-order link (``link.emulation.stream``) arrivals never decrease, so a record is never
overtaken;
after a stall several arrive within one exchange and only the newest is used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.units import EXCHANGE_DT, EXCHANGE_NS


def usable_from(delay_ns: np.ndarray) -> np.ndarray:
    """First exchange at which record s (sent at s·10 ms) has arrived: s + ceil(d/10 ms)."""
    s = np.arange(len(delay_ns), dtype=np.int64)
    return s + (delay_ns + EXCHANGE_NS - 1) // EXCHANGE_NS


def newest_usable(k_min: np.ndarray, lost: np.ndarray, n_steps: int) -> np.ndarray:
    """For each exchange k < n_steps: the newest record s with ``k_min[s] ≤ k`` (−1: none)."""
    best = np.full(n_steps, -1, dtype=np.int64)
    s = np.arange(len(k_min), dtype=np.int64)
    ok = ~lost & (k_min < n_steps)
    np.maximum.at(best, k_min[ok], s[ok])
    return np.maximum.accumulate(best)


def overtaken(delay_ns: np.ndarray, lost: np.ndarray) -> np.ndarray:
    """Records that arrive after a newer one (sent at s·10 ms, arriving at s·10 ms + d)."""
    arrival = np.arange(len(delay_ns), dtype=np.int64) * EXCHANGE_NS + delay_ns
    arrival = np.where(lost, np.iinfo(np.int64).max, arrival)
    later_first = np.minimum.accumulate(arrival[::-1])[::-1]  # earliest arrival from s on
    out = np.zeros(len(delay_ns), dtype=bool)
    out[:-1] = arrival[:-1] > later_first[1:]
    return out & ~lost


def data_age_s(needed: np.ndarray) -> np.ndarray:
    """Age of the record each exchange uses [s]: (k − s)·10 ms; NaN before the first arrives."""
    k = np.arange(len(needed), dtype=np.int64)
    return np.where(needed >= 0, (k - needed) * EXCHANGE_DT, np.nan)


@dataclass(frozen=True)
class Schedule:
    """For one receiver: the record each exchange uses, and the records that came out of order."""

    needed: np.ndarray
    """``needed[k]``: the record exchange k uses (−1: none yet, the peer's initial state)."""
    late: np.ndarray
    """Records that arrive after a newer one (overtaken): never on an in-order link."""
    usable: np.ndarray
    """``usable[s]``: the first exchange at which record s has arrived (``usable_from``)."""

    @classmethod
    def build(cls, delay_ns: np.ndarray, lost: np.ndarray, n_steps: int) -> Schedule:
        k_min = usable_from(delay_ns)
        needed = newest_usable(k_min, lost, n_steps)
        late = overtaken(delay_ns, lost) & (k_min < n_steps)
        return cls(needed=needed, late=late, usable=k_min)
