"""The loop's time base and unit conversions: one definition each for every package.

Exchange ``k`` of a run covers [k·EXCHANGE_DT, (k+1)·EXCHANGE_DT); its time is always computed
as ``k * EXCHANGE_DT`` (or ``k * EXCHANGE_NS`` on the wire), never as a running sum.
"""

import math

EXCHANGE_NS = 10_000_000
"""Coupling exchange period [ns] (100 Hz: 180,001 packets for an 1800 s cycle)."""
EXCHANGE_DT = EXCHANGE_NS / 1e9
"""Coupling exchange period [s]."""
MODEL_DT = 0.001
"""Model step [s] (fixed-step ode3, as in the paper)."""
STEPS_PER_EXCHANGE = round(EXCHANGE_DT / MODEL_DT)

KMH_PER_MPS = 3.6
"""km/h in one m/s."""
RPM_PER_RADPS = 60.0 / (2.0 * math.pi)
"""r/min in one rad/s."""


def n_exchanges(duration_s: float) -> int:
    """Exchanges of a run of ``duration_s`` simulated seconds: k = 0 .. n−1, the last at the
    end time (the paper's 180,001 for 1800 s)."""
    return round(duration_s / EXCHANGE_DT) + 1
