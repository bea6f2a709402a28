"""B1–B3 end to end: the real `xilbench run` with the MiniHiL bench in the loop, in real time.

Every run starts two node processes (Zenoh on 127.0.0.1) and Module II's node starts the
embedded software bench: its bridge on a private Unix socket and the bench emulator, two more
processes. Short ramp cycles (no WLTC idle at the start) so the vehicle
moves within seconds.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from tests.conftest import run_folder, xilbench

# Real-time bench runs (nodes, the bench's bridge and emulator in real-time classes) have the
# host to themselves: beside other tests a 2-core machine stalls them past the bench's 50 ms
# watchdog or a node's start-up wait (tests/wallclock.py).
pytestmark = [pytest.mark.slow, pytest.mark.wallclock]

BENCH_COLUMNS = ("bench_shaft_speed_rpm", "bench_drive_torque_nm", "bench_load_torque_nm")


@pytest.fixture
def ramp(tmp_path: Path) -> Path:
    # Stand 0.5 s, then 1 m/s² up to 5 m/s.
    path = tmp_path / "ramp.csv"
    path.write_text("time_s,speed_kmh\n0,0\n0.5,0\n5.5,18\n20,18\n")
    return path


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie (exited, not yet reaped by its parent) is gone for our purpose.
    stat = Path(f"/proc/{pid}/stat")
    return not (stat.exists() and stat.read_text().split(") ")[-1].startswith("Z"))


def _all_pids(meta: dict) -> list[int]:
    pids = [int(site["pid"]) for site in meta["sites"] if site.get("pid")]
    return pids + [int(p) for p in meta["bench"]["embedded_pids"].values()]


@contextlib.contextmanager
def _cli(cmd: list[str], **kwargs: Any) -> Iterator[subprocess.Popen[str]]:
    """``xilbench`` as a child with its output piped; killed if a test step fails, and its
    pipes closed on every path (an unclosed pipe surfaces later as another test's warning)."""
    with subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs
    ) as proc:
        try:
            yield proc
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()


def _started(proc: subprocess.Popen[str], runs: Path, wait_s: float = 90.0) -> str:
    """Node II's log once its loop runs in real time; a run that ends or stalls first fails
    with what the command and its nodes said."""
    deadline = time.monotonic() + wait_s
    text = ""
    while time.monotonic() < deadline and proc.poll() is None:
        logs = list(runs.glob(".*.partial/node-II.log")) if runs.exists() else []
        text = logs[0].read_text() if logs else ""
        if "started (realtime)" in text:
            return text
        time.sleep(0.1)
    if proc.poll() is None:
        proc.kill()
    _, err = proc.communicate(timeout=30)
    logs = (
        {p.name: p.read_text()[-1500:] for p in runs.glob("*/node-*.log")} if runs.exists() else {}
    )
    raise AssertionError(f"the run did not start: exit {proc.returncode}\n{err[-3000:]}\n{logs}")


def test_b1_real_time_with_the_embedded_bench(tmp_path: Path, ramp: Path) -> None:
    runs = tmp_path / "runs"
    # No --mode: a bench configuration runs in real time.
    proc = xilbench("run", "B1", "--cycle", ramp, "--duration", "3", "--runs-dir", runs, "--quiet")
    run = run_folder(proc)
    meta = json.loads((run / "run.json").read_text())
    assert meta["status"] == "complete" and meta["mode"] == "realtime"
    bench = meta["bench"]
    assert bench["embedded"] is True and bench["faults_seen"] == []
    assert bench["missed_frames"] == 0 and bench["error_frames"] == 0
    # A clean bus: nothing rejected, no foreign command frame (the host's own are not
    # echoed back to it), and so not suspect.
    assert bench["rejected_frames"] == 0 and meta.get("suspect") is None
    assert bench["bad_frames"]["foreign_commands"] == {"valid_checksum": 0, "bad": 0}
    assert bench["status"]["BENCH_STATUS_MECH"]["accepted"] > 100  # 3 s at 100 Hz
    assert bench["command"]["sent"] > 100
    assert bench["safe_stops"].get("close") == 1  # zero torque at the end
    assert bench["scaling"]  # the factors between vehicle and bench
    signals = pd.read_parquet(run / "signals.parquet")
    assert set(BENCH_COLUMNS) <= set(signals.columns)
    assert len(signals) == 301
    end = signals.iloc[-1]
    # The vehicle follows the ramp (2.5 m/s at 3 s) and the shaft turns with it.
    assert end["vehicle_speed_mps"] == pytest.approx(2.5, abs=0.8)
    assert end["bench_shaft_speed_rpm"] > 100
    assert signals["bench_drive_torque_nm"].max() > 0
    assert (run / "can.blf").stat().st_size > 0
    health = pd.read_parquet(run / "health.parquet")
    assert set(health["node"]) == {"I", "II"}
    # Nothing left running: both nodes, the can_remote server and the emulator.
    time.sleep(0.2)
    assert [pid for pid in _all_pids(meta) if _alive(pid)] == []


def test_bench_kill_aborts_the_b2_run_with_data_kept(tmp_path: Path, ramp: Path) -> None:
    """B2 (0.2 s each way): the roundtrip is 0.4 s; kill -9 of the bench emulator aborts it."""
    runs = tmp_path / "runs"
    cmd = [sys.executable, "-m", "console.cli", "run", "B2", "--cycle", str(ramp)]
    cmd += ["--duration", "15", "--runs-dir", str(runs), "--quiet"]
    with _cli(cmd) as proc:
        found = re.search(r"emulator pid (\d+)", _started(proc, runs))
        assert found, "node II did not log its emulator"
        time.sleep(2.5)  # real time: 2.5 s of the run, a few roundtrips of 0.4 s
        os.kill(int(found.group(1)), signal.SIGKILL)
        out, err = proc.communicate(timeout=60)
    assert proc.returncode != 0
    assert "Traceback" not in err
    run = run_folder(subprocess.CompletedProcess(cmd, proc.returncode, out, err))
    meta = json.loads((run / "run.json").read_text())
    assert meta["status"] == "aborted"
    reason = meta["reason"]
    assert "MiniHiL bench" in reason and "zero torque" in reason and "no status frame" in reason
    assert "MiniHiL bench" in err  # the operator is told in the same words
    # Data up to the fault is kept, bench health included.
    signals = pd.read_parquet(run / "signals.parquet")
    assert 100 < len(signals) < 1501 and set(BENCH_COLUMNS) <= set(signals.columns)
    assert meta["bench"]["embedded"] is True
    link = pd.read_parquet(run / "link.parquet")
    rtt = link["rtt_s"].dropna().to_numpy()
    assert len(rtt) > 50
    assert np.median(rtt) == pytest.approx(0.4, abs=0.05)
    time.sleep(0.2)
    assert [pid for pid in _all_pids(meta) if _alive(pid)] == []


def test_a_can_adapter_refuses_accelerated_mode(tmp_path: Path) -> None:
    proc = xilbench(
        "run", "B1", "--mode", "accelerated", "--can-interface", "pcan",
        "--can-channel", "PCAN_USBBUS1", "--runs-dir", tmp_path, check=False,
    )  # fmt: skip
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert "real time only" in proc.stderr and "--mode realtime" in proc.stderr
    assert "PCAN_USBBUS1" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not any(tmp_path.iterdir())


def test_can_options_are_checked(tmp_path: Path) -> None:
    proc = xilbench(
        "run", "B1", "--can-interface", "socketcan", "--runs-dir", tmp_path, check=False
    )
    assert proc.returncode != 0 and "--can-channel is missing" in proc.stderr
    proc = xilbench(
        "run", "A2", "--can-interface", "pcan", "--can-channel", "PCAN_USBBUS1",
        "--runs-dir", tmp_path, check=False,
    )  # fmt: skip
    assert proc.returncode != 0 and "has no bench" in proc.stderr
    assert not any(tmp_path.iterdir())


ORPHAN_SCRIPT = """
import sys, time
from hw.launch import embedded_bench
with embedded_bench() as bench:
    print(bench.server_pid, bench.emulator_pid, flush=True)
    time.sleep(60)
"""


def test_embedded_bench_dies_with_its_owner() -> None:
    """kill -9 of the process that started the embedded bench (a Module II node) leaves no
    can_remote server or emulator behind: its clean-up never runs, the kernel's does."""
    owner = subprocess.Popen(
        [sys.executable, "-c", ORPHAN_SCRIPT], stdout=subprocess.PIPE, text=True
    )
    try:
        assert owner.stdout is not None
        pids = [int(p) for p in owner.stdout.readline().split()]
        assert len(pids) == 2 and all(_alive(p) for p in pids)
    finally:
        owner.kill()
        owner.wait(10)
        if owner.stdout is not None:
            owner.stdout.close()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.05)
    assert [p for p in pids if _alive(p)] == []


def test_b3_with_the_bench_at_the_remote_site(tmp_path: Path, ramp: Path) -> None:
    """Site B runs `xilbench node II --can-interface ... --can-channel ...` next to its bench
    (here: the software bench on its bridge); site A runs `xilbench run B3`."""
    from host.ports import free_port
    from hw.launch import embedded_bench

    ep = f"tcp/127.0.0.1:{free_port()}"
    site_log = tmp_path / "site-b.blf"
    with embedded_bench() as bench:
        node = subprocess.Popen(
            [sys.executable, "-m", "link.node", "II", "--listen", ep,
             "--can-interface", bench.spec.interface, "--can-channel", bench.spec.channel,
             "--can-log", str(site_log), "--wait", "60", "--insecure"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        try:
            proc = xilbench(
                "run", "B3", "--cycle", ramp, "--duration", "2", "--option", f"endpoint={ep}",
                "--option", "insecure=1", "--runs-dir", tmp_path / "runs", "--quiet",
            )  # fmt: skip
            assert node.wait(15) == 0  # the remote node ran its run and left
        finally:
            if node.poll() is None:
                node.kill()
                node.wait(10)
        run = run_folder(proc)
        meta = json.loads((run / "run.json").read_text())
        assert meta["status"] == "complete" and meta["link"]["model"] == "real network"
        assert meta["bench"]["embedded"] is False
        assert meta["bench"]["bus"]["channel"] == bench.spec.channel
        sites = {s["module"]: s for s in meta["sites"]}
        assert sites["II"]["site"] == "remote"
        signals = pd.read_parquet(run / "signals.parquet")
        assert len(signals) == 201 and set(BENCH_COLUMNS) <= set(signals.columns)
        # The CAN log is written at the bench's site, not into the controller's run folder.
        assert site_log.stat().st_size > 0 and not (run / "can.blf").exists()
        # The node did not start this bench, so it left it running (at zero torque).
        assert _alive(bench.emulator_pid) and _alive(bench.server_pid)


def test_losing_module_i_stops_the_bench(tmp_path: Path, ramp: Path) -> None:
    """kill -9 of node I (the link to the other site is gone): node II puts the bench to zero
    torque and stops it; the run is aborted in plain words with the data and bench health."""
    import threading

    from link.run import RunRequest, execute_run
    from sim.errors import RunAbortedError
    from tests.linkhelp import Recorder

    rec = Recorder()
    req = RunRequest(
        config="B1", cycle=str(ramp), duration_s=15, mode="realtime", runs_dir=tmp_path
    )
    box: dict[str, BaseException] = {}

    def run() -> None:
        try:
            execute_run(req, rec)
        except BaseException as err:  # handed to the test thread
            box["err"] = err

    thread = threading.Thread(target=run)
    thread.start()
    assert rec.samples.wait(60), rec.events  # 1 s of real-time data has been merged
    os.kill(rec.pid("I"), signal.SIGKILL)
    thread.join(60)
    err = box.get("err")
    assert isinstance(err, RunAbortedError) and err.run_dir is not None
    meta = json.loads((Path(str(err.run_dir)) / "run.json").read_text())
    assert meta["status"] == "aborted" and "lost node I" in meta["reason"]
    assert any(level == "error" and "lost node I" in text for level, text in rec.events)
    bench = meta["bench"]
    assert bench["safe_stops"].get("close") == 1 and bench["faults_seen"] == []
    time.sleep(0.2)
    assert [p for p in bench["embedded_pids"].values() if _alive(int(p))] == []
    assert not _alive(next(int(s["pid"]) for s in meta["sites"] if s["module"] == "II"))


def test_ctrl_c_stops_the_b1_run_in_order(tmp_path: Path, ramp: Path) -> None:
    """SIGINT to `xilbench run` (a Ctrl-C): the nodes stop, the bench goes to zero torque and
    is stopped, the run is kept as aborted with the reason; exit non-zero."""
    runs = tmp_path / "runs"
    cmd = [sys.executable, "-m", "console.cli", "run", "B1", "--cycle", str(ramp)]
    cmd += ["--duration", "15", "--runs-dir", str(runs), "--quiet"]
    # Its own session, as at a terminal: the test's process group is not the one interrupted.
    with _cli(cmd, start_new_session=True) as proc:
        _started(proc, runs)
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    assert proc.returncode != 0 and "Traceback" not in err
    run = run_folder(subprocess.CompletedProcess(cmd, proc.returncode, out, err))
    meta = json.loads((run / "run.json").read_text())
    assert meta["status"] == "aborted" and meta["reason"] == "interrupted by Ctrl-C"
    assert meta["bench"]["safe_stops"].get("close") == 1
    assert 50 < meta["samples"] < 1501
    time.sleep(0.2)
    assert [pid for pid in _all_pids(meta) if _alive(pid)] == []
