"""Configuration A1 as a run: both modules in this process (``link.runs.direct``), live batches,
the live WLTP trace check, the rows streamed into the run's journal as the loop fills them
(``store.journal``: a crash loses at most a second), and the zero-delay link table (every
exchange a packet, RTT 0).

Accelerated B1 runs here too (``runs_in_one_process``): in virtual time a zero-delay link is
the direct coupling — a networked run with no delay reproduces it, and a test holds the two
to the same numbers — so the two modules run in this process with the software bench in lock
step (``hw.session.BenchSession``), without a Zenoh round trip per exchange between them."""

from __future__ import annotations

import os
import threading
import time
from typing import Any

import numpy as np
import pandas as pd

from link.plan.runplan import RunPlan
from link.record.observer import BATCH_SAMPLES, RunObserver, SampleBatch, kernels_warm_event
from link.runs.direct import SIGNALS, run_direct
from link.runs.finish import RunOutcome, run_suspect
from sim.units import EXCHANGE_DT, KMH_PER_MPS
from sim.wltp import LiveTraceCheck
from store.journal import Journal

JOURNAL_PART = "signals"
"""The journal part of a direct run: its signal rows (``SIGNALS``) as the loop fills them."""

PLACEMENT_OPTIONS = ("endpoint", "router", "remote")


def runs_in_one_process(plan: RunPlan, options: dict[str, str]) -> bool:
    """A networked bench plan that runs as a direct one: accelerated B1 on this machine."""
    return (
        plan.drivetrain == "bench"
        and plan.mode == "accelerated"
        and plan.link == "none"
        and plan.model == "fcev"
        and plan.can is None
        and not plan.fmus  # an FMU Module I against the bench goes over the nodes
        and not set(PLACEMENT_OPTIONS) & set(options)
        and options.get("transport") != "nodes"
    )


def run_direct_plan(
    plan: RunPlan, observer: RunObserver, stop: threading.Event, journal: Journal | None = None
) -> RunOutcome:
    if plan.drivetrain == "bench":
        return _run_with_bench(plan, observer, stop, journal)
    return _run(plan, observer, stop, journal)


def _run_with_bench(
    plan: RunPlan, observer: RunObserver, stop: threading.Event, journal: Journal | None
) -> RunOutcome:
    from hw.bench_columns import BENCH_COLUMNS
    from hw.client import ClientConfig
    from hw.session import BenchSession
    from link.coupling.steppers import plain_bench_error
    from sim.errors import BenchError

    session = BenchSession.open(plan.preset, config=ClientConfig(), seed=plan.seed, lockstep=True)
    observer.on_event("info", "software bench in lock step (virtual time)")
    try:
        outcome = _run(plan, observer, stop, journal, session=session, extra_columns=BENCH_COLUMNS)
    finally:
        session.close()
    bench = session.health()
    if outcome.reason is not None and not stop.is_set():  # a bench fault or CAN error
        outcome.reason = plain_bench_error(BenchError(outcome.reason))
    outcome.meta["bench"] = bench
    if suspect := run_suspect([], None, bench):  # CAN junk, counted by the bench client
        outcome.meta["suspect"] = suspect
    return outcome


def _run(
    plan: RunPlan,
    observer: RunObserver,
    stop: threading.Event,
    journal: Journal | None,
    *,
    session: Any = None,
    extra_columns: tuple[str, ...] = (),
) -> RunOutcome:
    columns = (*SIGNALS, *extra_columns)
    times = np.arange(plan.n_exchanges) * EXCHANGE_DT
    live_check = LiveTraceCheck(times, plan.cycle.speed_at(times) * KMH_PER_MPS)

    def on_batch(start: int, end: int, data: np.ndarray) -> bool:
        if not start:  # the first batch: its compiled calls have loaded the kernels
            observer.on_event("info", kernels_warm_event(time.monotonic() - wall0))
        publish_rows(data[start:end], start, columns, journal, observer, live_check)
        return not stop.is_set()

    wall0 = time.monotonic()  # (read by on_batch, which run_direct calls)
    data, m1, m2, fault = run_direct(
        plan.preset,
        plan.cycle,
        plan.duration_s,
        batch=BATCH_SAMPLES,
        on_batch=on_batch,
        drivetrain=session.drivetrain if session is not None else None,
        extra=session.signals if session is not None else None,
        extra_columns=extra_columns,
    )
    wall = time.monotonic() - wall0
    signals, link = direct_tables(pd.DataFrame(data, columns=list(columns)))
    complete = len(signals) == plan.n_exchanges
    stop_reason = getattr(stop, "reason", "stopped by operator")
    return RunOutcome(
        status="complete" if complete else "aborted",
        reason=None if complete else (fault or stop_reason),
        signals=signals,
        link=link,
        wall_s=wall,
        meta={"energy": {**m1.energy(), **m2.energy()}},
    )


def direct_tables(signals: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The signals (``SIGNALS``, and the bench's for B1) with their data-age columns, and the
    link table."""
    # One process, no link: each module uses the other's data of the same exchange, and no
    # record crosses a link to be received (or predicted).
    signals["demand_age_s"] = signals["feedback_age_s"] = 0.0
    for name in (
        "feedback_speed_received_mps",
        "feedback_speed_used_mps",
        "demand_torque_received_nm",
        "demand_torque_used_nm",
    ):
        signals[name] = np.nan
    t = signals["time_s"].to_numpy()
    link = pd.DataFrame(
        {
            "seq": np.arange(len(signals), dtype=np.int64),
            "sent_s": t,
            "received_s": t,
            "rtt_s": np.zeros(len(signals)),
            "lost": np.zeros(len(signals), dtype=bool),
            "late": np.zeros(len(signals), dtype=bool),
        }
    )
    return signals, link


def direct_sites() -> list[dict[str, object]]:
    return [{"module": "I+II", "site": "local", "process": os.getpid()}]


def publish_rows(
    rows: np.ndarray,
    start: int,
    columns: tuple[str, ...],
    journal: Journal | None,
    observer: RunObserver,
    live_check: LiveTraceCheck,
) -> None:
    """One batch of a direct run's rows: into the journal (a view: final, never rewritten),
    through the live WLTP trace check, and to the observer."""
    if journal is not None:
        journal.append_rows(JOURNAL_PART, columns, rows)
    speed = rows[:, SIGNALS.index("vehicle_speed_mps")] * KMH_PER_MPS
    for t, off in live_check.update(start, speed):
        observer.on_event(
            "warning", f"WLTP trace left the ±2 km/h band at {t:.2f} s ({off:+.1f} km/h)"
        )
    observer.on_samples(
        SampleBatch(
            time_s=rows[:, 0].copy(),
            columns={name: rows[:, i].copy() for i, name in enumerate(columns) if i},
        )
    )
