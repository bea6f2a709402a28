"""The paper's modules over the link: A2 against A1 in accelerated mode (two real processes)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from link.run import RunRequest, execute_run
from store import load_run

pytestmark = pytest.mark.slow


def test_a2_reproduces_the_fixed_roundtrip_and_lags_a1(tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    a1 = load_run(execute_run(RunRequest(config="A1", duration_s=30.0, runs_dir=runs)))
    a2 = load_run(execute_run(RunRequest(config="A2", duration_s=30.0, runs_dir=runs)))
    assert a2.status == "complete" and len(a2.signals) == len(a1.signals) == 3001
    s = a2.meta["link"]
    assert s["packets"] == 3001 and s["received"] == 3001
    assert s["min_s"] == s["max_s"] == s["mean_s"] == 0.4 and s["std_s"] == 0.0
    assert set(a1.signals.columns) == set(a2.signals.columns)
    # The speed trace of A2 lags A1's: the first torque demand of the drive-away reaches the
    # wheels 0.2 s later (the driver then makes up for it, so the traces meet again).
    v1 = a1.signals["vehicle_speed_mps"].to_numpy()
    v2 = a2.signals["vehicle_speed_mps"].to_numpy()
    lag_s = (np.argmax(v2 > 0.01) - np.argmax(v1 > 0.01)) * 0.01
    assert 0.15 <= lag_s <= 0.4
    assert v2[1100:1200].mean() < v1[1100:1200].mean()  # behind while it drives away
    assert not np.allclose(v1, v2)


def test_networked_run_without_delay_reproduces_a1_exactly(tmp_path: Path) -> None:
    from tests.linkhelp import configs_file

    runs = tmp_path / "runs"
    a1 = load_run(execute_run(RunRequest(config="A1", duration_s=10.0, runs_dir=runs)))
    n0 = load_run(
        execute_run(
            RunRequest(
                config="N0", duration_s=10.0, runs_dir=runs, config_file=configs_file(tmp_path)
            )
        )
    )
    from link.coupling.stepping import COUPLING_COLUMNS

    link_side = {c for pair in COUPLING_COLUMNS.values() for c in pair}  # A1 has no link: NaN
    cols = [c for c in a1.signals.columns if c != "rtt_s" and c not in link_side]
    np.testing.assert_array_equal(a1.signals[cols].to_numpy(), n0.signals[cols].to_numpy())
    # Without compensation a module uses what it received.
    s = n0.signals
    assert s["feedback_speed_received_mps"].equals(s["feedback_speed_used_mps"])
    assert s["demand_torque_received_nm"].equals(s["demand_torque_used_nm"])


def test_fixed_delay_deviates_least_as_in_tables_10_to_13(tmp_path: Path) -> None:
    """The paper's ranking (Tables 10–13): A2's fixed 0.4 s deviates from A1 less than the
    campus (A3) and Internet (A4) profiles in all four signals — on the in-order link, whose
    stalls hold the stream (with the independent draw, A3 and A4 came out *more* transparent).
    900 s of WLTC 3b, seed 0; the SD of the time-aligned difference, as the paper's tables."""
    runs = tmp_path / "runs"
    dev = {}
    a1 = load_run(execute_run(RunRequest(config="A1", duration_s=900.0, runs_dir=runs)))
    for config in ("A2", "A3", "A4"):
        run = load_run(execute_run(RunRequest(config=config, duration_s=900.0, runs_dir=runs)))
        assert run.meta["link"]["late"] == 0  # in order: nothing overtaken
        dev[config] = {
            s: float(np.std(run.signals[s].to_numpy() - a1.signals[s].to_numpy(), ddof=1))
            for s in ("vehicle_speed_mps", "fc_power_w", "battery_power_w", "motor_torque_nm")
        }
    for signal, a2 in dev["A2"].items():
        assert a2 < dev["A3"][signal] and a2 < dev["A4"][signal], (signal, dev)
