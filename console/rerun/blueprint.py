"""What a recording shows: the entity of each signal, the views of its blueprint, the reference
lines (Table 9's roundtrip) and the baseline's style.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from console.overlay import (
    DEVIATION_SIGNALS,
    OVERLAY_SIGNALS,
)
from console.rerun.names import TIMELINE, entity_for
from sim.errors import XilbenchError

if TYPE_CHECKING:
    pass

from console.rerun.streams import send_batch

LIVE_WINDOW_S = 60.0


"""Seconds of data the views show while following a live run."""


_VIEWS = (
    ("Speed [m/s]", ("vehicle_speed_mps", "vehicle_speed_ref_mps")),
    # (one power a view: the three beside their baselines and deviations were nine legends)
    ("Fuel cell power [W]", ("fc_power_w",)),
    ("Battery power [W]", ("battery_power_w",)),
    ("Motor power [W]", ("motor_power_w",)),
    ("Torque [N·m]", ("motor_torque_nm", "motor_torque_total_nm", "torque_demand_nm")),
    ("Battery SOC [%]", ("battery_soc_pct",)),
    ("Temperatures [°C]", ("battery_temp_c", "bench_drive_winding_c", "bench_load_winding_c")),
    ("Data age [s]", ("demand_age_s", "feedback_age_s")),
    ("Speed received / used [m/s]", ("feedback_speed_received_mps", "feedback_speed_used_mps")),
    ("Torque received / used [N·m]", ("demand_torque_received_nm", "demand_torque_used_nm")),
)


"""One view per quantity and unit: SOC (%) and temperature (°C) never share an axis."""


_BENCH_VIEWS = (
    ("Bench shaft speed [rpm]", ("bench_shaft_speed_rpm",)),
    (
        "Bench torques [N·m]",
        (
            "bench_drive_torque_nm",
            "bench_drive_torque_cmd_nm",
            "bench_load_torque_nm",
            "bench_load_torque_cmd_nm",
            "bench_road_load_nm",
        ),
    ),
    ("Bench electrics [A, W]", ("bench_phase_current_a", "bench_dc_power_w")),
)


"""B configurations: the MiniHiL bench's measurements and commands."""


_Y_RANGES = {"Battery SOC [%]": (0.0, 100.0)}


"""Views whose quantity has a natural range get it as their y axis: a SOC that barely moves
in a short run otherwise fills the view with ticks like "59.999 999 91". The axis is not
locked, so the view still zooms in on a drift."""


LEGEND_CORNER = rrb.components.Corner2D.LeftTop


"""Where a view's legend goes: a following view's newest data is at its right edge."""


TABLE9_ENTITY = "/link/table9_mean_s"


"""The configuration's Table 9 mean roundtrip, a reference line in the roundtrip view."""


def drawn_signals(bench: bool = False) -> frozenset[str]:
    """The signals the views draw: all a live viewer gets (the run's files get all signals)."""
    return frozenset(n for _, names in (*_VIEWS, *(_BENCH_VIEWS if bench else ())) for n in names)


def reference_rtt_s(config: object) -> float | None:
    """The mean roundtrip the configuration's link model is fitted to (Table 9), in s, or
    ``None`` without a link. ``config`` is a ``TestConfiguration`` or run.json's ``config``."""
    from link.emulation.delay import FixedDelay, IndependentDelay, StreamDelay
    from link.emulation.delay_spec import parse_link_spec

    spec = config.get("link") if isinstance(config, dict) else getattr(config, "link", None)
    if not isinstance(spec, str) or spec == "none":
        return None
    try:
        model = parse_link_spec(spec)
    except XilbenchError:
        return None
    if isinstance(model, FixedDelay):
        return model.forward_s + model.backward_s
    if isinstance(model, StreamDelay | IndependentDelay):
        return model.target_mean_s
    return None  # a replayed link has no paper value


def _is_bench(config: object) -> bool:
    if isinstance(config, dict):
        return config.get("drivetrain") == "bench"
    return getattr(config, "drivetrain", None) == "bench"


def _view_entities(signal: str) -> list[str]:
    out = [f"+ {entity_for(signal)}"]
    if signal in OVERLAY_SIGNALS:
        out.append(f"+ /baseline/{signal}")
    if signal in DEVIATION_SIGNALS:
        out.append(f"+ /deviation/{signal}/**")
    return out


def style_baseline(rec: rr.RecordingStream) -> None:
    for name in OVERLAY_SIGNALS:
        rec.log(
            f"/baseline/{name}",
            rr.SeriesLines(names=f"baseline {name}", colors=[255, 150, 40], widths=1.0),
            static=True,
        )
    for name in DEVIATION_SIGNALS:
        rec.log(
            f"/deviation/{name}/value",
            rr.SeriesLines(names=f"{name} − baseline", colors=[200, 80, 200], widths=1.0),
            static=True,
        )
        rec.log(
            f"/deviation/{name}/rmse",
            rr.SeriesLines(names=f"running RMSE {name}", colors=[120, 40, 160], widths=2.0),
            static=True,
        )


def style_reference(rec: rr.RecordingStream) -> None:
    rec.log(
        TABLE9_ENTITY,
        rr.SeriesLines(names="Table 9 mean", colors=[150, 150, 150], widths=1.0),
        static=True,
    )


def send_reference(rec: rr.RecordingStream, mean_s: float, t0_s: float, t1_s: float) -> None:
    """The Table 9 mean as a flat grey line from ``t0_s`` to ``t1_s`` (two points). Live, it
    is sent with each chunk of samples, never ahead of them: a point at the run's end would
    pull a following viewer's time cursor to where there is no data yet."""
    send_batch(rec, np.array([t0_s, t1_s]), {"link_table9_mean_s": np.full(2, mean_s)})


def _legend(series: int) -> rrb.PlotLegend:
    """A legend in the corner for several series; none for one (the view's title names it)."""
    return rrb.PlotLegend(corner=LEGEND_CORNER, visible=series > 1)


def blueprint(
    window_s: float | None = None, bench: bool = False, baseline: bool = False
) -> rrb.Blueprint:
    """Time-series views grouped by quantity; ``window_s`` makes them follow the newest data;
    ``bench`` adds the MiniHiL bench's views (B configurations); ``baseline`` puts each
    signal's baseline trace and its deviation (with running RMSE) into the signal's view."""
    ranges = (
        rrb.VisibleTimeRange(
            TIMELINE,
            start=rrb.TimeRangeBoundary.cursor_relative(seconds=-window_s),
            end=rrb.TimeRangeBoundary.cursor_relative(),
        )
        if window_s
        else None
    )
    views = []
    for name, signals in (*_VIEWS, *(_BENCH_VIEWS if bench else ())):
        contents = [
            e for s in signals for e in (_view_entities(s) if baseline else [f"+ {entity_for(s)}"])
        ]
        y_range = _Y_RANGES.get(name)
        views.append(
            rrb.TimeSeriesView(
                name=name,
                origin="/",
                contents=contents,
                time_ranges=ranges,
                axis_y=rrb.ScalarAxis(range=y_range, zoom_lock=False) if y_range else None,
                plot_legend=_legend(len(contents)),
            )
        )
    # The data ages are /link entities too, but have their own view ("Data age [s]").
    ages = [f"- {entity_for(s)}" for s in ("demand_age_s", "feedback_age_s")]
    views.append(
        rrb.TimeSeriesView(
            name="Roundtrip delay [s]",
            origin="/link",
            contents=["+ /link/**", *ages],
            time_ranges=ranges,
            plot_legend=_legend(2),
        )
    )
    views.append(
        rrb.TimeSeriesView(
            name="Loop health: lateness, compute time [s]",
            origin="/health",
            time_ranges=ranges,
            plot_legend=_legend(2),
        )
    )
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Grid(*views), rrb.TextLogView(name="Events", origin="/events"), row_shares=[4, 1]
        ),
        collapse_panels=True,
    )
