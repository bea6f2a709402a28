"""compare_runs on synthetic run folders: verdicts, weaknesses, refusals, renderings."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy import stats

from analysis.report import render, result_frames
from analysis.results import ComparisonResult
from analysis.synthetic import synthetic_signals, write_synthetic_run
from analysis.tolerances import load_tolerances
from analysis.transparency import compare_runs
from sim.errors import AnalysisError, ConfigError, RunStoreError
from sim.presets import load_preset
from store import load_run

N = 3001  # 30 s at 100 Hz
SPEED = "vehicle_speed_mps"


@pytest.fixture
def runs(tmp_path: Path) -> dict[str, Path]:
    base = synthetic_signals(N)
    offset = base.copy()
    offset[SPEED] += 1.5  # ~2.7 τ: low
    mid = base.copy()
    mid[SPEED] += 0.8  # a constant offset above τ: exactly known, low
    small = base.copy()
    small[SPEED] += 0.2  # a constant offset below τ: high
    return {
        "small": write_synthetic_run(tmp_path, "s-A5", "A5", signals=small),
        "base": write_synthetic_run(tmp_path, "b-A1", "A1", n=N),
        "repeat": write_synthetic_run(tmp_path, "r-A1", "A1", n=N, noise=0.1, seed=1),
        "delayed": write_synthetic_run(tmp_path, "d-A2", "A2", n=N, delay_s=0.4, rtt_s=0.4),
        "offset": write_synthetic_run(tmp_path, "o-A3", "A3", signals=offset),
        "mid": write_synthetic_run(tmp_path, "m-A4", "A4", signals=mid, lost=4),
    }


def _compare(paths: dict[str, Path], names: list[str], **kw: Any) -> ComparisonResult:
    runs = [load_run(paths[n]) for n in names]
    return compare_runs(runs, load_run(paths["base"]), **kw)


def test_levels_follow_the_rule(runs: dict[str, Path]) -> None:
    rep = _compare(runs, ["repeat", "delayed", "offset", "mid", "small"], signals=[SPEED])
    levels = rep.levels()[SPEED]
    assert levels == {"A2": "middle", "A3": "low", "A4": "low", "A5": "high"}
    res = rep.results[SPEED]
    by = {d.config: d for d in res.deviations}
    assert by["A2"].lag.lag_s == pytest.approx(0.4)
    # 30 s of a delayed drive-cycle trace: a slow deviation whose mean square rests on a few
    # independent episodes (a handful of accelerations); the report says so.
    a2 = by["A2"].decision
    assert a2.low < 0.5556 <= a2.high
    assert "too few independent episodes" in a2.reason and "episodes" in a2.missing
    assert by["A3"].errors.mean_diff == pytest.approx(1.5)
    assert by["A3"].vd_a > 0.5  # shifted up: A3 tends to be larger than A1
    assert by["A4"].decision.low == pytest.approx(0.8)  # an offset is known exactly
    assert by["A5"].decision.high == pytest.approx(0.2) and "shown within" in by["A5"].reason
    assert all(d.decision.tolerance == pytest.approx(0.5556) for d in res.deviations)
    assert "WLTP" in res.tolerance.source
    # One varying repeat: the floor is reported, not used.
    assert res.noise_floor.status == "too few" and res.noise_floor.repeats == 1
    assert any("fewer than 3" in w for w in rep.weaknesses)
    assert res.labels == ("A1", "A2", "A3", "A4", "A5")
    # Table 9 rows of the compared configurations, from link.parquet (A2: 0.4 s + ≤10 ms).
    rtt = {r.config: r for r in rep.roundtrip}
    assert rtt["A2"].packets == N and 0.4 <= rtt["A2"].min_s <= rtt["A2"].max_s <= 0.41
    assert rtt["A1"].runs == 2 and rtt["A1"].max_s == 0.0
    assert rtt["A4"].lost == 4 and rtt["A4"].packets == N


def test_group_tests_agree_with_scipy_on_the_loaded_runs(runs: dict[str, Path]) -> None:
    rep = _compare(runs, ["delayed", "offset", "mid"], signals=["fc_power_w"])
    res = rep.results["fc_power_w"]
    arrays = [load_run(runs[n]).signals["fc_power_w"].to_numpy() for n in
              ("base", "delayed", "offset", "mid")]  # fmt: skip
    assert res.kruskal.statistic == pytest.approx(stats.kruskal(*arrays).statistic, rel=1e-9)
    assert res.levene.statistic == pytest.approx(
        stats.levene(*arrays, center="mean").statistic, rel=1e-9
    )
    assert len(res.pairs) == 6


def test_a_delay_is_low_although_the_mean_hardly_moves(tmp_path: Path) -> None:
    # 120 s: 30 s of these traces hold too few independent episodes for any verdict (MIDDLE).
    n = 12_001
    base = write_synthetic_run(tmp_path, "b-A1", "A1", n=n)
    late = write_synthetic_run(tmp_path, "l-A2", "A2", n=n, delay_s=2.0)
    tol = load_tolerances(overrides={"fc_power_w": 60.0})
    rep = compare_runs([load_run(late)], load_run(base), signals=["fc_power_w"], tolerances=tol)
    dev = rep.results["fc_power_w"].deviations[0]
    assert dev.lag.lag_s == pytest.approx(2.0) and dev.lag.rmse_aligned < 60.0
    assert dev.level == "low" and dev.decision.low > 60.0
    assert rep.tolerances["fc_power_w"].source == "--tolerance"


def test_weaknesses_are_listed(runs: dict[str, Path], tmp_path: Path) -> None:
    aborted = write_synthetic_run(tmp_path, "x-A2", "A2", n=N, status="aborted")
    paths = dict(runs, aborted=aborted)
    rep = _compare(paths, ["mid", "aborted"], signals=[SPEED])
    text = "\n".join(rep.weaknesses)
    assert "run m-A4 (A4): 4 packets lost" in text
    assert "run x-A2 (A2) is aborted: stopped by test" in text
    assert "no repeated A1 runs" in text
    roles = {i.run_id: i.role for i in rep.runs}
    assert roles == {"b-A1": "baseline", "m-A4": "group", "x-A2": "group"}


def test_renderings(runs: dict[str, Path]) -> None:
    rep = _compare(runs, ["repeat", "delayed", "offset"])
    table = render(rep, "table")
    for word in ("Decision rule", "Bonferroni", "alpha 0.05", "b-A1", "Weaknesses",
                 "Std. Test Statistic", "Adj. Sig.", "m/s", "HIGH", "LOW",
                 "Roundtrip delay"):  # fmt: skip
        assert word in table, word
    md = render(rep, "md")
    assert "| Sample1–Sample2 |" in md and md.startswith("# Transparency comparison")
    data = json.loads(render(rep, "json"))
    assert data["levels"]["vehicle_speed_mps"]["A3"] == "low"
    assert data["baseline"]["run_id"] == "b-A1"
    rows = list(csv.DictReader(io.StringIO(render(rep, "csv"))))
    assert {"section", "signal", "unit", "subject", "metric", "value"} == set(rows[0])
    assert any(r["metric"] == "adj_sig" and r["subject"] == "A1-A3" for r in rows)
    scalars = rep.scalars()
    assert all(isinstance(v, float) for v in scalars.values())
    assert scalars["vehicle_speed_mps/A3/level"] == 0.0
    bars = rep.bars()
    assert bars["vehicle_speed_mps/level"] == {"A2": 1.0, "A3": 0.0}
    assert bars["vehicle_speed_mps/rmse"]["A3"] == pytest.approx(1.5)
    assert "A3 low" in rep.summary_text()


def test_refuses_different_cycles(runs: dict[str, Path], tmp_path: Path) -> None:
    other = write_synthetic_run(tmp_path, "c-A2", "A2", n=N, cycle="wltc-class1")
    with pytest.raises(AnalysisError, match=r"run c-A2 drove cycle 'wltc-class1'"):
        compare_runs([load_run(other)], load_run(runs["base"]))


def test_refuses_or_truncates_different_lengths(runs: dict[str, Path], tmp_path: Path) -> None:
    short = write_synthetic_run(tmp_path, "s-A2", "A2", n=N - 500)
    with pytest.raises(AnalysisError, match=r"run s-A2 has 2501 samples .* different lengths"):
        compare_runs([load_run(short)], load_run(runs["base"]))
    rep = compare_runs([load_run(short)], load_run(runs["base"]), truncate=True)
    assert rep.samples == N - 500
    assert any("common first 2501 samples" in w for w in rep.weaknesses)


def test_refuses_missing_signal(runs: dict[str, Path], tmp_path: Path) -> None:
    frame = synthetic_signals(N).drop(columns=["motor_torque_nm"])
    lacking = write_synthetic_run(tmp_path, "n-A2", "A2", signals=frame)
    with pytest.raises(AnalysisError, match=r"run n-A2 has no signal 'motor_torque_nm'"):
        compare_runs([load_run(lacking)], load_run(runs["base"]))


def test_refuses_nan_signal(runs: dict[str, Path], tmp_path: Path) -> None:
    frame = synthetic_signals(N)
    frame.loc[10, "fc_power_w"] = np.nan
    bad = write_synthetic_run(tmp_path, "nan-A2", "A2", signals=frame)
    with pytest.raises(AnalysisError, match=r"run nan-A2: signal 'fc_power_w' has NaN"):
        compare_runs([load_run(bad)], load_run(runs["base"]))


def test_refuses_baseline_of_another_group(runs: dict[str, Path], tmp_path: Path) -> None:
    b2 = write_synthetic_run(tmp_path, "x-B2", "B2", n=N, criterion="B1")
    with pytest.raises(AnalysisError, match=r"run x-B2 \(B2\) has criterion B1.*not in its group"):
        compare_runs([load_run(b2)], load_run(runs["base"]))


def test_reruns_of_one_configuration_are_compared_run_by_run(
    runs: dict[str, Path], tmp_path: Path
) -> None:
    other = write_synthetic_run(tmp_path, "p-A1", "A1", n=N, noise=0.2, seed=3,
                                meta_extra={"preset": {"name": "paper"}})  # fmt: skip
    rep = _compare(dict(runs, other=other), ["repeat", "other"], signals=[SPEED])
    res = rep.results[SPEED]
    assert res.labels == ("A1", "A1#2", "A1#3") and res.noise_floor.status == "unknown"
    assert any("compared run by run" in w for w in rep.weaknesses)
    assert any("has preset 'paper'" in w for w in rep.weaknesses)
    assert rep.verdict.startswith("Verdict vs A1 (b-A1): vehicle_speed_mps (τ 0.5556 m/s): A1#2")
    assert set(result_frames(rep)) >= {"Transparency levels", f"{SPEED}: pairwise (SPSS)"}
    assert render(rep, "md").startswith("# Transparency comparison")
    with pytest.raises(AnalysisError, match="only the baseline b-A1 is given"):
        _compare(runs, ["base"])


def test_refuses_duplicate_runs(runs: dict[str, Path]) -> None:
    with pytest.raises(AnalysisError, match="given twice"):
        _compare(runs, ["delayed", "delayed"])


def test_corrupt_and_missing_files_name_the_run(runs: dict[str, Path]) -> None:
    (runs["delayed"] / "signals.parquet").write_bytes(b"not parquet")
    with pytest.raises(RunStoreError, match=r"run d-A2: signals.parquet is corrupt"):
        _compare(runs, ["delayed"])
    (runs["offset"] / "signals.parquet").unlink()
    with pytest.raises(RunStoreError, match=r"run o-A3: signals.parquet is missing"):
        _compare(runs, ["offset"])
    (runs["repeat"] / "link.parquet").write_bytes(b"nope")
    with pytest.raises(RunStoreError, match=r"run r-A1: link.parquet is corrupt"):
        _compare(runs, ["repeat", "mid"])
    (runs["mid"] / "run.json").write_text("{broken")
    with pytest.raises(RunStoreError, match=r"run.json is corrupt"):
        load_run(runs["mid"])


def test_tolerance_file_and_overrides(tmp_path: Path) -> None:
    f = tmp_path / "tol.toml"
    f.write_text("[tolerances]\nfc_power_w = 123.0\n[rule]\nmax_lag_s = 3\n")
    tol = load_tolerances(f, {"vehicle_speed_mps": 0.1})
    assert (tol.of("fc_power_w").value, tol.of("vehicle_speed_mps").value, tol.max_lag_s) == (
        123.0, 0.1, 3.0,
    )  # fmt: skip
    assert tol.of("fc_power_w").source == str(f)
    assert tol.of("vehicle_speed_mps").source == "--tolerance"
    for text, message in (
        ("[tolerances]\nfc_power_w = -1\n", r"tolerances.fc_power_w must be a positive"),
        ("[rule]\nmiddle_factor = 3\n", r"rule.middle_factor is no longer used"),
        ("[tolerances.x_w]\nshare = 0.1\n", r"tolerances.x_w.rating must be a list"),
        ("[tolerances.x_w]\nvalue = 1\nshare = 0.1\n", r"needs either value or share"),
        ("[tolerances.x_w]\nvalue = 1\ncolour = 2\n", r"unknown key tolerances.x_w.colour"),
        ("[tolerances\n", r"tol.toml"),
    ):
        f.write_text(text)
        with pytest.raises(ConfigError, match=message):
            load_tolerances(f)
    with pytest.raises(AnalysisError, match="no tolerance for signal 'x_w'"):
        load_tolerances().of("x_w")


def test_tolerances_come_from_the_baselines_preset(tmp_path: Path) -> None:
    """Power and torque τ are shares of the preset's ratings, read from run.json."""
    tol = load_tolerances()
    paper_values = {"preset": load_preset("paper").as_dict()}
    paper = load_run(write_synthetic_run(tmp_path, "p-A1", "A1", n=N, meta_extra=paper_values))
    default = load_run(write_synthetic_run(tmp_path, "d-A1", "A1", n=N))
    for run, torque, battery in ((default, 0.05 * 275, 0.05 * 4 * 5120),
                                 (paper, 0.05 * 100, 0.05 * 4 * 800)):  # fmt: skip
        t = tol.of("motor_torque_nm", run.info.preset)  # one in-wheel motor
        assert t.value == pytest.approx(torque) and "motor.peak_torque_nm" in t.source
        total = tol.of("motor_torque_total_nm", run.info.preset).value
        assert total == pytest.approx(4 * torque)
        assert tol.of("battery_power_w", run.info.preset).value == pytest.approx(battery)
        assert tol.of("fc_power_w", run.info.preset).value == pytest.approx(300.0)
    bare = load_run(write_synthetic_run(tmp_path, "x-A1", "A1", n=N,
                                        meta_extra={"preset": {"name": "hand-made"}}))  # fmt: skip
    other = load_run(write_synthetic_run(tmp_path, "y-A2", "A2", n=N))
    with pytest.raises(AnalysisError, match=r"baseline x-A1: run.json has no positive preset "
                       r"value fuel_cell.rated_power_w .*--tolerance fc_power_w="):  # fmt: skip
        compare_runs([other], bare)
    rep = compare_runs([other], bare, signals=[SPEED])  # a value needs no preset
    assert rep.tolerances[SPEED].value == pytest.approx(0.5556)


def test_noise_floor_deterministic_or_used(tmp_path: Path) -> None:
    base = write_synthetic_run(tmp_path, "b-A1", "A1", n=N)
    same = [write_synthetic_run(tmp_path, f"s{k}-A1", "A1", n=N, seed=k) for k in (1, 2)]
    run = write_synthetic_run(tmp_path, "r-A2", "A2", n=N, noise=1.0, seed=9)
    rep = compare_runs([load_run(p) for p in [*same, run]], load_run(base), signals=[SPEED])
    floor = rep.results[SPEED].noise_floor
    assert floor.status == "deterministic" and "bit-identical" in floor.text and floor.rms is None
    assert rep.results[SPEED].deviations[0].decision.quantity == "deviation RMS"
    # Three varying repeats: the level judges the deviation beyond the run-to-run floor.
    # (a bench: every run, the baseline too, has its own noise, SD 0.6 m/s)
    base = write_synthetic_run(tmp_path, "nb-A1", "A1", n=N, noise=12.0, seed=20)
    noisy = [write_synthetic_run(tmp_path, f"n{k}-A1", "A1", n=N, noise=12.0, seed=k)
             for k in (1, 2, 3)]  # fmt: skip
    twin = write_synthetic_run(tmp_path, "t-A2", "A2", n=N, noise=12.0, seed=4)
    rep = compare_runs([load_run(p) for p in [*noisy, twin]], load_run(base), signals=[SPEED])
    res = rep.results[SPEED]
    assert res.noise_floor.status == "used" and res.noise_floor.repeats == 3
    dev = res.deviations[0]
    assert dev.errors.rmse > 0.5556  # the raw deviation exceeds τ: alone it would not be high
    assert dev.decision.quantity == "deviation RMS beyond the noise floor"
    assert dev.decision.low == 0.0 and dev.level != "low"
    # Two varying repeats: reported, not used.
    rep = compare_runs([load_run(p) for p in [*noisy[:2], twin]], load_run(base), signals=[SPEED])
    assert rep.results[SPEED].noise_floor.status == "too few"
    assert rep.results[SPEED].deviations[0].decision.quantity == "deviation RMS"
