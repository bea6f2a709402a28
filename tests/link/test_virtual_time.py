"""Accelerated networked runs in one process (``link.runs.virtual_run``) against the same runs
over two node processes and Zenoh (``--transport nodes``): the same signals, data ages, link
table and Table 9 figures to the last bit, for the same plan and seed.

Real runs through ``execute_run``, a few simulated seconds each; the node runs start two
processes on 127.0.0.1.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from link.run import RunRequest, StopRequest, execute_run
from sim.errors import ConfigError, RunAbortedError
from store import load_run
from tests.conftest import xilbench

LOSSY = """
[L1]
location = "same"
delay = "lossy, out of order"
environment = "a datagram link that drops and reorders"
coupling = "network"
link = "independent:{profile}"
drivetrain = "model"
criterion = "A1"
"""


def lossy_configs(tmp: Path) -> Path:
    """A profile like A4's with 5 % loss, drawn per exchange (packets overtake each other)."""
    from importlib import resources

    src = resources.files("link.emulation") / "profiles" / "internet-cn-de.toml"
    text = src.read_text()
    assert "loss_rate = 0.0" in text  # positive control: the key this test changes
    profile = tmp / "lossy.toml"
    profile.write_text(text.replace("loss_rate = 0.0", "loss_rate = 0.05"))
    path = tmp / "configs.toml"
    path.write_text(LOSSY.format(profile=profile))
    return path


def run(tmp: Path, config: str, transport: str, seconds: float, **kw: object) -> Path:
    req = RunRequest(
        config=config,
        duration_s=seconds,
        runs_dir=tmp / "runs",
        options={"transport": transport},
        **kw,  # type: ignore[arg-type]
    )
    return execute_run(req)


def assert_same_run(a: Path, b: Path) -> None:
    ra, rb = load_run(a), load_run(b)
    assert ra.meta["transport"] == "in-process" and rb.meta["transport"] == "nodes"
    assert {s["module"] for s in rb.meta["sites"]} == {"I", "II"}  # really two nodes
    assert [s["module"] for s in ra.meta["sites"]] == ["I+II"]
    for table in ("signals", "link"):
        pd.testing.assert_frame_equal(
            pd.read_parquet(a / f"{table}.parquet"),
            pd.read_parquet(b / f"{table}.parquet"),
            check_exact=True,
        )
    for key in ("link", "data_age", "hydrogen", "wltp", "samples", "status"):
        assert ra.meta[key] == rb.meta[key], key
    # virtual time: no paced loop, no health rows either way (the same columns)
    ha, hb = (pd.read_parquet(p / "health.parquet") for p in (a, b))
    assert ha.empty and hb.empty and list(ha.columns) == list(hb.columns)


@pytest.mark.parametrize(
    ("config", "compensation", "seconds"),
    [
        ("A2", "none", 5.0),
        ("A2", "predictor", 5.0),
        ("A2", "model", 5.0),
        ("A4", "model", 5.0),
    ],
)
def test_in_process_equals_two_nodes(
    tmp_path: Path, config: str, compensation: str, seconds: float
) -> None:
    kw = {"compensation": compensation, "seed": 4}
    a = run(tmp_path, config, "in-process", seconds, **kw)
    b = run(tmp_path, config, "nodes", seconds, **kw)
    assert_same_run(a, b)
    signals = pd.read_parquet(a / "signals.parquet")
    assert signals["feedback_age_s"].max() > 0.1  # the link's delay is in the data ages


def test_a_lossy_reordering_link_is_the_same_in_process(tmp_path: Path) -> None:
    cfg = lossy_configs(tmp_path)
    kw = {"compensation": "predictor", "config_file": cfg, "seed": 2}
    a = run(tmp_path, "L1", "in-process", 5.0, **kw)
    b = run(tmp_path, "L1", "nodes", 5.0, **kw)
    link = load_run(a).meta["link"]
    assert link["lost"] > 0 and link["late"] > 0  # the draw drops and reorders
    assert_same_run(a, b)


@pytest.mark.slow
def test_b3_with_the_bench_in_process_equals_two_nodes(tmp_path: Path) -> None:
    ramp = tmp_path / "ramp.csv"
    ramp.write_text("time_s,speed_kmh\n0,0\n0.5,0\n5.5,18\n20,18\n")
    kw = {"cycle": str(ramp), "mode": "accelerated", "seed": 1}
    a = run(tmp_path, "B3", "in-process", 3.0, **kw)
    b = run(tmp_path, "B3", "nodes", 3.0, **kw)
    assert_same_run(a, b)
    meta = load_run(a).meta
    assert meta["bench"]["timing"] == "lockstep" and meta["bench"]["faults_seen"] == []
    assert (a / "can.blf").stat().st_size > 0  # the bench's CAN traffic, as the node logs it


def test_the_default_accelerated_run_is_in_process(tmp_path: Path) -> None:
    path = execute_run(RunRequest(config="A2", duration_s=2.0, runs_dir=tmp_path))
    run_ = load_run(path)
    assert run_.meta["transport"] == "in-process"
    assert not list(path.glob("node-*.log"))  # no node process ran
    assert len(run_.signals) == 201 and run_.meta["link"]["mean_s"] == pytest.approx(0.4)


def test_a_stopped_in_process_run_keeps_its_rows(tmp_path: Path) -> None:
    stop = StopRequest()

    class StopAtFirstRows:
        def on_start(self, *a: object) -> None: ...
        def on_link(self, batch: object) -> None: ...
        def on_event(self, level: str, text: str) -> None: ...
        def on_finish(self, status: str, reason: str | None) -> None: ...

        def on_samples(self, batch: object) -> None:
            stop.request("enough")

    req = RunRequest(config="A2", duration_s=100.0, runs_dir=tmp_path)
    with pytest.raises(RunAbortedError) as err:
        execute_run(req, StopAtFirstRows(), stop)  # type: ignore[arg-type]
    stored = load_run(err.value.run_dir)  # type: ignore[arg-type]
    assert stored.status == "aborted" and stored.meta["reason"] == "enough"
    assert 0 < len(stored.signals) < 10001
    assert stored.signals["time_s"].is_monotonic_increasing


@pytest.mark.parametrize(
    ("options", "mode", "text"),
    [
        ({"transport": "carrier-pigeon"}, "accelerated", "--transport 'carrier-pigeon'"),
        ({"transport": "x" * 10_000}, "accelerated", "expected in-process or nodes"),
        ({"transport": ""}, "accelerated", "--transport ''"),
        ({"transport": "in-process"}, "realtime", "--transport in-process: only"),
    ],
)
def test_a_bad_transport_is_refused_before_any_folder(
    tmp_path: Path, options: dict[str, str], mode: str, text: str
) -> None:
    req = RunRequest(config="A2", duration_s=1.0, runs_dir=tmp_path, options=options, mode=mode)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=text.replace("(", r"\(")) as err:
        execute_run(req)
    assert "\n" not in str(err.value) and len(str(err.value)) < 300
    assert not tmp_path.exists() or not any(tmp_path.iterdir())


def test_a_bad_transport_on_the_command_line(tmp_path: Path) -> None:
    """(``--transport nodes`` from the command line: ``test_run_folder_modes``.)"""
    bad = xilbench("run", "A2", "--transport", "pigeon", "--runs-dir", tmp_path, check=False)
    assert bad.returncode == 2 and "--transport" in bad.stderr


def test_a_bench_that_does_not_start_leaves_no_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """(The software bench failing to start, made to: a real start failure needs a broken
    install.) Nothing ran, so nothing is kept: no run folder, no partial one."""
    from hw.session import BenchSession
    from sim.errors import BenchError

    def refuse(*a: object, **kw: object) -> None:
        raise BenchError("the software bench did not start")

    monkeypatch.setattr(BenchSession, "open", refuse)
    req = RunRequest(config="B2", duration_s=1.0, runs_dir=tmp_path, mode="accelerated")
    with pytest.raises(BenchError, match="did not start"):
        execute_run(req)
    assert list(tmp_path.iterdir()) == []
