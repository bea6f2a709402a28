"""The run store: owns the run folder — its layout, writer, reader, run.json schema, atomic files.

``link`` (the producer) and ``analysis`` / ``console`` (the consumers) meet here and never import
each other for a run's files. ``store`` imports only ``sim.errors`` (and pandas when a table is
read or written).
"""

from store.layout import CAN_LOG, HEALTH, LINK, RECORDING, RUN_JSON, SIGNALS, TABLES
from store.reader import (
    BrokenRun,
    PartialRun,
    StoredRun,
    check_run,
    find_partial,
    iter_partials,
    iter_runs,
    load_run,
    scan_runs,
)
from store.schema import CycleInfo, LinkSummary, RunMeta
from store.writer import RunWriter, new_run_id

__all__ = [
    "CAN_LOG",
    "HEALTH",
    "LINK",
    "RECORDING",
    "RUN_JSON",
    "SIGNALS",
    "TABLES",
    "BrokenRun",
    "CycleInfo",
    "LinkSummary",
    "PartialRun",
    "RunMeta",
    "RunWriter",
    "StoredRun",
    "check_run",
    "find_partial",
    "iter_partials",
    "iter_runs",
    "load_run",
    "new_run_id",
    "scan_runs",
]
