"""Whole-or-nothing files: nothing half-written and no temporary file is ever left behind."""

from __future__ import annotations

from pathlib import Path

import pytest

from sim.errors import RunStoreError
from store.files import publish_dir, write_bytes_atomic, write_text_atomic


def test_write_text_atomic_leaves_only_the_target(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "run.json"
    assert write_text_atomic(target, "first ü") == target
    assert target.read_text(encoding="utf-8") == "first ü"
    # Replacing an existing file: the new content, still nothing beside it.
    write_text_atomic(target, "second")
    assert target.read_text(encoding="utf-8") == "second"
    assert sorted(p.name for p in target.parent.iterdir()) == ["run.json"]
    write_bytes_atomic(tmp_path / "sub" / "b.bin", b"\x00\x01")
    assert sorted(p.name for p in target.parent.iterdir()) == ["b.bin", "run.json"]


def test_write_text_atomic_under_a_file_names_the_path(tmp_path: Path) -> None:
    (tmp_path / "blocker").write_text("a file where a folder should be")
    target = tmp_path / "blocker" / "run.json"
    with pytest.raises(RunStoreError) as err:
        write_text_atomic(target, "x")
    message = str(err.value)
    assert message.startswith(f"cannot write {target}: ") and "\n" not in message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["blocker"]


def test_a_failing_writer_removes_its_temporary_file(tmp_path: Path) -> None:
    from store.files import write_atomic

    def half_then_fail(tmp: Path) -> None:
        tmp.write_text("half")
        raise OSError(28, "No space left on device")

    with pytest.raises(RunStoreError, match="No space left on device"):
        write_atomic(tmp_path / "signals.parquet", half_then_fail)
    assert list(tmp_path.iterdir()) == []


def test_publish_dir_replaces_an_older_folder_whole(tmp_path: Path) -> None:
    final = tmp_path / "report"
    final.mkdir()
    (final / "stale.txt").write_text("old")
    staging = tmp_path / ".report.new"
    staging.mkdir()
    (staging / "study.md").write_text("new")
    assert publish_dir(staging, final) == final
    assert sorted(p.name for p in final.iterdir()) == ["study.md"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]
