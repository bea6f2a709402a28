"""Roundtrip delay of the exchanged packets, per configuration (Table 9 of the paper).

From each run's ``link.parquet`` (``rtt_s`` per packet, ``lost``/``late`` flags); lost packets
have no roundtrip time and are counted, not averaged.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from store import StoredRun


@dataclass(frozen=True)
class RoundtripRow:
    """One row of Table 9, over all runs of a configuration (seconds)."""

    config: str
    runs: int
    packets: int
    """Packets over all runs (the paper: 180,001 per 1800 s run)."""
    lost: int
    late: int
    min_s: float | None
    max_s: float | None
    mean_s: float | None
    std_s: float | None
    note: str = ""


def roundtrip_row(config: str, runs: Sequence[StoredRun]) -> RoundtripRow:
    """Table 9 over the packets that came back (lost ones have no roundtrip time)."""
    rtts, packets, lost, late, missing = [], 0, 0, 0, 0
    for r in runs:
        if not r.has("link"):
            missing += 1
            continue
        flags = [c for c in ("lost", "late") if c in r.table_columns("link")]
        table = r.arrays("link", ["rtt_s", *flags])  # no rtt_s: one line naming the run
        rtt = np.asarray(table["rtt_s"], dtype=np.float64)
        lost_flags = (
            np.asarray(table["lost"], dtype=bool) if "lost" in table else np.zeros(rtt.size, bool)
        )
        packets += rtt.size
        lost += int(lost_flags.sum())
        late += int(np.sum(table["late"])) if "late" in table else 0
        rtts.append(rtt[~lost_flags & np.isfinite(rtt)])
    ok = np.concatenate(rtts) if rtts else np.empty(0)
    note = f"{missing} run(s) without link.parquet" if missing else ""
    if ok.size == 0:
        return RoundtripRow(
            config,
            len(runs),
            packets,
            lost,
            late,
            None,
            None,
            None,
            None,
            note or "no packet came back",
        )
    return RoundtripRow(
        config=config,
        runs=len(runs),
        packets=packets,
        lost=lost,
        late=late,
        min_s=float(ok.min()),
        max_s=float(ok.max()),
        mean_s=float(ok.mean()),
        std_s=float(ok.std(ddof=1)) if ok.size > 1 else 0.0,
        note=note,
    )
