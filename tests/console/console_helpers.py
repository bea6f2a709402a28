"""Helpers for the console tests: stored run folders and reading .rrd files back."""

from __future__ import annotations

import time
from collections.abc import Iterable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from link.run import SampleBatch
from sim.presets import load_preset
from store import RunWriter


def write_run(
    runs_dir: Path,
    run_id: str,
    *,
    config: str = "A1",
    criterion: str = "A1",
    status: str = "complete",
    n: int = 300,
    offset: float = 0.0,
    with_link: bool = False,
    reason: str | None = None,
    mode: str = "accelerated",
    cycle: str = "wltc-class3b",
) -> Path:
    """A committed run folder through the real RunWriter, with smooth made-up signals."""
    t = np.arange(n) * 0.01
    signals = pd.DataFrame(
        {
            "time_s": t,
            "vehicle_speed_mps": 5 + np.sin(t) + offset,
            "vehicle_speed_ref_mps": 5 + np.sin(t),
            "fc_power_w": 2e4 + 1e3 * np.cos(t),
            "battery_power_w": 1e3 * np.sin(2 * t),
            "battery_soc_pct": 60 - 0.01 * t,
            "motor_torque_nm": 50 * np.sin(t),
        }
    )
    w = RunWriter(runs_dir, run_id)
    w.write_table("signals", signals)
    if with_link:
        rtt = 0.4 + 0.01 * np.cos(t)
        lost = np.zeros(n, bool)
        lost[::50] = True
        rtt[lost] = np.nan
        link = {"seq": np.arange(n), "sent_s": t, "received_s": t + rtt, "rtt_s": rtt,
                "lost": lost, "late": np.zeros(n, bool)}  # fmt: skip
        w.write_table("link", pd.DataFrame(link))
    w.write_meta(
        {
            "run_id": run_id,
            "config": {"name": config, "criterion": criterion},
            "cycle": cycle,
            # The preset's values: the tolerances are shares of its ratings.
            "preset": load_preset("default").as_dict(),
            "status": status,
            "reason": None if status == "complete" else reason or "stopped by operator",
            "mode": mode,
            "simulated_s": (n - 1) * 0.01,
            "started_at": datetime(2026, 12, 13, 8, 0, tzinfo=UTC).isoformat(),
            "events": [{"t": 1.0, "level": "info", "text": "operator marker 1"}],
        }
    )
    return w.commit()


def read_scalars(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(sim_time in s, values) of one scalar entity of an .rrd file."""
    import rerun as rr

    store = rr.chunk.RrdReader(str(path)).store().stream().collect()
    tbl = store.reader(index="sim_time", contents=entity).to_arrow_table()
    col = tbl.column(f"{entity}:Scalars:scalars").combine_chunks()
    t = tbl.column("sim_time").to_numpy().astype("timedelta64[ns]").astype(np.int64) / 1e9
    return t, col.flatten().to_numpy()


def read_events(path: Path, entity: str = "/events") -> list[tuple[float, str]]:
    """Every text log entry of ``entity`` as (sim_time in s, text), in time then log order.

    Read chunk by chunk: a dataframe query keeps only the last of several rows that share a
    time, and a run logs several events at 0 s.
    """
    import rerun as rr

    return events_of(rr.chunk.RrdReader(str(path)).store().stream().to_chunks(), entity)


def events_of(chunks: Iterable[Any], entity: str = "/events") -> list[tuple[float, str]]:
    """The text log entries of ``entity`` in ``chunks``, as ``read_events`` gives them."""
    rows: list[tuple[float, bytes, str]] = []
    for chunk in chunks:
        if str(chunk.entity_path) != entity or chunk.is_static:
            continue
        d = chunk.to_record_batch().to_pydict()
        for row_id, t, texts in zip(
            d["rerun.controls.RowId"], d["sim_time"], d["TextLog:text"], strict=True
        ):
            rows.append((t.total_seconds(), bytes(row_id), str(texts[0])))
    rows.sort()
    return [(t, text) for t, _, text in rows]


def read_text_log(path: Path, entity: str = "/events") -> list[str]:
    return [text for _, text in read_events(path, entity)]


class Paced:
    """Passes a run's batches on no faster than their simulated time: a real-time A1.

    A1 only runs accelerated (both modules in one process); pacing its observer makes a run
    last as long as a real-time one, so that stop and abort meet it running.
    """

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.t0 = 0.0

    def on_start(self, run_id: str, run_dir: Path, duration_s: float) -> None:
        self.t0 = time.monotonic()
        self.inner.on_start(run_id, run_dir, duration_s)

    def on_link(self, batch: Any) -> None:
        self.inner.on_link(batch)

    def on_samples(self, batch: Any) -> None:
        from link.run import SampleBatch

        for i in range(0, len(batch.time_s), 10):
            part = slice(i, i + 10)
            delay = self.t0 + float(batch.time_s[part][-1]) - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            cols = {k: v[part] for k, v in batch.columns.items()}
            self.inner.on_samples(SampleBatch(batch.time_s[part], cols))

    def on_event(self, level: Any, text: str) -> None:
        self.inner.on_event(level, text)

    def on_finish(self, status: str, reason: str | None) -> None:
        self.inner.on_finish(status, reason)


def paced_run(request: Any, observer: Any, stop: Any) -> Path:
    from link.run import execute_run

    return execute_run(request, Paced(observer), stop)


def blueprint_time_ranges(path: Path) -> list[dict[str, Any]]:
    """The visible time ranges of every view in the file's blueprint(s)."""
    import rerun as rr

    reader = rr.chunk.RrdReader(str(path))
    out: list[dict[str, Any]] = []
    for entry in reader.blueprints():
        for chunk in reader.store(store=entry).stream().to_chunks():
            d = chunk.to_record_batch().to_pydict()
            for cell in d.get("VisibleTimeRanges:ranges", []):
                out.extend(cell)
    return out


def listening_addresses(port: int) -> set[str]:
    """Local addresses of the TCP sockets listening on ``port`` (from /proc/net/tcp{,6})."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            addr, hexport = local.rsplit(":", 1)
            if state == "0A" and int(hexport, 16) == port:  # 0A: LISTEN
                found.add(addr)
    return found


def footer_keys(app: Any) -> set[str]:
    """The keys the footer offers now (the bindings that are shown and enabled)."""
    return {k for k, b in app.screen.active_bindings.items() if b.binding.show and b.enabled}


def screen_text(app: Any) -> str:
    """The screen as plain text, one line per row (what a terminal would show)."""
    return "\n".join(strip.text for strip in app.screen._compositor.render_strips())


def fill_b2(app: Any) -> None:
    """A B2 run as the screen shows it after 30 s: fixed values, no wall clock."""
    m = app.model
    m.begin("B2", "realtime", {"I": "online", "II": "online"}, networked=True, bench=True)
    m.clock = lambda: m.started_at or 0.0
    m.started("20261213-080000-B2-aaaa", Path("runs/x"), 600.0)
    t = np.arange(3000) * 0.01
    cols = {
        "vehicle_speed_mps": 5 + np.sin(t), "vehicle_speed_ref_mps": 5 + np.sin(t),
        "fc_power_w": 2e4 + 0 * t, "battery_power_w": 1e3 * np.sin(t),
        "battery_soc_pct": 60 - 1e-5 * t, "motor_torque_nm": 50 * np.sin(t),
        "bench_shaft_speed_rpm": 1234.4 + t, "bench_drive_torque_nm": 3.2 + 0 * t,
        "bench_load_torque_nm": -1.1 + 0 * t, "bench_drive_winding_c": 41.23 + 0 * t,
        "bench_load_winding_c": 39.94 + 0 * t, "bench_drive_torque_cmd_nm": 3.2 + 0 * t,
    }  # fmt: skip
    m.ingest([SampleBatch(t, cols)], [("warning", "WLTP trace left the band", 12.0)])
    m.ingest_link(
        [SampleBatch(t, {"rtt_s": 0.4 + 0.001 * np.cos(t), "health_I_lateness_s": 0 * t})]
    )
    app.action_tab("live")
    app.live_pane.show(m, [])
