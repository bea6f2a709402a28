"""``finish_run``: the end of every run, direct or networked — tables, run.json, commit.

An aborted run is committed like a complete one, with status ``aborted``, its reason and all
data up to the fault; then ``RunAbortedError`` carries the folder's path. A run folder that
cannot be written (a full disk, during the run or now) is a one-line ``RunStoreError``; the
folder stays partial with the rows its journal holds, for ``xilbench runs recover``
(``link.runs.recover``, which ends through here too). An observer whose own file in the folder
(the console's recording) could not be written whole says so from ``on_finish``
(``RunStoreError``): that is added to the failure's line, or, for a run whose files are all
written, to run.json (``recording``) and as a warning.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import pandas as pd

from link.record.observer import RunObserver
from link.record.runjson import hydrogen_summary, link_summary, now_iso, trace_check
from link.record.summary import LATENESS_BUDGET_S, data_age_summary, health_summary
from sim.errors import RunAbortedError, RunStoreError
from store import RunMeta, RunWriter


@dataclass
class RunOutcome:
    """What a run produced, before it is written."""

    status: str
    """``complete`` or ``aborted``."""
    reason: str | None
    signals: pd.DataFrame
    link: pd.DataFrame
    wall_s: float
    health: pd.DataFrame | None = None
    """Loop timing per node and exchange (networked runs), or None."""
    link_model: str | None = None
    """The emulated link spec or ``real network`` (networked runs)."""
    bad_messages: int = 0
    meta: dict[str, Any] = field(default_factory=dict)
    """Further run.json fields of this kind of run (energy, sites, bench)."""


def run_suspect(
    reasons: list[str], counts: dict[str, Any] | None, bench: dict[str, Any] | None
) -> dict[str, Any] | None:
    """run.json's ``suspect``: ``reasons`` (the wire's refused messages, with their
    ``counts``) and, for a bench run, its bad CAN frames (``hw.telemetry.suspect_reasons``,
    with the bench's ``bad_frames``); None when there is no reason."""
    out: dict[str, Any] = {"reasons": list(reasons), "counts": counts or {}}
    if bench is not None:
        from hw.telemetry import suspect_reasons as bench_reasons

        if more := bench_reasons(bench):
            out["reasons"] += more
            out["bad_frames"] = bench.get("bad_frames")
    return out if out["reasons"] else None


def finish_run(
    writer: RunWriter, meta: RunMeta, outcome: RunOutcome, observer: RunObserver
) -> Path:
    """Write the tables and run.json, tell the observer, commit; raise if it was aborted."""
    _write_tables(writer, outcome, observer)
    _fill_meta(meta, outcome, observer)
    complete = outcome.status == "complete"
    observer.on_event(
        "info" if complete else "error",
        f"run {outcome.status}" + (f": {outcome.reason}" if outcome.reason else ""),
    )
    try:
        observer.on_finish(outcome.status, outcome.reason)
    except RunStoreError as err:
        # The run's own files are whole; only the observer's (the recording) is not: the run
        # keeps its status and run.json says why its recording is missing.
        meta.extra["recording"] = {"written": False, "reason": str(err)}
        observer.on_event("warning", str(err))
    try:
        writer.write_meta(meta)
        path = writer.commit()
    except RunStoreError as err:
        raise RunStoreError(_kept(err, writer)) from err
    if not complete:
        raise RunAbortedError(
            f"run {meta.run_id} aborted: {outcome.reason}; data kept in {path}", path
        )
    return path


def _write_tables(writer: RunWriter, outcome: RunOutcome, observer: RunObserver) -> None:
    """The tables from memory, after every journalled row is on disk; a write that fails
    ends the run as failed, its rows kept for recovery."""
    try:
        writer.close_journal()  # every row on disk before the tables are written from memory
        writer.write_table("signals", outcome.signals)
        writer.write_table("link", outcome.link)
        if outcome.health is not None:
            writer.write_table("health", outcome.health)
    except RunStoreError as err:
        text = _kept(err, writer)
        try:
            observer.on_finish("failed", text)  # the error itself is the caller's to show
        except RunStoreError as also:  # the recording's fate, in the same line
            text = f"{text}; {also}"
        raise RunStoreError(text) from err


def _fill_meta(meta: RunMeta, outcome: RunOutcome, observer: RunObserver) -> None:
    """run.json's fields from the outcome: status, times, link, health, hydrogen, trace."""
    signals = outcome.signals
    simulated = float(signals["time_s"].iloc[-1]) if len(signals) else 0.0
    summary = link_summary(outcome.link)
    if outcome.link_model is not None:
        summary = replace(summary, model=outcome.link_model, bad_messages=outcome.bad_messages)
    meta.status, meta.reason = outcome.status, outcome.reason
    meta.ended_at = now_iso()
    meta.samples = len(signals)
    meta.simulated_s = simulated
    meta.wall_time_s = outcome.wall_s
    meta.realtime_factor = simulated / outcome.wall_s if outcome.wall_s > 0 else None
    meta.link = summary
    meta.data_age = data_age_summary(signals)
    if outcome.health is not None:
        meta.health = health_summary(outcome.health)
        if meta.mode == "realtime":
            _check_lateness(meta.health, observer)
    for key, value in outcome.meta.items():
        setattr(meta, key, value)
    meta.hydrogen = hydrogen_summary(signals, meta.preset)
    if meta.suspect:
        observer.on_event("error", "run is SUSPECT: " + "; ".join(meta.suspect.get("reasons", [])))
    if len(signals) and {"vehicle_speed_ref_mps", "vehicle_speed_mps"} <= set(signals):
        check = trace_check(signals.dropna(subset=["vehicle_speed_ref_mps", "vehicle_speed_mps"]))
        meta.wltp = check.as_dict()
        if check.violations:
            observer.on_event(
                "warning",
                f"WLTP trace: {len(check.violations)} violations, {check.violation_time_s:.1f} s "
                f"outside the band, RMSSE {check.rmsse_kmh:.2f} km/h",
            )


def _check_lateness(health: dict[str, Any], observer: RunObserver) -> None:
    """Mark (and tell) each node whose p99 loop lateness exceeded the real-time budget."""
    for node, h in health.items():
        p99 = h.get("p99_lateness_s")
        over = p99 is not None and p99 > LATENESS_BUDGET_S
        h["p99_lateness_budget_s"] = LATENESS_BUDGET_S
        h["over_budget"] = bool(over)
        if over:
            observer.on_event(
                "warning",
                f"node {node}: p99 loop lateness {p99 * 1e3:.2f} ms exceeds its budget of "
                f"{LATENESS_BUDGET_S * 1e3:g} ms",
            )


def _kept(err: RunStoreError, writer: RunWriter) -> str:
    """The error, and where the rows recorded so far wait to be recovered."""
    text = str(err)
    if "runs recover" in text:  # the journal's own message says it already
        return text
    return (
        f"{text}; the rows recorded are kept in {writer.dir} "
        f"(xilbench runs recover {writer.run_id})"
    )


def report_bench(bench: dict[str, Any], observer: RunObserver) -> None:
    """Bench faults, CAN errors and missed frames of the run, told to the operator."""
    if bench.get("faults_seen"):
        observer.on_event("error", f"MiniHiL bench reported faults: {bench.get('fault_text')}")
    for text in bench.get("errors", [])[:3]:
        observer.on_event("error", f"MiniHiL CAN bus: {text}")
    missed = int(bench.get("missed_frames", 0) or 0)
    rejected = int(bench.get("rejected_frames", 0) or 0)
    if missed or rejected:
        observer.on_event(
            "warning", f"MiniHiL bench: {missed} status frames missed, {rejected} rejected"
        )
    status = bench.get("status", {})
    rates = ", ".join(
        f"{name} {info.get('rate_hz', 0):.0f}/{info.get('nominal_hz', 0):.0f} Hz"
        for name, info in status.items()
    )
    observer.on_event("info", f"MiniHiL bench frame rates (measured/nominal): {rates}")
