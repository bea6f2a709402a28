"""Synthetic run folders with drive-cycle-like traces, for tests, benchmarks and demos.

Not physics: a smooth speed profile and signals derived from it, so a configuration can be
given a delay (a shift of the traces) and noise, and the comparison's answers are known.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sim.presets import load_preset
from sim.units import EXCHANGE_DT
from store import CycleInfo, LinkSummary, RunMeta, RunWriter

DT = EXCHANGE_DT
SYNTHETIC_START = "2026-12-13T08:00:00+00:00"


def synthetic_signals(
    n: int, *, delay_s: float = 0.0, noise: float = 0.0, seed: int = 0, offset: float = 0.0
) -> pd.DataFrame:
    """``time_s`` and the four analysed signals at 100 Hz; ``delay_s`` shifts them later."""
    t = np.arange(n) * DT
    tt = t - delay_s
    # A few overlapping "trips": speed in m/s, never negative.
    speed = np.clip(
        8.0 * np.sin(2 * np.pi * tt / 120.0) ** 2 + 4.0 * np.sin(2 * np.pi * tt / 37.0), 0, None
    )
    accel = np.gradient(speed, DT)
    torque = 40.0 * accel + 2.0 * speed
    demand = 1500.0 * speed * (accel + 0.3)
    fc = np.clip(np.round(demand * 0.6 / 50.0) * 50.0, 0, 6500)  # quantised: many ties
    batt = demand - fc
    rng = np.random.default_rng(seed)
    cols = {
        "vehicle_speed_mps": speed,
        "fc_power_w": fc,
        "battery_power_w": batt,
        "motor_torque_nm": torque,
    }
    scale = {
        "vehicle_speed_mps": 0.05,
        "fc_power_w": 50.0,
        "battery_power_w": 80.0,
        "motor_torque_nm": 0.5,
    }
    frame = {"time_s": t}
    for name, v in cols.items():
        frame[name] = v + offset * scale[name] + noise * scale[name] * rng.standard_normal(n)
    return pd.DataFrame(frame)


def write_synthetic_run(
    runs_dir: Path,
    run_id: str,
    config: str,
    *,
    criterion: str = "A1",
    n: int = 2001,
    delay_s: float = 0.0,
    noise: float = 0.0,
    seed: int = 0,
    cycle: str = "wltc-class3b",
    status: str = "complete",
    rtt_s: float = 0.0,
    lost: int = 0,
    signals: pd.DataFrame | None = None,
    meta_extra: dict[str, Any] | None = None,
) -> Path:
    """A committed run folder: run.json, signals.parquet and link.parquet."""
    w = RunWriter(runs_dir, run_id)
    frame = (
        signals
        if signals is not None
        else synthetic_signals(n, delay_s=delay_s, noise=noise, seed=seed)
    )
    w.write_table("signals", frame)
    k = len(frame)
    w.write_table("link", _synthetic_link(frame["time_s"].to_numpy(), rtt_s, lost, seed))
    # Written through the run.json schema, so a synthetic run reads like one link/ wrote: with
    # the default preset's values (the tolerances' ratings come from them). Not a simulated
    # direct run (its traces are made up), so no coupling is claimed.
    meta = RunMeta(
        run_id=run_id,
        config={"name": config, "criterion": criterion},
        cycle=CycleInfo(name=cycle),
        preset=load_preset("default").as_dict(),
        mode="accelerated",
        seed=seed,
        duration_s=(k - 1) * DT,
        started_at=SYNTHETIC_START,
        status=status,
        reason=None if status == "complete" else "stopped by test",
        link=LinkSummary(packets=k, received=k - lost, lost=lost, late=0),
    ).to_json()
    meta |= meta_extra or {}
    w.write_meta(meta)
    return w.commit()


def _synthetic_link(time_s: np.ndarray, rtt_s: float, lost: int, seed: int) -> pd.DataFrame:
    """A link table for ``time_s``: ``rtt_s`` plus up to 10 ms of jitter, the first ``lost``
    packets lost."""
    rng = np.random.default_rng(seed + 7)
    k = len(time_s)
    rtt = np.full(k, rtt_s) + (0.01 * rng.random(k) if rtt_s > 0 else 0.0)
    lost_flags = np.zeros(k, dtype=bool)
    lost_flags[:lost] = True
    return pd.DataFrame(
        {
            "seq": np.arange(k),
            "send_s": time_s,
            "recv_s": time_s + rtt / 2,
            "rtt_s": np.where(lost_flags, np.nan, rtt),
            "lost": lost_flags,
            "late": np.zeros(k, dtype=bool),
        }
    )
