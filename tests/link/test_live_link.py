"""Networked runs pass each echoed roundtrip and each node's loop health to the observer while
the run goes (``RunObserver.on_link``), the same values the run folder gets at the end."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from link.run import RunRequest, execute_run
from store import load_run
from tests.linkhelp import Recorder

pytestmark = pytest.mark.slow


def _run(tmp: Path, mode: str, duration: float, obs: Recorder) -> Path:
    req = RunRequest(
        config="A2",
        duration_s=duration,
        mode=mode,  # type: ignore[arg-type]
        runs_dir=tmp / "runs",
        options={"model": "toy"},
    )
    return execute_run(req, obs)


def test_every_roundtrip_reaches_the_observer_live_accelerated(tmp_path: Path) -> None:
    obs = Recorder()
    run = load_run(_run(tmp_path, "accelerated", 20.0, obs))
    link = [b for b in obs.link if "rtt_s" in b.columns]
    sent = np.concatenate([b.time_s for b in link])
    rtt = np.concatenate([b.columns["rtt_s"] for b in link])
    assert len(rtt) == 2001 and len(np.unique(sent)) == 2001
    stored = run.link.set_index("sent_s")["rtt_s"]
    np.testing.assert_allclose(rtt, stored.loc[sent].to_numpy())
    assert np.allclose(rtt, 0.4)
    assert not [b for b in obs.link if any(n.startswith("health_") for n in b.columns)]


def test_real_time_health_and_roundtrips_arrive_during_the_run(tmp_path: Path) -> None:
    obs = Recorder()
    run = load_run(_run(tmp_path, "realtime", 2.0, obs))
    names = {n for b in obs.link for n in b.columns}
    assert {"rtt_s", "link_late", "health_I_lateness_s", "health_II_lateness_s"} <= names
    lateness = np.concatenate(
        [b.columns["health_II_lateness_s"] for b in obs.link if "health_II_lateness_s" in b.columns]
    )
    stored = run.health[run.health["node"] == "II"]["lateness_s"].to_numpy()
    np.testing.assert_array_equal(np.sort(lateness), np.sort(stored))
    rtt = np.concatenate([b.columns["rtt_s"] for b in obs.link if "rtt_s" in b.columns])
    assert len(rtt) >= 195 and (rtt >= 0.4).all()
