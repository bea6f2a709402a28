"""`xilbench runs list|show|export` on real run folders, and the exported .rrd read back."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from console.baselines import load_baselines, set_baseline
from console.cli import main
from sim.errors import RunStoreError
from tests.console.console_helpers import read_scalars, read_text_log


def test_list_shows_runs_newest_first_with_baseline(
    make_run: Callable[..., Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    make_run("20261213-080000-A1-aaaa")
    make_run("20261213-080100-A2-bbbb", config="A2", status="aborted")
    make_run("20261213-080200-A2-cccc", config="A2", status="aborted", reason="bench fault")
    set_baseline(tmp_path / "runs", "A1", "20261213-080000-A1-aaaa")
    assert main(["runs", "--runs-dir", str(tmp_path / "runs"), "list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:4] == ["run", "config", "cycle", "status"]
    assert lines[0].split()[4:6] == ["mode", "duration"]
    # the operator's stop and an abort are told apart (both are status aborted in run.json)
    assert lines[1].startswith("20261213-080200-A2-cccc") and " aborted " in lines[1]
    assert lines[2].startswith("20261213-080100-A2-bbbb") and " stopped " in lines[2]
    assert "accelerated  3.0 s" in lines[2]
    assert lines[3].startswith("20261213-080000-A1-aaaa") and lines[3].endswith("* A1")


def test_show_by_prefix(
    make_run: Callable[..., Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    make_run("20261213-080000-A1-aaaa")
    assert main(["runs", "--runs-dir", str(tmp_path / "runs"), "show", "20261213-0800"]) == 0
    out = capsys.readouterr().out
    assert "signals.parquet   300 rows, 7 columns" in out
    assert "link.parquet      (none)" in out


def test_unknown_run_is_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["runs", "--runs-dir", str(tmp_path), "show", "nope"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "xilbench: error: run nope: no such run folder"


def test_export_rebuilds_recording_from_tables(
    make_run: Callable[..., Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = make_run("20261213-080000-A2-cccc", config="A2", with_link=True)
    out = tmp_path / "review" / "a2.rrd"
    assert (
        main(["runs", "--runs-dir", str(tmp_path / "runs"), "export", run.name, "--rrd", str(out)])
        == 0
    )
    assert capsys.readouterr().out.strip().splitlines()[-1] == str(out)
    t, v = read_scalars(out, "/signals/vehicle_speed_mps")
    np.testing.assert_allclose(t, np.arange(300) * 0.01, atol=1e-9)
    np.testing.assert_allclose(v, 5 + np.sin(t))
    _, rtt = read_scalars(out, "/link/rtt_s")
    assert len(rtt) == 300 - 6  # the lost packets (NaN) are not plotted
    assert np.all((rtt > 0.38) & (rtt < 0.42))
    assert read_text_log(out) == [
        "run 20261213-080000-A2-cccc started",
        "operator marker 1",
        "run complete",
    ]


def test_export_without_signals_fails_cleanly(tmp_path: Path) -> None:
    from console.rerun.export import export_run
    from store import RunWriter, load_run

    w = RunWriter(tmp_path, "r1")
    w.write_meta({"run_id": "r1", "status": "aborted"})
    run = load_run(w.commit())
    with pytest.raises(RunStoreError, match=r"signals\.parquet is missing"):
        export_run(run, tmp_path / "x.rrd")
    assert not (tmp_path / "x.rrd").exists()


def test_baselines_file_roundtrip_and_corrupt(tmp_path: Path) -> None:
    assert load_baselines(tmp_path) == {}
    set_baseline(tmp_path, "A1", "r1")
    assert set_baseline(tmp_path, "B1", "r2") == {"A1": "r1", "B1": "r2"}
    set_baseline(tmp_path, "A1", "r3")
    assert load_baselines(tmp_path) == {"A1": "r3", "B1": "r2"}
    (tmp_path / "baselines.json").write_text("{not json")
    with pytest.raises(RunStoreError, match=r"baselines.json: corrupt"):
        load_baselines(tmp_path)
