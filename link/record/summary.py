"""The link and loop-health tables of a networked run and their run.json summaries."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from sim.units import EXCHANGE_DT

LATENESS_BUDGET_S = 0.001
"""A real-time run's budget for each node's p99 loop lateness (a node above it is marked
``over_budget`` in run.json's health, and told)."""
LINK_COLUMNS = ("seq", "sent_s", "received_s", "rtt_s", "lost", "late")


def link_table(raw: pd.DataFrame, packets: int) -> pd.DataFrame:
    """One row per demand packet 0 .. packets−1; packets without an echo are ``lost``."""
    out = pd.DataFrame({"seq": np.arange(packets, dtype=np.int64)})
    if raw.empty:
        for col in ("sent_s", "received_s", "rtt_s"):
            out[col] = np.nan
        out["late"] = False
    else:
        r = raw.copy()
        r["seq"] = r["seq"].astype(np.int64)
        r = r.drop_duplicates("seq").set_index("seq")
        for col in ("sent_s", "received_s", "rtt_s"):
            out[col] = r[col].reindex(out["seq"]).to_numpy()
        out["late"] = r["late"].reindex(out["seq"]).fillna(0).to_numpy().astype(bool)
    out["lost"] = ~np.isfinite(out["rtt_s"].to_numpy(dtype=float))
    sent = np.arange(packets) * EXCHANGE_DT
    out["sent_s"] = out["sent_s"].fillna(pd.Series(sent))
    return out[list(LINK_COLUMNS)]


def health_summary(health: pd.DataFrame) -> dict[str, Any]:
    """Per node: exchanges, late steps, overruns, worst and p99 lateness, mean loop period."""
    out: dict[str, Any] = {}
    if health.empty:
        return out
    for node, df in health.groupby("node"):
        lat = df["lateness_s"].to_numpy(dtype=float)
        per = df["period_s"].to_numpy(dtype=float)
        per = per[np.isfinite(per)]
        out[str(node)] = {
            "steps": len(df),
            "late_steps": int(df["late"].sum()),
            "late_fraction": float(df["late"].mean()),
            "overruns": int(df["overrun"].sum()),
            "worst_lateness_s": float(lat.max()),
            "p99_lateness_s": float(np.quantile(lat, 0.99)),
            "mean_period_s": float(per.mean()) if len(per) else None,
        }
    return out


AGE_COLUMNS = ("demand_age_s", "feedback_age_s")


def data_age_summary(signals: pd.DataFrame) -> dict[str, Any] | None:
    """Per data-age column: mean, median, p99 and max [s] over the exchanges that had data; and
    the loop delay the models saw, the mean demand age plus the mean feedback age."""
    if not set(AGE_COLUMNS) <= set(signals):
        return None
    out: dict[str, Any] = {}
    for col in AGE_COLUMNS:
        age = signals[col].to_numpy(dtype=float)
        age = age[np.isfinite(age)]
        out[col] = (
            {
                "mean": round(float(age.mean()), 9),
                "p50": round(float(np.percentile(age, 50)), 9),
                "p99": round(float(np.percentile(age, 99)), 9),
                "max": round(float(age.max()), 9),
            }
            if len(age)
            else None
        )
    means = [v["mean"] for v in (out[c] for c in AGE_COLUMNS) if v is not None]
    out["loop_delay_s"] = round(sum(means), 9) if len(means) == len(AGE_COLUMNS) else None
    return out
