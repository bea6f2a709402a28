"""Run orchestration: the contract the CLI and the TUI use to make a run.

``execute_run(request, observer, stop)`` resolves the request once into a plan
(``link.plan.runplan.resolve``), runs it — in this process (A1) or over two node processes — until
its
end, a ``stop`` or a fault, and commits the run folder (``link.runs.finish.finish_run``). Live data
reaches the observer in batches (``SampleBatch``) so that a UI can throttle; events are short
texts with a level. ``on_start`` gets the (still hidden) run folder: an observer may write
files into it (the console's Rerun recorder writes ``recording.rrd``) and must close them in
``on_finish``, which runs before the folder is committed.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from host.private_tmp import refuse_if_unsafe
from link.plan.request import Mode, RunRequest
from link.plan.runplan import ResolvedRun, resolve
from link.record.observer import (
    BATCH_SAMPLES,
    FanOut,
    NullObserver,
    RunObserver,
    SampleBatch,
    StopRequest,
)
from link.record.runjson import base_meta
from link.runs.finish import RunOutcome, finish_run
from sim.errors import BenchError, ConfigError, FmuError
from store import RunMeta, RunWriter, new_run_id
from store.journal import Journal

if TYPE_CHECKING:
    from link.runs.networked_run import NetworkRun

__all__ = [
    "BATCH_SAMPLES",
    "FanOut",
    "Mode",
    "NullObserver",
    "RunObserver",
    "RunRequest",
    "SampleBatch",
    "StopRequest",
    "execute_run",
]


def _direct_fmu() -> Callable[..., RunOutcome]:
    """A1 with FMU modules: their steppers in this process (``link.runs.direct_fmu``)."""
    from link.runs.direct_fmu import run_direct_fmu

    return run_direct_fmu


def execute_run(
    request: RunRequest,
    observer: RunObserver | None = None,
    stop: threading.Event | None = None,
) -> Path:
    """Run ``request`` and return the committed run folder.

    A run that a stop or fault ends early is committed with status ``aborted`` and its reason,
    all samples up to that point kept; then ``RunAbortedError`` carries the folder's path.
    Invalid input raises ``ConfigError`` before any folder is made; a networked run that never
    started (a node did not appear) leaves no folder and raises ``LinkError``.
    """
    observer = observer or NullObserver()
    stop = stop or StopRequest()
    resolved = resolve(request, new_run_id)
    plan, cfg = resolved.plan, resolved.config
    from link.runs.direct_run import runs_in_one_process

    if cfg.coupling == "network" and not runs_in_one_process(plan, request.options):
        return _run_networked(resolved, observer, stop)
    if cfg.coupling not in ("direct", "network"):
        raise ConfigError(f"configuration {cfg.name}: unknown coupling {cfg.coupling!r}")
    from link.runs.direct_run import direct_sites, run_direct_plan

    run_here = _direct_fmu() if plan.fmus else run_direct_plan

    writer = RunWriter(request.runs_dir, plan.run_id)
    meta = base_meta(resolved)
    meta.plan = plan.summary()
    meta.sites = direct_sites()
    journal = _begin(writer, meta, stop)
    observer.on_start(plan.run_id, writer.dir, plan.duration_s)
    observer.on_event(
        "info", f"run {plan.run_id}: {cfg.name} on {plan.cycle.name}, {plan.duration_s:g} s"
    )
    try:
        try:
            outcome = run_here(plan, observer, stop, journal)
        except (BenchError, FmuError):
            # The software bench or an FMU did not start: nothing was run, nothing kept.
            observer.on_finish("failed", None)
            writer.discard()
            raise
        return finish_run(writer, meta, outcome, observer)
    finally:
        writer.release()


def _run_networked(resolved: ResolvedRun, observer: RunObserver, stop: threading.Event) -> Path:
    """A networked configuration: in this process in virtual time on the emulated link, or
    over the node processes (``link.runs.virtual_run.in_process``)."""
    from link.runs.virtual_run import TRANSPORT_KEY, VirtualRun, in_process

    request, plan = resolved.request, resolved.plan
    network: VirtualRun | NetworkRun
    if in_process(plan, request.options):
        network = VirtualRun(resolved)
    else:
        from link.runs.networked_run import NetworkRun

        network = NetworkRun(resolved)  # checks the placement options: before any folder
        refuse_if_unsafe()  # the ports and credentials go there: refused before any folder too
    writer = RunWriter(request.runs_dir, plan.run_id)
    meta = base_meta(resolved)
    meta.plan = network.plan.summary()
    meta.extra[TRANSPORT_KEY] = "in-process" if isinstance(network, VirtualRun) else "nodes"
    _begin(writer, meta, stop)
    try:
        return finish_run(writer, meta, network.run(writer, observer, stop), observer)
    finally:
        writer.release()  # committed, discarded, or left partial to recover


def _begin(writer: RunWriter, meta: RunMeta, stop: threading.Event) -> Journal:
    """run.json as far as it is known (status ``running``: what a recovery starts from) and the
    journal the rows stream into; a journal that cannot write stops the run."""

    def on_error(text: str) -> None:
        if isinstance(stop, StopRequest):
            stop.request(text)
        else:
            stop.set()

    writer.write_meta(meta)
    return writer.open_journal(on_error=on_error)
