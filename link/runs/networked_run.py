"""A networked configuration (coupling = "network") as a run: two node processes and the
controller (``link.controller.controller``), the options of ``link.plan.options``.

With a remote node in real time the real network is the link (no emulation); in accelerated
mode the configured link model is applied in simulated time in any case (the network then only
costs speed).
"""

from __future__ import annotations

import threading
from dataclasses import replace
from typing import Any

import numpy as np

from link.controller.controller import Controller, ControllerResult
from link.plan.options import placement_from_options
from link.plan.runplan import ResolvedRun, RunPlan
from link.protocol import wire as w
from link.protocol.guard import suspect_reasons
from link.protocol.wire import Role
from link.record.observer import RunObserver, SampleBatch
from link.record.summary import link_table
from link.runs.finish import RunOutcome, report_bench, run_suspect
from sim.errors import ConfigError, LinkError
from store import CAN_LOG, RunWriter


class NetworkRun:
    """One networked run; the constructor checks the placement options (before any folder)."""

    def __init__(self, resolved: ResolvedRun) -> None:
        self.resolved = resolved
        self.placement = placement_from_options(resolved.request.options)
        remote = self.placement.remote_role is not None
        if resolved.plan.can is not None and self.placement.remote_role == Role.II:
            raise ConfigError(
                f"--can-interface {resolved.plan.can.interface}: Module II runs at the remote "
                "site, whose bench is that node's own option (xilbench node II "
                "--can-interface ... --can-channel ...); a plan never carries a bus"
            )
        self.plan = replace(
            resolved.plan, emulate=not (remote and resolved.plan.mode == "realtime")
        )

    def run(self, writer: RunWriter, observer: RunObserver, stop: threading.Event) -> RunOutcome:
        plan = self.plan
        if self.resolved.config.drivetrain == "bench" and self.placement.remote_role != Role.II:
            # A local Module II node logs the bench's CAN traffic next to the run's data.
            plan = replace(plan, can_log=str(writer.dir / CAN_LOG))
        observer.on_start(plan.run_id, writer.dir, plan.duration_s)
        self._announce(plan, observer)
        ctl = self._controller(plan, writer, observer, stop)
        try:
            result = ctl.run()
        except LinkError:
            observer.on_finish("failed", None)
            writer.discard()
            raise
        return self._outcome(plan, result, observer, stop)

    def _announce(self, plan: RunPlan, observer: RunObserver) -> None:
        cfg, placement = self.resolved.config, self.placement
        observer.on_event(
            "info", f"run {plan.run_id}: {cfg.name} over two nodes, {plan.duration_s:g} s"
        )
        if placement.insecure:
            observer.on_event(
                "warning",
                "two sites without mutual TLS (option insecure): anyone who reaches the "
                "endpoints can join the run and read its key",
            )
        if cfg.location == "two-sites" and placement.remote_role is None:
            observer.on_event(
                "info",
                f"{cfg.name} puts the modules at two sites; no remote node given "
                f"(--option endpoint=...), so both run here with the link emulated ({cfg.link})",
            )

    def _controller(
        self, plan: RunPlan, writer: RunWriter, observer: RunObserver, stop: threading.Event
    ) -> Controller:
        """The controller, its tables going to the observer live and into the journal."""

        def on_signals(time_s: np.ndarray, cols: dict[str, np.ndarray]) -> None:
            observer.on_samples(SampleBatch(time_s=time_s, columns=cols))

        def on_link(time_s: np.ndarray, cols: dict[str, np.ndarray]) -> None:
            observer.on_link(SampleBatch(time_s=time_s, columns=cols))

        journal = writer.journal

        def on_table(batch: w.TableBatch) -> None:
            # Each node's batches as they come, into the journal (a crash loses ≤ 1 s).
            if journal is not None:
                journal.append(journal_part(batch.table, batch.role), batch.columns)

        return Controller(
            plan,
            self.placement,
            writer.dir,
            stop=stop,
            on_signals=on_signals,
            on_link=on_link,
            on_table=on_table,
            on_event=observer.on_event,
        )

    def _outcome(
        self, plan: RunPlan, result: ControllerResult, observer: RunObserver, stop: threading.Event
    ) -> RunOutcome:
        """What the controller collected, as the run's tables and run.json fields."""
        cfg = self.resolved.config
        status, reason = result.status, result.reason
        bench = result.nodes.get("II", {}).pop("bench", None)
        result.nodes.get("II", {}).pop("aborted", None)
        if bench is not None:
            report_bench(bench, observer)
        if status != "complete" and stop.is_set() and reason == "stopped by the operator":
            reason = getattr(stop, "reason", reason)
        packets = int(result.nodes.get("I", {}).get("steps", len(result.signals)))
        link = link_table(result.link, packets)
        signals = result.signals
        if not signals.empty:
            # The roundtrip of the demand sent at each exchange, as A1's rtt_s column.
            signals["rtt_s"] = link["rtt_s"].reindex(range(len(signals))).to_numpy()
        bad = result.bad_messages + sum(
            int(v.get("bad_messages", 0)) for v in result.nodes.values()
        )
        counts = result.bad_input
        reasons = suspect_reasons(counts)
        meta: dict[str, Any] = {
            "sites": self._sites(result.nodes),
            "bad_input": counts,
            # A bench run: its CAN junk, counted by the bench client, too.
            "suspect": run_suspect(reasons, counts, bench if cfg.drivetrain == "bench" else None),
        }
        if cfg.drivetrain == "bench":
            meta["bench"] = bench
        return RunOutcome(
            status=status,
            reason=reason,
            signals=signals,
            link=link,
            wall_s=result.wall_s,
            health=result.health,
            link_model=cfg.link if plan.emulate else "real network",
            bad_messages=bad,
            meta=meta,
        )

    def _sites(self, nodes: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
        pl = self.placement
        out = []
        for role, info in nodes.items():
            remote = pl.is_remote(Role[role])
            out.append(
                {
                    "module": role,
                    "site": "remote" if remote else "local",
                    "endpoint": pl.remote_endpoint if remote else None,
                    **info,
                }
            )
        return out


def journal_part(table: w.Table, role: w.Role) -> str:
    """``signals.I``: one node's batches of one table (``link.runs.recover`` reads them back)."""
    return f"{table.name.lower()}.{role.name}"
