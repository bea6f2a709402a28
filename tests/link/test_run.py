"""Networked runs with real node processes over Zenoh on loopback (toy modules: the link only).

The paper's model runs are in ``test_fcev.py``; these use ``link.coupling.toy`` so that they test
the loop, the clocks, the link emulation and the faults in a few seconds each.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from link.protocol.sessions import free_port
from link.run import RunRequest, execute_run
from sim.errors import LinkError, RunAbortedError
from store import load_run
from tests.linkhelp import Recorder, configs_file

pytestmark = pytest.mark.slow
TOY = {"model": "toy"}


def run(
    tmp: Path,
    config: str,
    duration: float,
    *,
    mode: str = "accelerated",
    seed: int = 0,
    options: dict[str, str] | None = None,
    obs: Recorder | None = None,
    stop: threading.Event | None = None,
    configs: Path | None = None,
) -> Path:
    req = RunRequest(
        config=config,
        duration_s=duration,
        mode=mode,
        seed=seed,  # type: ignore[arg-type]
        runs_dir=tmp / "runs",
        options={**TOY, **(options or {})},
        config_file=configs or configs_file(tmp),
    )
    return execute_run(req, obs, stop)


def test_fixed_delay_gives_exact_roundtrips_and_lags_the_undelayed_run(tmp_path: Path) -> None:
    base = load_run(run(tmp_path, "N0", 20.0))
    obs = Recorder()
    a2 = load_run(run(tmp_path, "A2", 20.0, obs=obs))
    assert obs.rows == 2001  # every merged sample reached the live observer once
    assert obs.finished == ("complete", None)
    assert base.status == a2.status == "complete"
    assert len(a2.signals) == len(a2.link) == 2001
    summary = a2.meta["link"]
    assert summary["packets"] == 2001 and summary["lost"] == 0
    assert summary["min_s"] == summary["max_s"] == summary["mean_s"] == 0.4
    assert summary["std_s"] == 0.0
    assert (a2.link["rtt_s"].to_numpy() == 0.4).all()
    assert base.meta["link"]["max_s"] == 0.0
    # The delayed speed trace lags: the first demand reaches Module II 0.2 s later.
    v0, v2 = base.signals["vehicle_speed_mps"], a2.signals["vehicle_speed_mps"]
    t_move = lambda v: float(a2.signals["time_s"][np.argmax(v.to_numpy() > 0)])  # noqa: E731
    assert t_move(v2) == pytest.approx(t_move(v0) + 0.2)
    assert not np.allclose(v0, v2)


def test_accelerated_runs_are_deterministic(tmp_path: Path) -> None:
    one = load_run(run(tmp_path, "A4", 10.0, seed=4))
    two = load_run(run(tmp_path, "A4", 10.0, seed=4))
    other = load_run(run(tmp_path, "A4", 10.0, seed=5))
    pd.testing.assert_frame_equal(one.signals, two.signals)
    pd.testing.assert_frame_equal(
        one.link[["seq", "rtt_s", "lost", "late"]], two.link[["seq", "rtt_s", "lost", "late"]]
    )
    assert not one.signals.equals(other.signals)


def test_emulated_internet_is_in_order_and_measured_at_the_receiver(tmp_path: Path) -> None:
    """A4's link: every echo's roundtrip is what the in-order model predicts, no packet is
    overtaken, and the data age the modules record adds up to the measured roundtrip."""
    from link.emulation.delay_spec import parse_link_spec

    a4 = load_run(run(tmp_path, "A4", 40.0, seed=1))
    s = a4.meta["link"]
    assert s["packets"] == 4001 and s["received"] == 4001
    assert s["late"] == 0 and not a4.link["late"].any()
    draw = parse_link_spec("profile:internet-cn-de").draw(4002, 1)
    np.testing.assert_allclose(a4.link["rtt_s"], draw.roundtrip_s[:4001], atol=2e-9)
    assert (np.diff(a4.link["received_s"].to_numpy()) >= -1e-9).all()  # echoes in order
    assert s["min_s"] >= 0.17  # the path's physical floor
    age = a4.meta["data_age"]
    d_age = a4.signals["demand_age_s"].to_numpy()
    f_age = a4.signals["feedback_age_s"].to_numpy()
    assert age["demand_age_s"]["mean"] == pytest.approx(np.nanmean(d_age))
    # Causal and fresh: exchange k uses record s only once it has arrived (s·10 ms + its
    # delay ≤ k·10 ms), and the newest that has: record s + 1 has not arrived yet.
    ok = np.isfinite(d_age)
    k = np.flatnonzero(ok)
    s_used = k - np.round(d_age[ok] / 0.01).astype(int)
    fwd = draw.forward_ns / 1e9
    assert (s_used * 0.01 + fwd[s_used] <= k * 0.01 + 1e-9).all()
    assert ((s_used + 1) * 0.01 + fwd[s_used + 1] > k * 0.01 - 1e-9).all()
    loop = np.nanmean(d_age) + np.nanmean(f_age)
    assert age["loop_delay_s"] == pytest.approx(loop)
    assert loop == pytest.approx(s["mean_s"], abs=0.02)


def test_replay_of_a_recorded_series(tmp_path: Path) -> None:
    first = load_run(run(tmp_path, "A3", 5.0, seed=2))
    configs = configs_file(tmp_path, replay=first.path)
    again = load_run(run(tmp_path, "R1", 5.0, configs=configs))
    np.testing.assert_allclose(again.link["rtt_s"], first.link["rtt_s"], atol=2e-9)
    # The replay splits each roundtrip half and half; the in-order model need not have, so
    # the traces agree only as closely as the one-way delays do.
    assert again.status == "complete" and not again.link["late"].any()
    again2 = load_run(run(tmp_path, "R1", 5.0, configs=configs))
    pd.testing.assert_frame_equal(again.signals, again2.signals)


def test_short_real_time_run_records_loop_health(tmp_path: Path) -> None:
    rt = load_run(run(tmp_path, "A2", 2.0, mode="realtime"))
    assert rt.status == "complete"
    assert len(rt.signals) == 201
    h = rt.health
    assert set(h["node"]) == {"I", "II"} and len(h) == 402
    assert {"lateness_s", "period_s", "late", "overrun"} <= set(h.columns)
    assert rt.meta["health"]["I"]["steps"] == 201
    # Each node says what scheduling its paced loop got (real time, or why not).
    for site in rt.meta["sites"]:
        pacing = site["pacing"]
        assert pacing["policy"] == "SCHED_FIFO" or "not permitted" in pacing["note"]
    # Real-time roundtrips: the emulated 0.4 s plus the real loopback stack.
    rtt = rt.link["rtt_s"].dropna()
    assert len(rtt) >= 195 and (rtt >= 0.4).all() and (rtt < 0.6).all()


@pytest.mark.parametrize(("how", "role"), [("kill", "II"), ("hang", "II"), ("kill", "I")])
def test_lost_node_aborts_the_run_and_keeps_the_data(tmp_path: Path, how: str, role: str) -> None:
    obs = Recorder()
    errors: list[RunAbortedError] = []

    def target() -> None:
        try:
            run(tmp_path, "A2", 60.0, mode="realtime", obs=obs)
        except RunAbortedError as err:
            errors.append(err)

    th = threading.Thread(target=target)
    th.start()
    try:
        assert obs.samples.wait(30), obs.events
        pid = obs.pid(role)
        os.kill(pid, signal.SIGKILL if how == "kill" else signal.SIGSTOP)
        th.join(30)
        assert not th.is_alive()
    finally:
        if how == "hang":  # the controller kills a node that does not exit; make sure
            with contextlib.suppress(ProcessLookupError):
                os.kill(obs.pid(role), signal.SIGKILL)
        th.join(10)
    assert errors, "the run should end with RunAbortedError"
    assert f"node {role}" in str(errors[0])
    stored = load_run(errors[0].run_dir)  # type: ignore[arg-type]
    assert stored.status == "aborted"
    assert stored.meta["reason"].startswith(f"lost node {role} "), stored.meta["reason"]
    # The controller started it, so it says how it ended: killed; or hung, seen either by the
    # controller's own timeout or by Zenoh's lease on its token, whichever runs out first.
    said = (
        ["(its process exited (signal 9))"]
        if how == "kill"
        else ["(it stopped answering)", "(liveliness token dropped)"]
    )
    assert stored.meta["reason"] in [f"lost node {role} {s}" for s in said], stored.meta["reason"]
    assert any(level == "error" and any(s in text for s in said) for level, text in obs.events)
    assert 100 <= len(stored.signals) < 6001
    assert len(stored.link) > 0 and stored.meta["link"]["received"] > 0


def test_peer_that_never_appears_names_the_endpoint(tmp_path: Path) -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    with pytest.raises(LinkError, match=f"node II did not appear at {ep}"):
        run(
            tmp_path,
            "A4",
            1.0,
            options={"endpoint": ep, "appear_timeout_s": "1.5", "insecure": "1"},
        )
    assert not any((tmp_path / "runs").iterdir())


def test_operator_stop_ends_both_nodes_cleanly(tmp_path: Path) -> None:
    from link.run import StopRequest

    obs = Recorder()
    stop = StopRequest()
    errors: list[RunAbortedError] = []

    def target() -> None:
        try:
            run(tmp_path, "A2", 60.0, mode="realtime", obs=obs, stop=stop)
        except RunAbortedError as err:
            errors.append(err)

    th = threading.Thread(target=target)
    th.start()
    assert obs.samples.wait(30), obs.events
    stop.request("operator pressed stop")
    th.join(30)
    assert not th.is_alive() and errors
    stored = load_run(errors[0].run_dir)  # type: ignore[arg-type]
    assert stored.status == "aborted" and stored.meta["reason"] == "operator pressed stop"
    assert 100 <= len(stored.signals) < 6001
    assert {s["module"] for s in stored.meta["sites"]} == {"I", "II"}
    assert all(s["steps"] < 6001 for s in stored.meta["sites"])


def test_real_time_emulation_keeps_the_link_in_order(tmp_path: Path) -> None:
    """Real time, A4's in-order profile: the hold queue never delivers a packet before the one
    received before it, so no echo comes back out of order and nothing is flagged late."""
    rt = load_run(run(tmp_path, "A4", 3.0, mode="realtime", seed=3))
    assert rt.status == "complete"
    assert not rt.link["late"].any()
    received = rt.link.sort_values("seq")["received_s"].to_numpy()
    assert (np.diff(received[np.isfinite(received)]) >= 0).all()
    age = rt.signals["demand_age_s"].to_numpy()
    assert np.nanmin(age) >= 0.17 / 2  # never fresher than the one-way floor
