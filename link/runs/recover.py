"""``recover_run``: a crashed run's partial folder → an aborted run with what was recorded.

A run whose process died (kill -9, power to the controller's machine kept) leaves its hidden
``.<run_id>.partial`` folder: run.json as written when it began (status ``running``) and the
journal its rows streamed into (``store.journal``, on disk within a second). Recovery rebuilds
the tables from the journal exactly as the run would have (a direct run's as
``link.runs.direct_run``, a networked run's from each node's batches as the controller's collector),
and ends it through ``link.runs.finish.finish_run``: status ``aborted``, reason ``recovered after a
crash``, every run.json summary computed from the rows recovered. A partial that a live
process still holds (``store.writer.is_being_written``) is left alone.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Callable
from datetime import datetime
from pathlib import Path

import numpy as np
import pandas as pd
from pandas.api.types import is_numeric_dtype

from link.protocol import wire as w
from link.record.collector import Collector, health_frame, merge_signals
from link.record.observer import NullObserver, RunObserver, SampleBatch
from link.record.runjson import now_iso
from link.record.summary import link_table
from link.runs.finish import RunOutcome, finish_run
from sim.errors import RunAbortedError, RunStoreError
from sim.units import EXCHANGE_DT
from store import RECORDING, RUN_JSON, RunMeta, RunWriter
from store.journal import JOURNAL_DIR, JournalRead, read_journal

REASON = "recovered after a crash"
IN_PROCESS_SIGNALS = "signals"
"""The journal part of a networked run in one process: both modules' signal rows."""
REPLAY_ROWS = 6000
"""Rows per batch handed to the observer (a recording's chunk)."""


def recover_run(
    partial: Path, observer_for: Callable[[RunMeta], RunObserver] | None = None
) -> Path:
    """Commit the partial folder ``partial`` as an aborted run; returns the run folder.

    A crash's ``recording.rrd`` has no footer (the writer never closed it): it is removed, and
    ``observer_for(meta)``, if given, gets the recovered rows as a live run's observer would
    (``on_start``, the signals, the roundtrips and loop health, ``on_finish``) — the console's
    recorder rebuilds the recording from them."""
    partial = Path(partial)
    writer = RunWriter.resume(partial)  # refuses a folder a live process is writing
    try:
        meta = _read_meta(partial)
        if meta.status in ("complete", "aborted"):
            # It died after the final run.json, before the rename: the run is all there.
            return writer.commit()
        journal = read_journal(partial / JOURNAL_DIR)
        network = meta.config.get("coupling") == "network"
        outcome = _network_outcome(meta, journal) if network else _direct_outcome(journal)
        outcome.wall_s = _wall_s(meta, partial)
        meta.extra["recovered"] = {
            "at": now_iso(),
            "rows": {part: len(df) for part, df in sorted(journal.tables.items())},
            "cut_short": journal.cut,
        }
        try:
            (partial / RECORDING).unlink(missing_ok=True)
        except OSError as err:
            raise RunStoreError(f"cannot write run folder {partial}: {err.strerror}") from err
        observer = observer_for(meta) if observer_for is not None else NullObserver()
        _replay(observer, meta.run_id, partial, outcome, network)
        try:
            return finish_run(writer, meta, outcome, observer)
        except RunAbortedError as err:
            return Path(str(err.run_dir))
    except BaseException:
        writer.release()  # the folder stays as it was: partial, for another try
        raise


def _read_meta(partial: Path) -> RunMeta:
    where = f"run folder {partial}: {RUN_JSON}"
    try:
        obj = json.loads((partial / RUN_JSON).read_text())
    except FileNotFoundError as err:
        raise RunStoreError(f"{where} is missing (the run died before it began)") from err
    except (OSError, ValueError) as err:
        raise RunStoreError(f"{where} is unreadable: {err}") from err
    return RunMeta.from_json(obj, where)


def _direct_outcome(journal: JournalRead) -> RunOutcome:
    from link.runs.direct_run import JOURNAL_PART, SIGNALS, direct_tables

    rows = journal.tables.get(JOURNAL_PART)
    if rows is None:
        rows = pd.DataFrame({name: pd.Series(dtype=float) for name in SIGNALS})
    elif list(rows.columns)[: len(SIGNALS)] != list(SIGNALS):  # B1 adds the bench's
        raise RunStoreError(f"journal part {JOURNAL_PART!r}: not the columns of a direct run")
    signals, link = direct_tables(rows)
    return RunOutcome(status="aborted", reason=REASON, signals=signals, link=link, wall_s=0.0)


def _network_outcome(meta: RunMeta, journal: JournalRead) -> RunOutcome:
    """The tables as the controller (``link.controller.controller``) and
    ``link.runs.networked_run`` build them from the batches; a run in one process
    (``link.runs.virtual_run``) journals both modules' signal rows as one part, ``signals``."""
    col = Collector(None)
    merged = None
    for part, frame in sorted(journal.tables.items()):
        if part == IN_PROCESS_SIGNALS:
            merged = frame if "time_s" in frame else None
            if merged is None:
                raise RunStoreError(f"journal part {part!r}: no time_s column")
            continue
        table, _, role = part.partition(".")
        try:
            key = (w.Table[table.upper()], w.Role[role])
        except KeyError:
            raise RunStoreError(f"journal part {part!r}: not a table of a networked run") from None
        if len(frame):
            cols = {str(c): frame[c].to_numpy() for c in frame.columns}
            col.add(w.TableBatch(key[0], key[1], 0, cols))
    signals = merge_signals(
        col.frame(w.Table.SIGNALS, w.Role.I), col.frame(w.Table.SIGNALS, w.Role.II)
    )
    if merged is not None:
        signals = merged.reset_index(drop=True)
    if signals.empty:
        signals = pd.DataFrame({"time_s": pd.Series(dtype=float)})
    raw = col.frame(w.Table.LINK, w.Role.I)
    # The packets whose echo is recorded: the ones still in flight at the crash are unknown,
    # not lost.
    packets = int(raw["seq"].max()) + 1 if len(raw) else 0
    link = link_table(raw, packets)
    signals["rtt_s"] = link["rtt_s"].reindex(range(len(signals))).to_numpy()
    plan = meta.plan or {}
    return RunOutcome(
        status="aborted",
        reason=REASON,
        signals=signals,
        link=link,
        wall_s=0.0,
        health=health_frame(col),
        link_model=str(plan.get("link")) if plan.get("emulate", True) else "real network",
    )


def _replay(
    observer: RunObserver, run_id: str, folder: Path, outcome: RunOutcome, network: bool
) -> None:
    """The recovered rows to ``observer`` in a live run's batches: the signals (a networked
    run's roundtrips apart, at their send times, as its controller passes them), loop health."""
    signals = outcome.signals
    t = signals["time_s"].to_numpy(dtype=float) if "time_s" in signals else np.zeros(0)
    observer.on_start(run_id, folder, float(t[-1]) if len(t) else 0.0)
    skip = {"time_s", "rtt_s"} if network else {"time_s"}
    cols = {
        str(c): signals[c].to_numpy(dtype=float)
        for c in signals.columns
        if c not in skip and is_numeric_dtype(signals[c])
    }
    for at in range(0, len(t), REPLAY_ROWS):
        end = at + REPLAY_ROWS
        observer.on_samples(SampleBatch(t[at:end], {n: v[at:end] for n, v in cols.items()}))
    link = outcome.link
    if network and {"sent_s", "rtt_s", "late", "lost"} <= set(link) and len(link):
        got = link[~link["lost"].to_numpy(dtype=bool)]
        observer.on_link(
            SampleBatch(
                got["sent_s"].to_numpy(dtype=float),
                {"rtt_s": got["rtt_s"].to_numpy(dtype=float),
                 "link_late": got["late"].to_numpy(dtype=float)},
            )
        )  # fmt: skip
    health = outcome.health
    if health is not None and len(health):
        for node, df in health.groupby("node"):
            observer.on_link(
                SampleBatch(
                    df["step"].to_numpy(dtype=float) * EXCHANGE_DT,
                    {f"health_{node}_lateness_s": df["lateness_s"].to_numpy(dtype=float),
                     f"health_{node}_compute_s": df["compute_s"].to_numpy(dtype=float)},
                )
            )  # fmt: skip


def _wall_s(meta: RunMeta, partial: Path) -> float:
    """From the start to the journal's last write (what the files can tell)."""
    try:
        started = datetime.fromisoformat(meta.started_at).timestamp()
    except (TypeError, ValueError):
        return 0.0
    last = started
    for path in (partial / JOURNAL_DIR).glob("*"):
        with contextlib.suppress(OSError):
            last = max(last, os.stat(path).st_mtime)
    return max(0.0, last - started)
