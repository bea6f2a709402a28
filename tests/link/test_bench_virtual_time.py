"""B1–B3 in virtual time: the software bench in lock step, deterministic for the seed.

Real runs through ``execute_run`` (the CLI's path): B1 accelerated runs both modules in this
process with the bench on a python-can ``virtual`` channel; B2 and a zero-delay B1 twin over
two node processes (Zenoh on 127.0.0.1), the bench in Module II's node. Short ramp cycles.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hw.bench_columns import BENCH_COLUMNS
from link.run import RunRequest, execute_run

pytestmark = pytest.mark.slow

B1_OVER_NODES = """
[B1n]
location = "same"
delay = "0"
environment = "B1 over two node processes (a zero fixed delay keeps it off the direct path)"
coupling = "network"
link = "fixed:0"
drivetrain = "bench"
criterion = "B1"
"""


@pytest.fixture
def ramp(tmp_path: Path) -> Path:
    # Stand 0.5 s, then 1 m/s² up to 5 m/s.
    path = tmp_path / "ramp.csv"
    path.write_text("time_s,speed_kmh\n0,0\n0.5,0\n5.5,18\n20,18\n")
    return path


def _run(
    config: str, tmp: Path, ramp: Path, *, seed: int = 0, seconds: float = 3.0, nodes: bool = False
) -> Path:
    cfg = tmp / "configs.toml"
    cfg.write_text(B1_OVER_NODES)
    return execute_run(
        RunRequest(
            config=config,
            cycle=str(ramp),
            duration_s=seconds,
            mode="accelerated",
            runs_dir=tmp / "runs",
            seed=seed,
            config_file=cfg,
            options={"transport": "nodes"} if nodes else {},
        )
    )


def test_b1_accelerated_is_deterministic_for_its_seed(tmp_path: Path, ramp: Path) -> None:
    first, second = _run("B1", tmp_path, ramp), _run("B1", tmp_path, ramp)
    other_seed = _run("B1", tmp_path, ramp, seed=1)
    meta = json.loads((first / "run.json").read_text())
    assert meta["status"] == "complete" and meta["mode"] == "accelerated"
    bench = meta["bench"]
    assert bench["timing"] == "lockstep" and bench["faults_seen"] == []
    # one command frame per exchange (plus the reset and the safe commands on close)
    assert bench["command"]["sent"] >= meta["samples"]
    a = pd.read_parquet(first / "signals.parquet")
    b = pd.read_parquet(second / "signals.parquet")
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert set(BENCH_COLUMNS) <= set(a.columns)
    # the bench really drove the vehicle: the shaft turned and the car follows the ramp
    assert a["bench_shaft_speed_rpm"].max() > 100
    assert a["vehicle_speed_mps"].iloc[-1] == pytest.approx(2.5, abs=0.5)
    # the seed is the bench's measurement noise: another seed, other measurements
    c = pd.read_parquet(other_seed / "signals.parquet")
    assert not np.array_equal(a["bench_drive_torque_nm"], c["bench_drive_torque_nm"])


def test_b1_in_one_process_equals_b1_over_two_nodes(tmp_path: Path, ramp: Path) -> None:
    direct = pd.read_parquet(_run("B1", tmp_path, ramp) / "signals.parquet")
    nodes_dir = _run("B1n", tmp_path, ramp, nodes=True)
    nodes = pd.read_parquet(nodes_dir / "signals.parquet")
    meta = json.loads((nodes_dir / "run.json").read_text())
    assert {s["module"] for s in meta["sites"]} == {"I", "II"}  # really two nodes
    assert meta["bench"]["timing"] == "lockstep"
    columns = ["vehicle_speed_mps", "fc_power_w", "battery_power_w", "motor_torque_nm"]
    columns += list(BENCH_COLUMNS)
    assert len(direct) == len(nodes)
    for name in columns:
        np.testing.assert_array_equal(direct[name].to_numpy(), nodes[name].to_numpy(), name)


def test_b2_accelerated_over_the_nodes_is_deterministic(tmp_path: Path, ramp: Path) -> None:
    runs = [_run("B2", tmp_path, ramp, seconds=2.0, nodes=True) for _ in range(2)]
    metas = [json.loads((r / "run.json").read_text()) for r in runs]
    assert [m["status"] for m in metas] == ["complete", "complete"]
    assert metas[0]["link"]["mean_s"] == pytest.approx(0.4, abs=0.02)
    a, b = (pd.read_parquet(r / "signals.parquet") for r in runs)
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert a["bench_shaft_speed_rpm"].max() > 0
