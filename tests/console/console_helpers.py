"""Helpers for the console tests: stored run folders and reading .rrd files back."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.runstore import RunWriter


def write_run(
    runs_dir: Path,
    run_id: str,
    *,
    config: str = "A1",
    criterion: str = "A1",
    status: str = "complete",
    n: int = 300,
    offset: float = 0.0,
    with_link: bool = False,
) -> Path:
    """A committed run folder through the real RunWriter, with smooth made-up signals."""
    t = np.arange(n) * 0.01
    signals = pd.DataFrame(
        {
            "time_s": t,
            "vehicle_speed_mps": 5 + np.sin(t) + offset,
            "vehicle_speed_ref_mps": 5 + np.sin(t),
            "fc_power_w": 2e4 + 1e3 * np.cos(t),
            "battery_power_w": 1e3 * np.sin(2 * t),
            "battery_soc_pct": 60 - 0.01 * t,
            "motor_torque_nm": 50 * np.sin(t),
        }
    )
    w = RunWriter(runs_dir, run_id)
    w.write_table("signals", signals)
    if with_link:
        rtt = 0.4 + 0.01 * np.cos(t)
        lost = np.zeros(n, bool)
        lost[::50] = True
        rtt[lost] = np.nan
        link = {"seq": np.arange(n), "sent_s": t, "received_s": t + rtt, "rtt_s": rtt,
                "lost": lost, "late": np.zeros(n, bool)}  # fmt: skip
        w.write_table("link", pd.DataFrame(link))
    w.write_meta(
        {
            "run_id": run_id,
            "config": {"name": config, "criterion": criterion},
            "cycle": "wltc-class3b",
            "status": status,
            "reason": None if status == "complete" else "stopped by operator",
            "started_at": datetime(2026, 12, 13, 8, 0, tzinfo=UTC).isoformat(),
            "events": [{"t": 1.0, "level": "info", "text": "operator marker 1"}],
        }
    )
    return w.commit()


def read_scalars(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(sim_time in s, values) of one scalar entity of an .rrd file."""
    import rerun as rr

    store = rr.chunk.RrdReader(str(path)).store().stream().collect()
    tbl = store.reader(index="sim_time", contents=entity).to_arrow_table()
    col = tbl.column(f"{entity}:Scalars:scalars").combine_chunks()
    t = tbl.column("sim_time").to_numpy().astype("timedelta64[ns]").astype(np.int64) / 1e9
    return t, col.flatten().to_numpy()


def read_text_log(path: Path, entity: str = "/events") -> list[str]:
    import rerun as rr

    store = rr.chunk.RrdReader(str(path)).store().stream().collect()
    tbl = store.reader(index="sim_time", contents=entity).to_arrow_table()
    col = tbl.column(f"{entity}:TextLog:text").combine_chunks()
    return [str(x) for x in col.flatten().to_pylist()]
