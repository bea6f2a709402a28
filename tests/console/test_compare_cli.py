"""`xilbench compare` end to end: formats, files, and one-line errors with a non-zero exit."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from analysis.synthetic import write_synthetic_run
from console.cli import main

N = 2001


@pytest.fixture
def runs_dir(tmp_path: Path) -> Path:
    d = tmp_path / "runs"
    write_synthetic_run(d, "20261213-080000-A1-aaaa", "A1", n=N)
    write_synthetic_run(d, "20261213-081000-A2-bbbb", "A2", n=N, delay_s=0.4, rtt_s=0.4)
    write_synthetic_run(d, "20261213-082000-A3-cccc", "A3", n=N, noise=1.0, lost=2)
    write_synthetic_run(d, "20261213-083000-B2-dddd", "B2", n=N, criterion="B1")
    write_synthetic_run(d, "20261213-084000-A4-eeee", "A4", n=N + 10)
    return d


def test_table_on_terminal(runs_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["compare", "20261213-081", "20261213-082", "--baseline", "20261213-080",
               "--runs-dir", str(runs_dir)])  # fmt: skip
    out = capsys.readouterr().out
    assert rc == 0
    assert "Transparency levels" in out and "Pairwise comparisons" in out
    assert "τ of vehicle_speed_mps: WLTP (UN GTR 15)" in out and "±0.5556 m/s" in out
    assert "run 20261213-082000-A3-cccc (A3): 2 packets lost" in out


def test_json_is_machine_readable(runs_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["compare", "20261213-081", "--baseline", "20261213-080", "--runs-dir",
               str(runs_dir), "--format", "json", "--signals", "fc_power_w,", "--alpha", "0.01",
               "--tolerance", "fc_power_w=100"])  # fmt: skip
    data = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert data["alpha"] == 0.01 and data["signals"] == ["fc_power_w"]
    assert data["tolerances"] == {"fc_power_w": {"value": 100.0, "source": "--tolerance"}}
    assert set(data["levels"]["fc_power_w"]) == {"A2"}
    assert data["level_tolerances"]["fc_power_w"]["value"] == 100.0
    dev = data["results"]["fc_power_w"]["deviations"][0]
    assert dev["decision"]["tolerance"] == 100.0 and dev["decision"]["level"] in (
        "high", "middle", "low",
    )  # fmt: skip
    assert dev["rms_low"] <= dev["errors"]["rmse"]
    assert dev["rms_high"] == "inf" or dev["errors"]["rmse"] <= dev["rms_high"]  # JSON: no inf


def test_output_file_for_md_and_csv(runs_dir: Path, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    for fmt in ("md", "csv"):
        out = tmp_path / f"report.{fmt}"
        rc = main(["compare", str(runs_dir / "20261213-081000-A2-bbbb"), "--baseline",
                   str(runs_dir / "20261213-080000-A1-aaaa"), "--format", fmt, "--output",
                   str(out)])  # fmt: skip
        assert rc == 0 and out.exists()
        assert capsys.readouterr().out.strip() == str(out)
    assert (tmp_path / "report.csv").read_text().startswith("section,signal,unit,subject")
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["20261213-083", "--baseline", "20261213-080"], "has criterion B1"),
        (["20261213-084", "--baseline", "20261213-080"], "different lengths"),
        (["nope", "--baseline", "20261213-080"], "run nope: no such run folder"),
        (["20261213-081", "--baseline", "20261213-080", "--signals", "battery_soc_pct"],
         "has no signal 'battery_soc_pct'"),
        (["20261213-081", "--baseline", "20261213-080", "--alpha", "2"], "--alpha 2.0"),
        (["20261213-081", "--baseline", "20261213-080", "--tolerance", "x"], "NAME=VALUE"),
        (["2026", "--baseline", "20261213-080"], "ambiguous"),
    ],
)  # fmt: skip
def test_bad_input_is_one_line_and_nonzero(
    runs_dir: Path, args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main(["compare", *args, "--runs-dir", str(runs_dir)])
    err = capsys.readouterr().err
    assert rc != 0
    assert message in err and err.count("\n") == 1 and err.startswith("xilbench: error:")


def test_corrupt_parquet_in_a_real_process(runs_dir: Path) -> None:
    (runs_dir / "20261213-081000-A2-bbbb" / "signals.parquet").write_bytes(b"garbage")
    proc = subprocess.run(
        [sys.executable, "-m", "console.cli", "compare", "20261213-081", "--baseline",
         "20261213-080", "--runs-dir", str(runs_dir)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert proc.returncode == 2
    assert "run 20261213-081000-A2-bbbb: signals.parquet is corrupt" in proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert proc.stderr.count("\n") == 1


def test_a_projects_tolerances_file_in_the_runs_folder(
    runs_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (runs_dir / "tolerances.toml").write_text(
        '[tolerances.fc_power_w]\nshare = 0.01\nrating = ["fuel_cell.peak_power_w"]\n'
        'source = "project: 1 % of the stack\'s peak power"\n'
    )
    rc = main(["compare", "20261213-081", "--baseline", "20261213-080", "--runs-dir",
               str(runs_dir), "--format", "json", "--signals", "fc_power_w",
               "--no-rrd"])  # fmt: skip
    data = json.loads(capsys.readouterr().out)
    assert rc == 0
    tau = data["tolerances"]["fc_power_w"]
    assert tau["value"] == pytest.approx(65.0)  # 1 % of the default preset's 6.5 kW
    assert tau["source"].startswith("project: 1 % of the stack's peak power")
    (runs_dir / "tolerances.toml").write_text("[rule]\nmiddle_factor = 2\n")
    rc = main(["compare", "20261213-081", "--baseline", "20261213-080", "--runs-dir",
               str(runs_dir), "--no-rrd"])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "tolerances.toml: rule.middle_factor is no longer used" in err


def test_compare_imports_only_what_it_uses(runs_dir: Path, tmp_path: Path) -> None:
    """The computation reads runs with pyarrow alone (no pandas, ~0.3 s), and writing the
    comparison's recording loads neither pandas (Rerun's value conversion would) nor the run
    machinery (numba, the models: ~0.15 s)."""
    code = (
        "import sys\n"
        "from pathlib import Path\n"
        "from analysis.transparency import compare_paths\n"
        f"r = compare_paths(['20261213-081'], '20261213-080', Path({str(runs_dir)!r}))\n"
        "assert 'pandas' not in sys.modules, 'pandas'\n"
        "from console.comparison_artefact import save_comparison\n"
        f"out = save_comparison(r, Path({str(tmp_path)!r}))\n"
        "assert 'pandas' not in sys.modules, 'pandas while saving'\n"
        "assert 'numba' not in sys.modules and 'link.run' not in sys.modules, 'numba'\n"
        "assert (out / 'comparison.rrd').stat().st_size > 0\n"
        "print(r.levels()['vehicle_speed_mps']['A2'])\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() in ("high", "middle", "low")
