"""The measured gain of delay compensation: A2–A4 and B2/B3 with and without each, side by side.

One command: ``xilbench study A1 A2 A3 A4 B1 B2 B3 --compensation none,predictor,model``
(accelerated, B1–B3 with the software bench in lock step; the whole WLTC class 3b unless
``--duration``; ``--repeat`` runs per configuration and compensation; A1 and B1, the criteria,
run once, plain). It prints, from the study's ``compensation`` rows, per configuration and
signal the deviation SD (Tables 10–13 method) and the level with each compensation and the
ratio to the first, then checks the goal: A4's speed and torque deviation SD halved, no
configuration destabilised (no growing oscillation, see ``analysis.curve.instability``, and no
signal's deviation grown by more than 10 %). ``hold`` is ``none`` (the newest sample, held).

    uv run python benchmarks/compensation_gain.py [--repeat 1] [--duration S]
        [--kinds none predictor model] [--configs A2 A3 A4 B2 B3] [--out DIR]
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

SIGNALS = ("vehicle_speed_mps", "fc_power_w", "battery_power_w", "motor_torque_nm")
CONFIGS = ("A2", "A3", "A4", "B2", "B3")


def study(
    kinds: list[str], configs: list[str], repeat: int, duration: float | None, out: Path
) -> Path:
    cmd = [sys.executable, "-m", "console.cli", "study", *configs, "--repeat", str(repeat)]
    cmd += ["--compensation", ",".join(kinds), "--out", str(out), "--no-recording"]
    if duration is not None:
        cmd += ["--duration", str(duration)]
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
    return out / "report"


def read(report: Path) -> tuple[dict, dict]:
    """(config, signal, kind) → deviation SD and → level, from study.csv's compensation rows."""
    sd: dict = {}
    level: dict = {}
    with (report / "study.csv").open() as f:
        for row in csv.DictReader(f):
            if row["section"] != "compensation":
                continue
            metric, _, kind = row["metric"].partition(":")
            key = (row["subject"], row["signal"], kind)
            if metric == "deviation_sd":
                sd[key] = float(row["value"])
            elif metric == "level":
                level[key] = row["value"]
    return sd, level


def unstable(out: Path) -> dict[tuple[str, str], bool]:
    """Per (configuration, compensation): does any run oscillate away from its criterion's?"""
    import numpy as np

    from analysis.curve import instability
    from store import load_run

    runs = [load_run(p) for p in sorted((out / "runs").iterdir()) if p.is_dir()]
    comp = {r.run_id: r.meta["plan"]["compensation"] for r in runs}
    speed = {r.info.config_name: r for r in runs if r.info.config_name in ("A1", "B1")}
    found: dict[tuple[str, str], bool] = defaultdict(bool)
    for r in runs:
        name = r.info.config_name
        if name in speed:
            continue
        base = speed["A1" if name.startswith("A") else "B1"]
        v0 = base.signals["vehicle_speed_mps"].to_numpy(dtype=float)
        v = r.signals["vehicle_speed_mps"].to_numpy(dtype=float)
        st = instability(v, v0, 0.5556, 0.01, aborted=r.status != "complete")
        found[(name, comp[r.run_id])] |= bool(st.unstable) or not np.isfinite(v).all()
    return found


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--repeat", type=int, default=1)
    p.add_argument("--duration", type=float, default=None)
    p.add_argument("--kinds", nargs="+", default=["none", "predictor", "model"])
    p.add_argument("--configs", nargs="+", default=list(CONFIGS))
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    from link.emulation.compensation import parse_compensation

    kinds = list(dict.fromkeys(parse_compensation(k).spec for k in args.kinds))
    configs = args.configs
    with tempfile.TemporaryDirectory(prefix="xil-comp-") as tmp:
        root = args.out or Path(tmp)
        t0 = time.monotonic()
        report = study(kinds, configs, args.repeat, args.duration, root)
        wall = time.monotonic() - t0
        sd, level = read(report)
        unst = unstable(root)
    head = "| config | signal | " + " | ".join(f"{k} SD (level)" for k in kinds)
    head += " | " + " | ".join(f"{k} / {kinds[0]}" for k in kinds[1:]) + " |"
    lines = [head, "|---|---|" + "---|" * (2 * len(kinds) - 1)]
    for c in configs:
        for s in SIGNALS:
            cells = [f"{sd[(c, s, k)]:.4g} ({level[(c, s, k)]})" for k in kinds]
            base = sd[(c, s, kinds[0])]
            ratios = [f"{sd[(c, s, k)] / base:.2f}" if base > 0 else "—" for k in kinds[1:]]
            lines.append(f"| {c} | {s} | " + " | ".join(cells + ratios) + " |")
    checks = []
    for k in kinds[1:]:
        if "A4" in configs:
            halved = all(
                sd[("A4", s, k)] <= 0.5 * sd[("A4", s, kinds[0])]
                for s in ("vehicle_speed_mps", "motor_torque_nm")
            )
            checks.append((f"{k}: A4 speed and torque deviation SD halved", halved))
        worse = [
            f"{c} {s}"
            for c in configs
            for s in SIGNALS
            if sd[(c, s, k)] > 1.1 * sd[(c, s, kinds[0])]
        ]
        osc = [c for c in configs if unst.get((c, k))]
        checks.append(
            (
                f"{k}: no configuration destabilised"
                + (f" (grown by more than 10 %: {', '.join(worse)})" if worse else "")
                + (f" (oscillating: {', '.join(osc)})" if osc else ""),
                not worse and not osc,
            )
        )
    plain_osc = [c for c in configs if unst.get((c, kinds[0]))]
    dur = "whole cycle" if args.duration is None else f"{args.duration:g} s"
    print(f"{len(configs)} configurations × {kinds} × {args.repeat}, {dur}: {wall:.0f} s wall")
    print("\n".join(lines))
    print()
    if plain_osc:
        print(f"- note: {kinds[0]} oscillates in {', '.join(plain_osc)}")
    print("\n".join(f"- {'met' if ok else 'NOT met'}: {what}" for what, ok in checks))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
