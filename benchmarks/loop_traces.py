"""The loop's own deviation traces for the level's calibration: every A3 and A4 run in a runs
folder against its A1 run (same cycle and duration), per analysed signal, τ at the ensemble
RMS of each configuration and signal (its runs differ by the link's seed).

Make the runs with, e.g., ``xilbench run A1 --duration 300 --runs-dir DIR`` once and
``xilbench run A3 --duration 300 --seed S --runs-dir DIR`` (and A4) for several seeds.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from analysis.calibration_family import CaseRates, rates_of
from analysis.transparency import DEFAULT_SIGNALS
from store import load_run


def loop_rates(runs_dir: Path, alpha: float) -> list[CaseRates]:
    runs = [load_run(p) for p in sorted(runs_dir.iterdir()) if (p / "run.json").exists()]
    base = next(r for r in runs if r.config == "A1")
    out = []
    for config in ("A3", "A4"):
        mine = [r for r in runs if r.config == config]
        if not mine:
            continue
        for s in DEFAULT_SIGNALS:
            b = base.signals[s].to_numpy()
            n = min(b.size, *(r.signals[s].size for r in mine))
            d = np.stack([r.signals[s].to_numpy()[:n] - b[:n] for r in mine])
            rms = float(np.sqrt(np.mean(d * d)))
            out.append(rates_of(f"{config} − A1, {s} ({len(mine)} seeds)", d, rms, alpha=alpha))
    return out
