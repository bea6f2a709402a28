"""run.json as typed data: ``RunMeta`` round trips, and what it refuses (naming file and key)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from sim.errors import RunStoreError
from store import CycleInfo, LinkSummary, RunMeta, RunWriter, load_run


def full_meta(**kw: Any) -> RunMeta:
    values: dict[str, Any] = {
        "run_id": "20260101-000000-A2-beef",
        "config": {"name": "A2", "criterion": "A1", "delay": "0.4"},
        "cycle": CycleInfo(
            name="wltc-class3b",
            source="sim/cycles/wltc.csv",
            duration_s=1800.0,
            distance_m=23266.0,
            speed_sum_kmh=837640.0,
            checksum="ab" * 32,
        ),
        "preset": {"name": "default", "source": "sim/presets/default.toml", "mass_kg": 1800.0},
        "mode": "accelerated",
        "seed": 7,
        "duration_s": 1800.0,
        "started_at": "2026-01-01T00:00:00+00:00",
        "software": {"xilbench": "0.1.0"},
        "status": "complete",
        "ended_at": "2026-01-01T00:00:06+00:00",
        "samples": 180001,
        "simulated_s": 1800.0,
        "wall_time_s": 6.0,
        "realtime_factor": 300.0,
        "wltp": {"violations": 0},
        "link": LinkSummary(
            packets=10,
            received=9,
            lost=1,
            late=2,
            min_s=0.4,
            max_s=0.41,
            mean_s=0.405,
            std_s=0.002,
            p50_s=0.405,
            p99_s=0.41,
        ),
        "health": {"I": {"overruns": 1}, "II": {"overruns": 2}},
        "energy": {"h2_g": 123.0},
        "hydrogen": {"raw_kg_per_100km": 0.4, "soc_corrected_kg_per_100km": 1.0},
        "sites": [{"node": "I", "host": "a"}],
        "extra": {"observer": {"note": "kept"}, "future_key": [1, 2]},
    }
    return RunMeta(**(values | kw))


def test_round_trip_keeps_every_field_and_unknown_keys() -> None:
    meta = full_meta()
    stored = json.loads(json.dumps(meta.to_json()))
    # Unknown keys sit at the top level of run.json, beside the known ones, not under "extra".
    assert stored["observer"] == {"note": "kept"} and stored["future_key"] == [1, 2]
    assert "extra" not in stored
    back = RunMeta.from_json(stored)
    assert back == meta
    assert back.extra == {"observer": {"note": "kept"}, "future_key": [1, 2]}
    assert back.to_json() == stored
    assert back.config_name == "A2" and back.criterion == "A1" and back.overruns == 3


def test_round_trip_without_a_link_and_with_a_link_model() -> None:
    direct = full_meta(link=None, extra={})
    assert RunMeta.from_json(json.loads(json.dumps(direct.to_json()))) == direct
    emulated = full_meta(link=LinkSummary(packets=1, received=1, model="fixed 0.4 s"))
    stored = json.loads(json.dumps(emulated.to_json()))
    assert stored["link"]["model"] == "fixed 0.4 s"
    assert RunMeta.from_json(stored) == emulated


def test_round_trip_through_a_committed_run_folder(tmp_path: Path) -> None:
    meta = full_meta()
    w = RunWriter(tmp_path, meta.run_id)
    w.write_meta(meta)
    run = load_run(w.commit())
    assert run.info == meta
    assert run.meta["future_key"] == [1, 2]


@pytest.mark.parametrize("key", ["run_id", "config", "cycle"])
def test_a_missing_required_key_is_refused_naming_file_and_key(key: str) -> None:
    obj = full_meta().to_json()
    del obj[key]
    with pytest.raises(RunStoreError, match=rf"^run\.json: missing key '{key}'$"):
        RunMeta.from_json(obj)


@pytest.mark.parametrize("key", ["config", "preset"])
@pytest.mark.parametrize("value", [["A1"], "A1", 3, None])
def test_a_non_object_config_or_preset_is_refused_naming_file_and_key(
    key: str, value: object
) -> None:
    obj = full_meta().to_json() | {key: value}
    with pytest.raises(RunStoreError, match=rf"^run\.json: '{key}' must be an object$"):
        RunMeta.from_json(obj)


def test_a_stored_run_json_names_the_run_and_the_file(tmp_path: Path) -> None:
    obj = full_meta().to_json()
    del obj["run_id"]
    bad_config = full_meta().to_json() | {"config": "A1"}
    for name, content in (("no-id", obj), ("bad-config", bad_config)):
        w = RunWriter(tmp_path, name)
        w.write_meta(content)
        w.commit()
    with pytest.raises(RunStoreError) as err:
        _ = load_run(tmp_path / "no-id").info
    assert str(err.value) == "run no-id: run.json: missing key 'run_id'"
    with pytest.raises(RunStoreError) as err:
        _ = load_run(tmp_path / "bad-config").info
    assert str(err.value) == "run bad-config: run.json: 'config' must be an object"


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"run_id": 12}, "run_id and status must be strings"),
        ({"cycle": 3}, "must be an object"),
        ({"link": [1]}, "'link' must be an object"),
    ],
)
def test_mistyped_values_are_refused(change: dict[str, Any], message: str) -> None:
    with pytest.raises(RunStoreError, match=message):
        RunMeta.from_json(full_meta().to_json() | change, "runs/x/run.json")


def test_not_an_object_at_all() -> None:
    with pytest.raises(RunStoreError, match=r"^runs/x/run\.json is not an object$"):
        RunMeta.from_json([1, 2], "runs/x/run.json")


def test_an_older_run_json_reads_with_question_marks() -> None:
    meta = RunMeta.from_json({"run_id": "old", "config": {"name": "A1"}, "cycle": "wltc"})
    assert meta.cycle == CycleInfo(name="wltc") and meta.mode == "?"
    assert meta.preset_name == "?" and meta.criterion == "?" and meta.overruns is None


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"suspect": "yes"}, "'suspect' must be an object or null"),
        ({"suspect": 3}, "'suspect' must be an object or null"),
        ({"health": [1, 2]}, "'health' must be an object or null"),
        ({"suspect": {"reasons": "forged"}}, "'suspect.reasons' must be a list of strings"),
        ({"suspect": {"reasons": [1]}}, "'suspect.reasons' must be a list of strings"),
        ({"seed": 1.5}, "'seed' must be an integer"),
        ({"seed": True}, "'seed' must be an integer"),
        ({"samples": "300"}, "'samples' must be an integer or null"),
        ({"simulated_s": [1]}, "'simulated_s' must be a number or null"),
        ({"sites": [1]}, "'sites' must be a list of objects"),
        ({"reason": 3}, "'reason' must be a string or null"),
        ({"cycle": {"name": 3}}, "'cycle.name' must be a string"),
        ({"cycle": {"name": "c", "duration_s": "long"}}, "'cycle.duration_s' must be a number"),
        ({"link": {"lost": "7"}}, "'link.lost' must be an integer"),
        ({"link": {"p99_s": "slow"}}, "'link.p99_s' must be a number or null"),
    ],
)
def test_each_field_is_type_checked_naming_file_and_field(
    change: dict[str, Any], message: str
) -> None:
    with pytest.raises(RunStoreError) as err:
        RunMeta.from_json(full_meta().to_json() | change, "runs/x/run.json")
    assert str(err.value) == f"runs/x/run.json: {message}"


def test_numbers_may_be_integers_and_nulls_where_optional() -> None:
    """JSON has one number type; an older writer left optional values null."""
    obj = full_meta().to_json() | {"duration_s": 1800, "wall_time_s": None, "suspect": None}
    assert RunMeta.from_json(obj).duration_s == 1800
