"""Direct coupling (configuration A1): both modules in one process, no network.

The modules exchange coupling signals at 100 Hz exactly as over a link with zero delay, so a
networked run with no delay reproduces this one. Every exchange counts as a packet with a
roundtrip of 0 (Table 9's A1 row).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from sim.coupling import Drivetrain
from sim.cycles import DriveCycle
from sim.errors import XilbenchError
from sim.modules import EXCHANGE_DT, ModuleI, ModuleII
from sim.params import Preset

SIGNALS = ("time_s", *ModuleI.SIGNALS, *ModuleII.SIGNALS, "rtt_s")


def run_direct(
    preset: Preset,
    cycle: DriveCycle,
    duration_s: float,
    *,
    batch: int,
    on_batch: Callable[[int, int, np.ndarray], bool],
    drivetrain: Drivetrain | None = None,
) -> tuple[np.ndarray, ModuleI, ModuleII, str | None]:
    """Run and return (samples × SIGNALS, the modules, fault) — all samples up to a stop.

    ``on_batch(start, stop, data)`` is called after every ``batch`` samples with the rows
    ``start:stop``; it returns False to stop the run there. A drivetrain fault
    (``XilbenchError``) ends the run too: the samples before it are returned with its text,
    and the drivetrain is closed (made safe) in every case.
    """
    n = round(duration_s / EXCHANGE_DT) + 1
    m1 = ModuleI(preset, cycle, duration_s)
    m2 = ModuleII(preset, drivetrain)
    data = np.zeros((n, len(SIGNALS)))
    data[:, 0] = np.arange(n) * EXCHANGE_DT
    i1 = 1 + len(ModuleI.SIGNALS)
    i2 = i1 + len(ModuleII.SIGNALS)
    feedback = m2.feedback()
    done = 0
    fault = None
    try:
        for k in range(n):
            feedback = m2.advance(m1.advance(feedback))
            data[k, 1:i1] = m1.sample()
            data[k, i1:i2] = m2.sample()
            if k + 1 - done == batch or k == n - 1:
                keep_going = on_batch(done, k + 1, data)
                done = k + 1
                if not keep_going:
                    break
    except XilbenchError as err:
        fault = str(err)
    finally:
        m2.drivetrain.close()
    return data[:done], m1, m2, fault
