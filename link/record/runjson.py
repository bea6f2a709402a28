"""What every run writes about itself: run.json's fields, the link summary (Table 9), versions.

Shared by the direct (A1) and the networked runs so that all run folders look alike.
"""

from __future__ import annotations

import platform
import sys
from datetime import UTC, datetime
from importlib import metadata
from typing import Any

import numpy as np
import pandas as pd

from link.plan.runplan import ResolvedRun
from sim.consumption import hydrogen_per_100km
from sim.cycles import DriveCycle
from sim.units import EXCHANGE_DT, KMH_PER_MPS
from sim.wltp import TraceCheck, check_trace
from store import CycleInfo, LinkSummary, RunMeta

_VERSIONED = (
    "xilbench",
    "numpy",
    "numba",
    "scipy",
    "pandas",
    "pyarrow",
    "eclipse-zenoh",
    "python-can",
    "cantools",
    "rerun-sdk",
    "textual",
)


def software_versions() -> dict[str, str]:
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in _VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def now_iso() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def link_summary(link: pd.DataFrame, **more: Any) -> LinkSummary:
    """Table 9's columns over the packets that came back, plus loss and lateness."""
    rtt = link["rtt_s"].to_numpy(dtype=float)
    lost = link["lost"].to_numpy(dtype=bool) if "lost" in link else np.zeros(len(rtt), bool)
    late = link["late"].to_numpy(dtype=bool) if "late" in link else np.zeros(len(rtt), bool)
    ok = rtt[~lost & np.isfinite(rtt)]
    # Rounded to the nanosecond the link delays are drawn in, so that 180,001 roundtrips of
    # exactly 0.4 s (A2) report a mean of 0.4 and a standard deviation of 0, not float noise.
    stats = (
        {
            "min_s": round(float(ok.min()), 9),
            "max_s": round(float(ok.max()), 9),
            "mean_s": round(float(ok.mean()), 9),
            "std_s": round(float(ok.std(ddof=1)), 9) if len(ok) > 1 else 0.0,
            "p50_s": round(float(np.percentile(ok, 50)), 9),
            "p99_s": round(float(np.percentile(ok, 99)), 9),
        }
        if len(ok)
        else dict.fromkeys(("min_s", "max_s", "mean_s", "std_s", "p50_s", "p99_s"))
    )
    return LinkSummary(
        packets=len(rtt),
        received=len(ok),
        lost=int(lost.sum()),
        late=int(late.sum()),
        **stats,
        **more,
    )


def trace_check(signals: pd.DataFrame) -> TraceCheck:
    return check_trace(
        signals["time_s"].to_numpy(),
        signals["vehicle_speed_mps"].to_numpy() * KMH_PER_MPS,
        signals["vehicle_speed_ref_mps"].to_numpy() * KMH_PER_MPS,
    )


HYDROGEN_COLUMNS = ("h2_consumed_g", "distance_m", "fc_power_w", "battery_power_w")


def hydrogen_summary(signals: pd.DataFrame, preset: dict[str, Any]) -> dict[str, Any] | None:
    """run.json's ``hydrogen``: kg/100 km raw and SOC-corrected, or None without the model."""
    if not len(signals) or not set(HYDROGEN_COLUMNS) <= set(signals):
        return None
    rows = signals.dropna(subset=list(HYDROGEN_COLUMNS))
    if not len(rows):
        return None
    eta = float(preset.get("fuel_cell", {}).get("dcdc_efficiency", 1.0))
    h2, distance, fc, battery = (rows[name].to_numpy(dtype=float) for name in HYDROGEN_COLUMNS)
    out: dict[str, Any] = hydrogen_per_100km(EXCHANGE_DT, h2, distance, fc, battery, eta)
    if "battery_soc_pct" in rows:
        soc = rows["battery_soc_pct"].to_numpy(dtype=float)
        out["soc_start_pct"], out["soc_end_pct"] = float(soc[0]), float(soc[-1])
    out["method"] = "net battery energy at the run's mean fuel cell system efficiency"
    return out


def cycle_info(cycle: DriveCycle) -> CycleInfo:
    return CycleInfo(
        name=cycle.name,
        source=cycle.source,
        duration_s=cycle.duration_s,
        distance_m=cycle.distance_m(),
        speed_sum_kmh=round(float(cycle.speed_kmh.sum()), 3),
        checksum=cycle.checksum(),
    )


def base_meta(resolved: ResolvedRun) -> RunMeta:
    """The part of run.json known before the first sample."""
    plan = resolved.plan
    return RunMeta(
        run_id=plan.run_id,
        config=resolved.config.as_dict(),
        cycle=cycle_info(plan.cycle),
        preset={**plan.preset.as_dict(), "checksum": plan.preset.checksum()},
        mode=plan.mode,
        seed=plan.seed,
        duration_s=plan.duration_s,
        started_at=now_iso(),
        software=software_versions(),
    )
