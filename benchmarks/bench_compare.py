"""Benchmark: the whole transparency comparison of 7 configurations × 180,001 samples × 4 signals.

Goal: at most 2 s. Printed beside the figure: the time of scipy.stats.kruskal alone on
the same data (the one test the paper needs most), measured in the same run, and the ratio.
Run: ``uv run python benchmarks/bench_compare.py``.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy import stats

from analysis.synthetic import write_synthetic_run
from analysis.transparency import DEFAULT_SIGNALS, compare_runs
from store import load_run

N = 180_001
CONFIGS = [(f"A{i + 1}", 0.1 * i, 0.3 * i) for i in range(7)]  # (name, delay s, noise)


def _interleaved_best(fns: list[Callable[[], object]], repeat: int = 5) -> list[float]:
    """Best of ``repeat`` for each, run in turn so that a busy machine slows all alike."""
    best = [float("inf")] * len(fns)
    for _ in range(repeat):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            best[i] = min(best[i], time.perf_counter() - t0)
    return best


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        paths = [
            write_synthetic_run(Path(tmp), f"r{i}-{c}", c, n=N, delay_s=d, noise=z, seed=i)
            for i, (c, d, z) in enumerate(CONFIGS)
        ]
        loaded = [load_run(p) for p in paths]
        for r in loaded:  # read the Parquet once: the in-memory figure is the analysis alone
            _ = r.signals
        arrays = {s: [r.signals[s].to_numpy() for r in loaded] for s in DEFAULT_SIGNALS}

        def analysis_only() -> None:
            compare_runs(loaded[1:], loaded[0])

        def with_loading() -> None:
            runs = [load_run(p) for p in paths]
            compare_runs(runs[1:], runs[0])

        def scipy_kruskal() -> None:
            for s in DEFAULT_SIGNALS:
                stats.kruskal(*arrays[s])

        t_ours, t_load, t_kw = _interleaved_best([analysis_only, with_loading, scipy_kruskal])
    n_pairs = len(CONFIGS) * (len(CONFIGS) - 1) // 2
    print(f"compare_runs, 7 configs x {N:,} samples x 4 signals ({n_pairs} pairs each):")
    print(f"  analysis (data in memory) : {t_ours:6.3f} s   goal <= 2 s: "
          f"{'met' if t_ours <= 2 else 'MISSED'}")  # fmt: skip
    print(f"  incl. reading 7 run folders: {t_load:6.3f} s")
    print(f"  baseline scipy.stats.kruskal alone, same data: {t_kw:6.3f} s")
    print(f"  ratio full comparison / scipy kruskal alone: {t_ours / t_kw:5.2f}")
    print(f"  (numpy {np.__version__})")


if __name__ == "__main__":
    main()
