"""Conservative synchronization in the accelerated loop: which record a module may use when."""

import numpy as np

from link.emulation.schedule import newest_usable, usable_from

MS = 1_000_000


def test_zero_delay_is_lock_step() -> None:
    k_min = usable_from(np.zeros(5, dtype=np.int64))
    assert k_min.tolist() == [0, 1, 2, 3, 4]
    assert newest_usable(k_min, np.zeros(5, bool), 5).tolist() == [0, 1, 2, 3, 4]


def test_fixed_delay_shifts_by_whole_exchanges() -> None:
    k_min = usable_from(np.full(30, 200 * MS, dtype=np.int64))
    need = newest_usable(k_min, np.zeros(30, bool), 30)
    assert need[:20].tolist() == [-1] * 20  # nothing has arrived in the first 0.2 s
    assert need[20:].tolist() == list(range(10))
    # A delay that is not a whole number of exchanges rounds up: never used early.
    assert usable_from(np.array([1, 10 * MS, 10 * MS + 1])).tolist() == [1, 2, 4]


def test_reordered_and_lost_packets_newest_by_sequence_wins() -> None:
    delay = np.array([50, 10, 10, 0, 0], dtype=np.int64) * MS  # record 0 is overtaken
    lost = np.array([False, False, False, True, False])
    k_min = usable_from(delay)
    assert k_min.tolist() == [5, 2, 3, 3, 4]
    need = newest_usable(k_min, lost, 7)
    # record 3 is lost; record 0 arrives at 5 but 4 is newer: it is late and never used
    assert need.tolist() == [-1, -1, 1, 2, 4, 4, 4]
