"""The names every xilbench recording shares: the application id, the timeline, the entity of
each signal.

Apart from ``console.rerun.recorder`` so that writing a comparison's recording does not import the
run machinery (the models, numba) that recording a run needs.
"""

from __future__ import annotations

TIMELINE = "sim_time"
APP_ID = "xilbench"


def entity_for(signal: str) -> str:
    if signal.startswith(("baseline_", "deviation_")):
        kind, _, rest = signal.partition("_")
        return f"/{kind}/{rest}"
    if signal in ("rtt_s", "demand_age_s", "feedback_age_s"):
        return f"/link/{signal}"
    if signal.startswith("link_"):
        return f"/link/{signal.removeprefix('link_')}"
    if signal.startswith("health_"):
        return f"/health/{signal.removeprefix('health_')}"
    return f"/signals/{signal}"


_UNITS = (("_mps", "m/s"), ("_w", "W"), ("_nm", "N·m"), ("_pct", "%"), ("_s", "s"))


def unit_of(signal: str) -> str:
    """The unit of a signal from its name's suffix (``fc_power_w`` → ``W``), for event text."""
    return next((unit for suffix, unit in _UNITS if signal.endswith(suffix)), "")
