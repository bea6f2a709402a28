"""Real-time factor of `xilbench run A1` over the full WLTC class 3b (issue 2's goal: ≥ 300×).

Baseline measured in the same run: the same command with numba's JIT disabled (the models as
plain Python), over a shorter stretch of the cycle. Prints both and their ratio.

    uv run python benchmarks/bench_a1.py [--baseline-duration 60]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def timed_run(runs: Path, *extra: str, env: dict[str, str] | None = None) -> tuple[float, dict]:
    t0 = time.perf_counter()
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "console.cli",
            "run",
            "A1",
            "--quiet",
            "--runs-dir",
            str(runs),
            *extra,
        ],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, **(env or {})},
    )
    wall = time.perf_counter() - t0
    meta = json.loads((Path(out.stdout.strip().splitlines()[-1]) / "run.json").read_text())
    return wall, meta


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline-duration", type=float, default=60.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        runs = Path(tmp)
        wall, meta = timed_run(runs)
        sim_s = meta["simulated_s"]
        _, b_meta = timed_run(
            runs, "--duration", str(args.baseline_duration), env={"NUMBA_DISABLE_JIT": "1"}
        )
    loop_rtf = meta["realtime_factor"]
    cmd_rtf = sim_s / wall
    base_rtf = b_meta["realtime_factor"]
    print(f"A1, WLTC class 3b, {meta['samples']} samples, default preset")
    print(
        f"  whole command : {wall:6.2f} s wall  -> {cmd_rtf:7.1f}x real time "
        "(start-up, Parquet and .rrd included)"
    )
    print(f"  model loop    : {meta['wall_time_s']:6.2f} s wall  -> {loop_rtf:7.1f}x real time")
    print(
        f"  baseline (same models, numba off, {args.baseline_duration:g} s): "
        f"{base_rtf:7.1f}x real time"
    )
    print(f"  ratio compiled / interpreted : {loop_rtf / base_rtf:6.1f}")
    print(f"  ratio whole command / goal 300x : {cmd_rtf / 300:6.2f}")


if __name__ == "__main__":
    main()
