"""The accelerated loop's schedule: which received record is usable at which exchange (pure numpy).

A coupling record of exchange s is sent at s·10 ms and arrives at s·10 ms + d(s), d drawn by
the receiver from the seeded link model, so it becomes usable at exchange
``k_min(s) = s + ceil(d(s)/10 ms)``. At exchange k a module uses the newest record (by
sequence) with ``k_min ≤ k``. All of it is known from the draw before the run starts, which is
what makes the accelerated loop deterministic (conservative synchronization).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.units import EXCHANGE_NS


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


@dataclass(frozen=True)
class Schedule:
    """For one receiver: the record each exchange uses, and the records never used."""

    needed: np.ndarray
    """``needed[k]``: the record exchange k uses (−1: none yet, the peer's initial state)."""
    superseded: np.ndarray
    """Records that arrive in time but are never used (a newer one is usable first): late."""

    @classmethod
    def build(cls, delay_ns: np.ndarray, lost: np.ndarray, n_steps: int) -> Schedule:
        k_min = usable_from(delay_ns)
        needed = newest_usable(k_min, lost, n_steps)
        used = np.zeros(len(delay_ns), dtype=bool)
        used[needed[needed >= 0]] = True
        return cls(needed=needed, superseded=~used & ~lost & (k_min < n_steps))
