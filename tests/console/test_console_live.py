"""The console's live model and run observer: what the operator sees, computed without a UI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from console.tui.live import LiveModel
from console.tui.live_link import RttHistogram, RttSamples
from console.tui.messages import RunStarted, RunUpdated
from console.tui.observer import TuiObserver
from link.run import SampleBatch


def batch(k0: int, n: int, **cols: np.ndarray) -> SampleBatch:
    return SampleBatch(np.arange(k0, k0 + n) * 0.01, cols)


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_progress_times_and_realtime_factor() -> None:
    clock = FakeClock()
    m = LiveModel(clock=clock)
    m.begin("A1", "accelerated")
    m.started("r1", Path("/tmp/r1"), 10.0)
    clock.now = 0.5
    speed = np.full(500, 3.0)
    m.ingest([batch(0, 500, vehicle_speed_mps=speed, vehicle_speed_ref_mps=speed)], [])
    assert m.sim_time_s == 4.99
    assert m.progress == 0.499
    assert m.realtime_factor == 4.99 / 0.5
    t, v = m.series("vehicle_speed_mps")  # type: ignore[misc]
    assert len(t) == 500 and v[0] == 3.0
    assert m.series("rtt_s") is None


def test_plot_window_keeps_last_minute() -> None:
    m = LiveModel()
    m.begin("A1", "accelerated")
    for k in range(0, 9000, 1000):
        m.ingest([batch(k, 1000, fc_power_w=np.ones(1000))], [])
    t, _ = m.series("fc_power_w")  # type: ignore[misc]
    assert t[-1] == 89.99 and t[0] >= 89.99 - 60.0 and len(t) == 6001


def test_wltp_violation_events_are_counted() -> None:
    m = LiveModel()
    m.begin("A1", "accelerated")
    events = [
        ("warning", "WLTP trace left the ±2 km/h band at 3.00 s (+1.6 km/h)", 3.0),
        ("info", "run r1: A1 on wltc-class3b, 10 s", 0.0),
        ("warning", "WLTP trace left the ±2 km/h band at 6.00 s (-0.5 km/h)", 6.0),
    ]
    lines = m.ingest([], events)
    assert m.violations == 2
    assert [ln.sim_time_s for ln in lines] == [3.0, 0.0, 6.0]


def test_rtt_stats_loss_and_spikes() -> None:
    m = LiveModel()
    m.begin("A2", "accelerated", networked=True)  # A2 is networked: it has a link
    rtt = np.full(1000, 0.4)
    rtt[::100] = np.nan  # 10 lost
    rtt[510:513] = 2.0  # one spike episode
    lines = m.ingest([batch(0, 1000, rtt_s=rtt)], [("info", "node I online", 0.0)])
    assert m.rtt.lost == 10 and m.rtt.received == 990
    assert abs(m.rtt.loss_pct - 1.0) < 1e-12
    assert m.rtt.current_s == 0.4
    assert abs(m.rtt.p99_s - 0.4) < 0.4 * 0.01  # type: ignore[operator]  # 3 in 990: < 1 %
    assert abs(m.rtt.mean_s - (987 * 0.4 + 3 * 2.0) / 990) < 1e-12  # type: ignore[operator]
    assert m.spikes == 1
    assert [ln.text for ln in lines] == ["node I online", "link spike: RTT 2000 ms"]
    assert m.nodes == {"I": "online"}


def test_rtt_quantiles_from_histogram_match_numpy() -> None:
    rng = np.random.default_rng(1)
    values = rng.lognormal(np.log(0.05), 0.5, 20_000)
    h = RttHistogram()
    for part in np.array_split(values, 7):
        h.add(part)
    for q in (0.5, 0.9, 0.99):
        exact = float(np.quantile(values, q))
        assert abs(h.quantile(q) - exact) < 0.01 * exact  # type: ignore[operator]
    zeros = RttHistogram()
    zeros.add(np.zeros(5))
    assert zeros.quantile(0.99) == 0.0 and RttHistogram().quantile(0.5) is None


def test_live_p99_is_numpys_percentile_of_the_same_echoes() -> None:
    """A steady A2 link (402 ms ± 1 ms): the p99 on screen is the exact 99th percentile of
    the echoes so far, never below the mean (a 1.5 % histogram bin is 6 ms wide there)."""
    rng = np.random.default_rng(7)
    rtt = 0.402 + 0.0006 * rng.standard_normal(3000)
    m = LiveModel()
    m.begin("A2", "realtime", networked=True)
    seen: list[np.ndarray] = []
    for k, part in enumerate(np.array_split(rtt, 60)):
        m.ingest_link([batch(50 * k, len(part), rtt_s=part)])
        seen.append(part)
        if k % 7 == 0:  # read on screen now and then, between updates
            got = np.concatenate(seen)
            assert m.rtt.p99_s == pytest.approx(np.percentile(got, 99), rel=1e-12, abs=0)
            assert m.rtt.p99_s >= m.rtt.mean_s  # type: ignore[operator]
    assert m.rtt.p99_s == pytest.approx(np.percentile(rtt, 99), rel=1e-12, abs=0)
    assert m.rtt.received == 3000
    m.link_summary({"mean_s": 0.402, "p99_s": 0.40298, "received": 3001, "lost": 0})
    assert m.rtt.p99_s == 0.40298  # run.json's figure stands at the end
    for q in (0.0, 0.5, 0.99, 1.0):
        exact = RttSamples()
        exact.add(rtt[:1000])
        exact.add(rtt[1000:])
        assert exact.quantile(q) == pytest.approx(np.quantile(rtt, q), rel=1e-12, abs=0)
    assert RttSamples().quantile(0.99) is None


def test_observer_throttles_and_drains_losslessly() -> None:
    clock = FakeClock()
    posted: list[object] = []
    obs = TuiObserver(posted.append, interval_s=0.2, clock=clock)
    obs.on_start("r1", Path("/tmp/r1"), 5.0)
    for k in range(100):  # 100 batches within 0.1 s: one update message, all data kept
        clock.now = k * 0.001
        obs.on_samples(batch(10 * k, 10, x=np.ones(10)))
    assert isinstance(posted[0], RunStarted)
    assert sum(isinstance(p, RunUpdated) for p in posted) == 1
    clock.now = 0.25
    obs.on_samples(batch(1000, 10, x=np.ones(10)))
    obs.on_event("warning", "late")
    drained = obs.drain()
    assert sum(len(b.time_s) for b in drained.batches) == 1010
    assert drained.events == [("warning", "late", 10.09)]
    assert drained.newest_arrival == 0.25
    assert obs.drain().batches == []
    assert RunUpdated().can_replace(RunUpdated())
