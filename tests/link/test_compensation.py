"""Delay compensation at the coupling point: the predictor on known signals against the
analytic result, causality, the Smith predictor, option errors, and a run that uses it."""

from pathlib import Path

import numpy as np
import pytest

from link.emulation.compensation import (
    Compensation,
    SmithPredictor,
    parse_compensation,
    predict_block,
)
from sim.errors import ConfigError
from sim.units import EXCHANGE_DT as T

N = 2000
K = np.arange(N, dtype=np.int64)


def _predict(x: np.ndarray, age: int, window_s: float = 0.2) -> np.ndarray:
    """Every exchange k uses record k − age (all arrived in time)."""
    need = np.maximum(K - age, -1)
    usable = K + age  # record s arrives at exchange s + age
    got = np.ones(N, dtype=bool)
    return predict_block(Compensation("predictor", window_s), K, need, x, usable, got)


def test_a_ramp_is_predicted_exactly() -> None:
    x = 3.0 * K * T + 1.0
    pred = _predict(x, age=40)
    ok = K >= 40 + 20
    np.testing.assert_allclose(pred[ok], x[ok], rtol=0, atol=1e-9)


def test_a_sinusoid_follows_the_first_order_formula() -> None:
    """x̂(k) = x(s) + (k − s)·(x(s) − x(s − m)) / m, with s = k − age, m = window/T."""
    w = 2 * np.pi * 0.2
    x = np.sin(w * K * T)
    age, m = 30, 20
    pred = _predict(x, age=age)
    s = K - age
    expect = x[s] + age * (x[s] - x[s - m]) / m
    ok = K >= age + m
    np.testing.assert_allclose(pred[ok], expect[ok], atol=1e-12)
    # and it is closer to the signal now than the held, delayed sample
    assert np.abs(pred[ok] - x[ok]).mean() < 0.5 * np.abs(x[s][ok] - x[ok]).mean()


def test_a_step_overshoots_by_age_over_window_then_settles() -> None:
    x = (K >= 1000).astype(float)
    age, m = 30, 20
    pred = _predict(x, age=age)
    k = 1000 + age  # the first exchange that sees the step: slope 1/m over an age of 30
    assert pred[k] == pytest.approx(1.0 + age / m)
    assert pred[k + m] == pytest.approx(1.0)  # the window has passed the step: exact again
    assert pred[k - 1] == pytest.approx(0.0)


def test_the_predictor_never_uses_a_record_that_has_not_arrived() -> None:
    """The slope's older record j arrived only after exchange k: no slope, hold."""
    x = 2.0 * K * T
    need = np.array([100, 100])
    ks = np.array([150, 260])
    usable = np.zeros(N, dtype=np.int64)
    usable[80] = 200  # record j = 100 − 20 = 80 arrives at exchange 200
    got = np.ones(N, dtype=bool)  # stored already (accelerated: it came early in wall time)
    pred = predict_block(Compensation("predictor", 0.2), ks, need, x, usable, got)
    assert pred[0] == x[100]  # k = 150 < 200: held
    assert pred[1] == pytest.approx(x[100] + 160 * T * 2.0)  # k = 260: predicted
    got[80] = False  # lost: never a slope
    assert predict_block(Compensation("predictor", 0.2), ks, need, x, usable, got)[1] == x[100]


def test_hold_and_none_change_nothing_and_the_floor_clips() -> None:
    x = -(K * T)
    need = np.maximum(K - 10, -1)
    usable, got = K + 10, np.ones(N, dtype=bool)
    held = predict_block(parse_compensation("hold"), K, need, x, usable, got)
    assert np.array_equal(held[10:], x[:-10])
    pred = predict_block(parse_compensation("predictor"), K, need, x, usable, got, floor=0.0)
    assert (pred[30:] == 0.0).all()


def test_smith_predictor_integrates_the_demands_not_yet_seen() -> None:
    """Constant net force F for the last 2·age exchanges: v̂ = v + F·2·age·T / m."""
    sp = SmithPredictor(100, mass_kg=1000.0, f0_n=0.0, f2=0.0, tyre_radius_m=0.5)
    for k in range(60):
        sp.sent(k, wheel_torque_nm=250.0, brake_force_n=100.0)  # 500 N − 100 N
    assert sp.speed(60, 50, 10.0) == pytest.approx(10.0 + 400.0 * 20 * T / 1000.0)
    assert sp.speed(5, 0, 0.0) == pytest.approx(400.0 * 5 * T / 1000.0)  # span ≤ k
    sp2 = SmithPredictor(10, mass_kg=1000.0, f0_n=50.0, f2=1.0, tyre_radius_m=0.5)
    assert sp2.speed(4, 2, 10.0) == pytest.approx(10.0 - 4 * T * (50.0 + 100.0) / 1000.0)


@pytest.mark.parametrize(
    "spec", ["predictor:0", "predictor:abc", "predictor:inf", "predictor:20", "smith", "model:1"]
)
def test_bad_compensation_is_one_line(spec: str) -> None:
    with pytest.raises(ConfigError, match="--compensation"):
        parse_compensation(spec)


def test_parse() -> None:
    assert parse_compensation("predictor:0.5").window == 50
    assert parse_compensation("hold").kind == "none"
    assert parse_compensation("model").spec == "model"


@pytest.mark.slow
def test_predictor_reduces_a4s_deviation_and_is_recorded(tmp_path: Path) -> None:
    from link.run import RunRequest, execute_run
    from store import load_run

    runs = tmp_path / "runs"
    a1 = load_run(execute_run(RunRequest(config="A1", duration_s=120.0, runs_dir=runs)))
    sd = {}
    for comp in ("none", "predictor"):
        r = load_run(
            execute_run(RunRequest(config="A4", duration_s=120.0, runs_dir=runs, compensation=comp))
        )
        assert r.meta["plan"]["compensation"] == ("none" if comp == "none" else "predictor:0.2")
        d = r.signals["vehicle_speed_mps"].to_numpy() - a1.signals["vehicle_speed_mps"].to_numpy()
        sd[comp] = float(np.std(d, ddof=1))
        got, used = r.signals["feedback_speed_received_mps"], r.signals["feedback_speed_used_mps"]
        if comp == "none":
            assert got.equals(used)
        else:  # the predicted speed sits beside the received one, closer to the vehicle's now
            v = r.signals["vehicle_speed_mps"]
            assert not got.equals(used)
            assert (used - v).abs().mean() < 0.5 * (got - v).abs().mean()
    assert sd["predictor"] < 0.5 * sd["none"]
    with pytest.raises(ConfigError, match="A1 has no link"):
        execute_run(RunRequest(config="A1", duration_s=5.0, runs_dir=runs, compensation="model"))


@pytest.mark.slow
@pytest.mark.parametrize("comp", ["predictor:0.1", "model"])
def test_real_time_runs_with_compensation(tmp_path: Path, comp: str) -> None:
    """The real-time loop predicts from what was delivered (toy modules, A4's link, 2 s)."""
    from link.run import RunRequest, execute_run
    from store import load_run

    r = load_run(
        execute_run(
            RunRequest(
                config="A4",
                duration_s=2.0,
                mode="realtime",
                runs_dir=tmp_path / "runs",
                options={"model": "toy"},
                compensation=comp,
            )
        )
    )
    assert r.status == "complete" and r.meta["plan"]["compensation"] == comp
    assert np.isfinite(r.signals["vehicle_speed_mps"]).all()
