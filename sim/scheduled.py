"""Module I and Module II (motor model) coupled through a link schedule, in one compiled call.

Virtual time on an emulated link: the record each module uses at each exchange is known before
the run (``link.emulation.schedule.Schedule.needed``), so both modules can be stepped in one
process, exchange after exchange — Module I's exchange k, then Module II's — without a node
waiting for the other. That order always has the record at hand: Module I's exchange k uses a
feedback record s ≤ k (Module II's exchange s − 1), Module II's a demand record s ≤ k.

The kernel calls the same per-exchange kernels as ``ModuleI.advance_many`` and
``ModuleII.advance_many`` with the same values, so a run is the same to the last bit as the two
node processes' (``tests/link/test_virtual_time.py``). The predictor (``--compensation
predictor``) is ``link.emulation.compensation.predict_block``'s formula, per exchange.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from sim.jit import njit
from sim.kernels import POWER_W, module_i_exchange, module_ii_model_exchange
from sim.units import EXCHANGE_DT

if TYPE_CHECKING:
    from sim.modules import ModuleI, ModuleII


@njit(cache=True)
def _predicted(values: np.ndarray, s: int, k: int, window: int, usable: np.ndarray) -> float:
    """Record s's value extrapolated to exchange k along the slope to record s − window, if
    that one had arrived by k (else held); ``predict_block`` for one exchange."""
    j = s - window
    ok = j >= 0 and usable[max(j, 0)] <= k
    slope = 0.0
    if ok:
        slope = (values[s] - values[j]) / ((s - j) * EXCHANGE_DT)
    age = (k - s) * EXCHANGE_DT
    return values[s] + (age * slope if ok else 0.0)


@njit(cache=True)
def _floored(x: float, floor: float) -> float:
    """``np.where(np.isfinite(x), np.maximum(x, floor), x)`` for one value."""
    if not math.isfinite(x):
        return x
    return x if x >= floor else floor


@njit(cache=True, nogil=True)
def scheduled_exchanges(
    m1_state: tuple,
    m2_state: tuple,
    link: tuple,
    out: tuple,
    window: int,
    start: int,
    stop: int,
) -> None:
    """Exchanges ``start..stop-1`` of both modules on the link's schedule.

    ``m1_state``: (y, ctrl, row, v_ref, v_preview, a_preview, k0, packed) of Module I, whose
    exchange count is k0 at ``start``;
    ``m2_state``: (y, acc, row, packed) of Module II. ``link``: (needed by I, needed by II,
    usable_from of feedback records, usable_from of demand records, feedback values a and b as
    Module I receives them, demand values a and b as Module II receives them, feedback lost,
    demand lost): each module's output is written into the peer's received values unless the
    link drops it (a dropped record is never used). ``out``: (rows I, rows II, received and used
    main value at I, at II). ``window``: the predictor's span in exchanges, 0 for none.
    """
    y1, ctrl, row1, v_ref, v_preview, a_preview, k0, packed1 = m1_state
    y2, acc2, row2, packed2 = m2_state
    need1, need2, use1, use2, fb_a, fb_b, dem_a, dem_b, lost_fb, lost_dem = link
    rows1, rows2, got1, used1, got2, used2 = out
    last = len(v_ref) - 1
    for k in range(start, stop):
        s = need1[k]
        v, p = 0.0, 0.0  # Module II's initial state until its first record is here
        if s >= 0:
            v, p = fb_a[s], fb_b[s]
        got1[k] = v
        if window > 0 and s >= 0:
            v = _floored(_predicted(fb_a, s, k, window, use1), 0.0)
            p = _predicted(fb_b, s, k, window, use1)
        used1[k] = v
        i = min(k0 + k - start, last)
        drive, brake = module_i_exchange(
            y1, ctrl, row1, v_ref[i], v_preview[i], a_preview[i], v, p, packed1
        )
        rows1[k, :] = row1
        if not lost_dem[k]:
            dem_a[k], dem_b[k] = drive, brake
        s = need2[k]
        t, b = 0.0, 0.0  # no torque demanded until Module I's first record is here
        if s >= 0:
            t, b = dem_a[s], dem_b[s]
        got2[k] = t
        if window > 0 and s >= 0:
            t = _predicted(dem_a, s, k, window, use2)
            b = _floored(_predicted(dem_b, s, k, window, use2), 0.0)
        used2[k] = t
        module_ii_model_exchange(y2, acc2, row2, t, b, packed2)
        rows2[k, :] = row2
        if not lost_fb[k + 1]:
            fb_a[k + 1], fb_b[k + 1] = y2[0], acc2[POWER_W]


def exchange_scheduled(
    m1: ModuleI, m2: ModuleII, link: tuple, out: tuple, window: int, start: int, stop: int
) -> None:
    """Exchanges ``start..stop-1`` of ``m1`` and ``m2`` (its motor model) on the schedule
    ``link`` (``scheduled_exchanges``), the rows into ``out``."""
    assert m2.has_model_drivetrain and m1.k == start and m2.k == start
    scheduled_exchanges(
        (m1.y, m1._ctrl, m1._row, m1._v_ref, m1._v_preview, m1._a_preview, m1.k, m1._params),
        (m2.y, m2._acc, m2._row, m2._packed),
        link,
        out,
        window,
        start,
        stop,
    )
    m1.k += stop - start
    m2.k += stop - start
