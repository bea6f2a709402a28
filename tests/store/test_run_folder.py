"""Writing and reading run folders: commit, lookup by id prefix, tables and their columns."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from sim.errors import RunStoreError
from store import RUN_JSON, SIGNALS, CycleInfo, RunMeta, RunWriter, iter_runs, load_run


def meta(run_id: str) -> RunMeta:
    return RunMeta(
        run_id=run_id, config={"name": "A1"}, cycle=CycleInfo(name="wltc-class3b"),
        preset={"name": "default"}, mode="accelerated", seed=0, duration_s=1.0,
        started_at="2026-01-01T00:00:00+00:00", status="complete",
    )  # fmt: skip


SIGNAL_FRAME = pd.DataFrame(
    {"time_s": [0.0, 0.01, 0.02], "vehicle_speed_mps": [0.0, 0.1, 0.2], "fc_power_w": [1.0, 2, 3]}
)


def committed(runs: Path, run_id: str, signals: pd.DataFrame | None = SIGNAL_FRAME) -> Path:
    w = RunWriter(runs, run_id)
    if signals is not None:
        w.write_table("signals", signals)
    w.write_meta(meta(run_id))
    return w.commit()


def test_commit_refuses_without_run_json(tmp_path: Path) -> None:
    w = RunWriter(tmp_path, "r-1")
    w.write_table("signals", SIGNAL_FRAME)
    with pytest.raises(RunStoreError, match=r"^run r-1: run\.json was never written$"):
        w.commit()
    # Still hidden: nothing under the final name, nothing a reader lists.
    assert not (tmp_path / "r-1").exists() and w.dir.name == ".r-1.partial"
    assert list(iter_runs(tmp_path)) == []
    w.write_meta(meta("r-1"))
    assert w.commit() == tmp_path / "r-1"
    assert sorted(p.name for p in (tmp_path / "r-1").iterdir()) == [RUN_JSON, SIGNALS]
    assert [r.run_id for r in iter_runs(tmp_path)] == ["r-1"]


def test_a_run_id_is_written_once(tmp_path: Path) -> None:
    committed(tmp_path, "r-1")
    with pytest.raises(RunStoreError, match="already exists"):
        RunWriter(tmp_path, "r-1")


def test_discard_leaves_nothing(tmp_path: Path) -> None:
    w = RunWriter(tmp_path, "r-1")
    w.write_table("signals", SIGNAL_FRAME)
    w.discard()
    assert list(tmp_path.iterdir()) == []


def test_load_run_by_path_id_and_unique_prefix(tmp_path: Path) -> None:
    a = committed(tmp_path, "20260101-000000-A1-aaaa")
    committed(tmp_path, "20260101-000000-A2-bbbb")
    assert load_run(a).path == a
    assert load_run("20260101-000000-A1-aaaa", tmp_path).path == a
    assert load_run("20260101-000000-A1", tmp_path).path == a
    assert load_run("20260101-000000-A1", tmp_path).run_id == "20260101-000000-A1-aaaa"


def test_load_run_by_ambiguous_prefix_names_the_prefix(tmp_path: Path) -> None:
    committed(tmp_path, "20260101-000000-A1-aaaa")
    committed(tmp_path, "20260101-000000-A2-bbbb")
    with pytest.raises(RunStoreError) as err:
        load_run("20260101", tmp_path)
    assert str(err.value) == f"run id '20260101' is ambiguous in {tmp_path}"


def test_load_run_unknown_and_broken(tmp_path: Path) -> None:
    with pytest.raises(RunStoreError, match=r"^run nope: no such run folder$"):
        load_run("nope", tmp_path)
    (tmp_path / "empty").mkdir()
    with pytest.raises(RunStoreError, match=r"^run empty: run\.json is missing$"):
        load_run("empty", tmp_path)
    (tmp_path / "garbled").mkdir()
    (tmp_path / "garbled" / RUN_JSON).write_text("{not json")
    with pytest.raises(RunStoreError, match=r"^run garbled: run\.json is corrupt"):
        load_run("garbled", tmp_path)
    (tmp_path / "list").mkdir()
    (tmp_path / "list" / RUN_JSON).write_text("[1]")
    with pytest.raises(RunStoreError, match=r"^run list: run\.json is not an object$"):
        load_run("list", tmp_path)
    # A listing skips what cannot be read instead of failing.
    committed(tmp_path, "ok")
    assert [r.run_id for r in iter_runs(tmp_path)] == ["ok"]


def test_table_with_columns_reads_only_those(tmp_path: Path) -> None:
    run = load_run(committed(tmp_path, "r-1"))
    part = run.table("signals", columns=["time_s", "fc_power_w"])
    assert list(part.columns) == ["time_s", "fc_power_w"]
    assert part["fc_power_w"].tolist() == [1.0, 2.0, 3.0]
    # A partial read is not kept as if it were the table.
    assert list(run.signals.columns) == ["time_s", "vehicle_speed_mps", "fc_power_w"]
    assert run.table_columns("signals") == ["time_s", "vehicle_speed_mps", "fc_power_w"]


def test_table_with_columns_reads_only_those_from_the_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    run = load_run(committed(tmp_path, "r-1"))
    asked: list[object] = []
    real = pd.read_parquet

    def spy(path: Path, columns: list[str] | None = None, **kw: Any) -> pd.DataFrame:
        asked.append(columns)
        return real(path, columns=columns, **kw)

    monkeypatch.setattr(pd, "read_parquet", spy)
    run.table("signals", columns=["vehicle_speed_mps"])
    assert asked == [["vehicle_speed_mps"]]


def test_table_with_columns_from_memory_and_a_missing_column(tmp_path: Path) -> None:
    run = load_run(committed(tmp_path, "r-1"))
    whole = run.signals
    assert run.table("signals") is whole
    assert run.table("signals", columns=["fc_power_w"])["fc_power_w"].tolist() == [1.0, 2.0, 3.0]
    with pytest.raises(RunStoreError, match=r"^run r-1: signals\.parquet has no 'rtt_s'$"):
        run.table("signals", columns=["rtt_s"])
    fresh = load_run(tmp_path / "r-1")
    with pytest.raises(RunStoreError, match=r"^run r-1: signals\.parquet is corrupt: "):
        fresh.table("signals", columns=["rtt_s"])


def test_arrays_read_columns_without_pandas_and_equal_the_table(tmp_path: Path) -> None:
    links = pd.DataFrame({"rtt_s": [0.4, 0.41, 0.39], "lost": [False, True, False]})
    w = RunWriter(tmp_path, "r-1")
    w.write_table("signals", SIGNAL_FRAME)
    w.write_table("link", pd.concat([links] * 5, ignore_index=True).iloc[2:])  # bits off 0
    w.write_meta(meta("r-1"))
    run = load_run(w.commit())
    got = run.arrays("link", ["lost", "rtt_s"])  # from the file
    assert got["lost"].dtype == bool and got["rtt_s"].dtype == np.float64
    assert got["lost"].tolist() == run.link["lost"].tolist()
    assert got["rtt_s"].tolist() == run.link["rtt_s"].tolist()
    again = run.arrays("link", ["rtt_s"])  # from the table now in memory
    again["rtt_s"][0] = got["rtt_s"][0] = -1.0  # writable copies
    assert run.link["rtt_s"].iloc[0] == 0.39
    with pytest.raises(RunStoreError, match=r"^run r-1: signals\.parquet has no 'rtt_s'$"):
        load_run(tmp_path / "r-1").arrays("signals", ["time_s", "rtt_s"])


def test_a_missing_table_names_the_run(tmp_path: Path) -> None:
    run = load_run(committed(tmp_path, "r-1", signals=None))
    assert not run.has("signals")
    with pytest.raises(RunStoreError, match=r"^run r-1: signals\.parquet is missing$"):
        _ = run.signals
    with pytest.raises(RunStoreError, match=r"^run r-1: signals\.parquet is missing$"):
        run.table_columns("signals")


@pytest.mark.parametrize(
    "damage",
    [
        lambda data: b"this is not parquet\nat all\n",
        lambda data: data[: len(data) // 2],
        lambda data: data[:4] + b"\x00" * (len(data) - 8) + data[-4:],
    ],
    ids=["garbage", "truncated", "zeroed"],
)
def test_a_corrupt_parquet_is_one_line_naming_the_run(
    tmp_path: Path, damage: Callable[[bytes], bytes]
) -> None:
    folder = committed(tmp_path, "r-corrupt")
    path = folder / SIGNALS
    path.write_bytes(damage(path.read_bytes()))
    for read in (
        lambda run: run.signals,
        lambda run: run.table("signals", columns=["time_s"]),
        lambda run: run.table_columns("signals"),
        lambda run: run.arrays("signals", ["time_s"]),
    ):
        with pytest.raises(RunStoreError) as err:
            read(load_run(folder))
        message = str(err.value)
        assert message.startswith("run r-corrupt: signals.parquet is corrupt: "), message
        assert "\n" not in message


def test_an_exact_run_id_wins_over_the_longer_id_it_is_a_prefix_of(tmp_path: Path) -> None:
    short = committed(tmp_path, "20260101-000000-A1-aaaa")
    longer = committed(tmp_path, "20260101-000000-A1-aaaa2")
    assert load_run("20260101-000000-A1-aaaa", tmp_path).path == short
    assert load_run("20260101-000000-A1-aaaa2", tmp_path).path == longer
    with pytest.raises(RunStoreError, match="is ambiguous"):
        load_run("20260101-000000-A1-a", tmp_path)


def test_a_run_id_is_a_name_not_a_pattern(tmp_path: Path) -> None:
    committed(tmp_path, "r-1")
    with pytest.raises(RunStoreError, match=r"^run \*: no such run folder$"):
        load_run("*", tmp_path)


def test_an_exact_partial_id_wins_too(tmp_path: Path) -> None:
    from store import find_partial

    for run_id in ("r-1", "r-10"):
        w = RunWriter(tmp_path, run_id)
        w.write_meta(meta(run_id))
        w.release()
    assert find_partial("r-1", tmp_path).name == ".r-1.partial"
    with pytest.raises(RunStoreError, match="ambiguous among the partial runs"):
        find_partial("r-", tmp_path)


def test_scan_and_check_tell_broken_folders_from_runs(tmp_path: Path) -> None:
    """A listing sees every run folder; a broken one with why, read from run.json and the
    Parquet footers only."""
    from store import BrokenRun, check_run, scan_runs

    committed(tmp_path, "a-ok")
    committed(tmp_path, "b-none", signals=None)
    (committed(tmp_path, "c-garbled") / SIGNALS).write_bytes(b"garbage")
    (committed(tmp_path, "d-json") / RUN_JSON).write_bytes(b"\xff\xfe{")
    (tmp_path / "e-not-a-run").mkdir()
    entries = list(scan_runs(tmp_path))
    assert [e.path.name for e in entries] == ["a-ok", "b-none", "c-garbled", "d-json"]
    assert isinstance(entries[3], BrokenRun)
    assert entries[3].reason.startswith("run.json is corrupt: ")
    assert [check_run(e) for e in entries[:3]] == [  # type: ignore[arg-type]
        None,
        "signals.parquet is missing",
        "signals.parquet is corrupt: Parquet file size is 7 bytes, smaller than the minimum "
        "file footer (8 bytes)",
    ]
    assert [r.run_id for r in iter_runs(tmp_path)] == ["a-ok", "b-none", "c-garbled"]
