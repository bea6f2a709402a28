"""The recording and a live viewer tell the same story: the same level events, read back from
both .rrd files; each view holds the series its name promises, with a unit; one "run complete"."""

from __future__ import annotations

import itertools
import warnings
from pathlib import Path

import numpy as np

from console.overlay import Baseline
from console.rerun.blueprint import blueprint
from console.rerun.recorder import RerunRecorder
from link.run import SampleBatch
from tests.console.console_helpers import events_of, read_events
from tests.console.test_blueprint import views
from tests.console.test_console_streaming import SavingViewer, saving_viewer  # noqa: F401


def streamed_events(path: Path) -> list[tuple[float, str]]:
    """``read_events`` for what a viewer saved (``rerun --save`` writes no footer: read as a
    stream of chunks)."""
    import rerun as rr
    from rerun.error_utils import RerunWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RerunWarning)
        return events_of(rr.chunk.RrdReader(str(path)).stream().to_chunks())


def test_views_hold_what_their_names_say() -> None:
    plain = views(blueprint(baseline=True))
    assert plain["Data age [s]"] == ["+ /link/demand_age_s", "+ /link/feedback_age_s"]
    rtt = plain["Roundtrip delay [s]"]
    assert "- /link/demand_age_s" in rtt and "- /link/feedback_age_s" in rtt  # not twice
    assert "Loop health: lateness, compute time [s]" in plain  # with its unit
    for name, contents in plain.items():  # fewer series a view: legends off the data
        if all(len(c) == 1 for c in contents):
            continue  # (a view of its origin's entities: its contents are one expression)
        signals = {c.split("/")[2] for c in contents if c.startswith("+ /signals/")}
        if name.endswith("[W]"):  # powers: one a view (with its baseline and deviation)
            assert len(signals) == 1, (name, contents)
        assert len(contents) <= 6, (name, contents)


def test_live_and_recorded_level_events_are_the_same(
    tmp_path: Path,
    saving_viewer: SavingViewer,  # noqa: F811
) -> None:
    k = np.arange(3000)
    base = Baseline("base-run", "A1", {"fc_power_w": 2e4 + 0 * k}, {"fc_power_w": 300.0})
    ticks = itertools.count()
    rec = RerunRecorder(
        viewer_url=saving_viewer.url,
        check_viewer=False,
        clock=lambda: 0.3 * next(ticks),  # every batch goes to the viewer (thinned)
        baseline=base,
    )
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    rec.on_start("20261213-080000-A1-aaaa", run_dir, 30.0)
    # the live run drifts off the baseline: HIGH, then MIDDLE, then LOW so far
    drift = np.concatenate([np.full(1000, 100.0), np.full(1000, 700.0), np.full(1000, 2000.0)])
    for lo, hi in ((0, 2500), (2500, 3000)):  # as an accelerated run's batches come: large
        t = k[lo:hi] * 0.01
        rec.on_samples(SampleBatch(t, {"fc_power_w": 2e4 + drift[lo:hi]}))
    rec.on_event("info", "run complete")  # as link.runs.finish says it
    rec.on_finish("complete", None)
    saving_viewer.stop()
    file_events = read_events(run_dir / "recording.rrd")
    live_events = streamed_events(saving_viewer.out)
    levels = [e for e in file_events if e[1].startswith("level so far")]
    assert [text.split(":")[1].split("(")[0].strip() for _, text in levels] == [
        "HIGH", "MIDDLE", "LOW",
    ]  # fmt: skip
    assert "(RMSE 100 W vs τ 300 W, against baseline base-run)" in levels[0][1]
    assert levels == [e for e in live_events if e[1].startswith("level so far")]
    for events in (file_events, live_events):
        assert [text for _, text in events].count("run complete") == 1


def streamed_scalars(path: Path, entity: str) -> np.ndarray:
    """The sim times (s) of one entity's rows in what a viewer saved."""
    import rerun as rr
    from rerun.error_utils import RerunWarning

    times: list[float] = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RerunWarning)
        chunks = list(rr.chunk.RrdReader(str(path)).stream().to_chunks())
    for chunk in chunks:
        if str(chunk.entity_path) == entity and not chunk.is_static:
            d = chunk.to_record_batch().to_pydict()
            times += [t.total_seconds() for t in d["sim_time"] if t is not None]
    return np.sort(np.array(times))


def test_a_viewer_gets_the_drawn_signals_at_20_hz_the_file_all(
    tmp_path: Path,
    saving_viewer: SavingViewer,  # noqa: F811
) -> None:
    from tests.console.console_helpers import read_scalars

    now = [0.0]
    rec = RerunRecorder(viewer_url=saving_viewer.url, check_viewer=False, clock=lambda: now[0])
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    rec.on_start("20261213-080000-A1-aaaa", run_dir, 10.0)
    for lo in range(0, 1000, 10):  # a real-time run: 0.1 s of samples every 0.1 s
        t = np.arange(lo, lo + 10) * 0.01
        now[0] = float(t[-1])
        rec.on_samples(SampleBatch(t, {"vehicle_speed_mps": 5 + t, "h2_mass_flow_gps": t}))
    rec.on_finish("complete", None)
    saving_viewer.stop()
    speed = streamed_scalars(saving_viewer.out, "/signals/vehicle_speed_mps")
    assert len(speed) and np.allclose(np.diff(speed), 0.05)  # 20 Hz, the newest always
    assert speed[-1] == 9.99
    assert not len(streamed_scalars(saving_viewer.out, "/signals/h2_mass_flow_gps"))  # no view
    t_file, _ = read_scalars(run_dir / "recording.rrd", "/signals/h2_mass_flow_gps")
    assert len(t_file) == 1000  # the run's file: every signal, every exchange
