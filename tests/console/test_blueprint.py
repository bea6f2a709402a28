"""The Rerun blueprint: one axis per unit, a bench view for B configurations, and the
roundtrip view with the configuration's Table 9 mean as a reference line."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rerun.blueprint as rrb

from console.rerun.blueprint import TABLE9_ENTITY, blueprint, reference_rtt_s
from console.rerun.recorder import RerunRecorder
from link.plan.configs import load_configurations
from link.run import RunRequest, execute_run
from store import RECORDING, load_run
from tests.console.console_helpers import read_scalars


def views(bp: rrb.Blueprint) -> dict[str, list[str]]:
    """View name -> its contents expressions, from the blueprint's containers."""
    out: dict[str, list[str]] = {}

    def walk(node: Any) -> None:
        if isinstance(node, rrb.TimeSeriesView):
            out[str(node.name)] = [str(c) for c in (node.contents or [])]
        for child in getattr(node, "contents", None) or []:
            if not isinstance(child, str):
                walk(child)

    walk(bp.root_container)
    return out


def test_soc_and_temperature_on_separate_axes_and_bench_views() -> None:
    plain, bench = views(blueprint()), views(blueprint(bench=True))
    soc = [name for name, c in plain.items() if "+ /signals/battery_soc_pct" in c]
    temp = [name for name, c in plain.items() if "+ /signals/battery_temp_c" in c]
    assert soc == ["Battery SOC [%]"] and temp == ["Temperatures [°C]"]
    assert not any(name.startswith("Bench") for name in plain)
    assert "+ /signals/bench_shaft_speed_rpm" in bench["Bench shaft speed [rpm]"]
    assert "+ /signals/bench_load_torque_nm" in bench["Bench torques [N·m]"]
    assert "Roundtrip delay [s]" in bench


def test_table9_means_per_configuration() -> None:
    cfgs = load_configurations()
    means = {name: reference_rtt_s(cfg) for name, cfg in cfgs.items()}
    assert means["A1"] is None and means["B1"] is None  # no link
    assert means["A2"] == pytest.approx(0.4) and means["B2"] == pytest.approx(0.4)
    assert means["A3"] == pytest.approx(0.3524)
    assert means["A4"] == pytest.approx(0.5205) and means["B3"] == pytest.approx(0.5330)
    assert reference_rtt_s({"link": "fixed:0.1,0.3"}) == pytest.approx(0.4)


@pytest.mark.slow
def test_a2_recording_has_the_table9_line_beside_the_roundtrips(tmp_path: Path) -> None:
    req = RunRequest(config="A2", duration_s=3.0, runs_dir=tmp_path, options={"model": "toy"})
    recorder = RerunRecorder(config=load_configurations()["A2"])
    run = load_run(execute_run(req, recorder))
    t, mean = read_scalars(run.path / RECORDING, TABLE9_ENTITY)
    assert np.all(mean == 0.4) and t.min() == 0.0 and t.max() == pytest.approx(3.0)
    t_rtt, _ = read_scalars(run.path / RECORDING, "/link/rtt_s")
    assert t.max() <= t_rtt.max() + 1e-9  # never ahead of the data


def saved_view_properties(bp: rrb.Blueprint, path: Path) -> dict[str, dict[str, Any]]:
    """View name -> its stored properties (``ScalarAxis:range``, ``PlotLegend:corner`` …), as
    a viewer reads them from a file saved with ``bp``."""
    import rerun as rr

    rec = rr.RecordingStream("blueprint_test", recording_id="r1")
    rec.save(path, default_blueprint=bp)
    rec.flush()
    rec.disconnect()
    reader = rr.chunk.RrdReader(str(path))
    names: dict[str, str] = {}
    props: dict[str, dict[str, Any]] = {}
    for entry in reader.blueprints():
        for chunk in reader.store(store=entry).stream().to_chunks():
            d = chunk.to_record_batch().to_pydict()
            entity = str(chunk.entity_path)
            for key, cells in d.items():
                if key == "ViewBlueprint:display_name":
                    names[entity] = cells[-1][0]
                elif key.startswith(("ScalarAxis:", "PlotLegend:")):
                    view = entity.rsplit("/", 1)[0]
                    props.setdefault(view, {})[key] = cells[-1][0]
    return {names[v]: p for v, p in props.items() if v in names}


def test_soc_view_spans_0_to_100_and_legends_sit_in_a_corner(tmp_path: Path) -> None:
    for baseline in (False, True):
        props = saved_view_properties(blueprint(baseline=baseline), tmp_path / f"{baseline}.rrd")
        soc = props["Battery SOC [%]"]
        assert soc["ScalarAxis:range"] == [0.0, 100.0] and soc["ScalarAxis:zoom_lock"] is False
        # A power swings through zero: no fixed range would hold every run's.
        assert "ScalarAxis:range" not in props["Battery power [W]"]
        corners = {p["PlotLegend:corner"] for p in props.values()}
        assert corners == {1}  # Corner2D.LeftTop: away from a following view's newest data
        assert props["Torque [N·m]"]["PlotLegend:visible"] is True
        # One series alone needs no legend; beside its baseline it does.
        assert props["Fuel cell power [W]"]["PlotLegend:visible"] is baseline
    assert props["Loop health: lateness, compute time [s]"]["PlotLegend:visible"] is True
