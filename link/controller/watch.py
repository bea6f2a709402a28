"""The controller's view of a run's nodes, kept up to date by Zenoh's callbacks.

Which nodes are present (liveliness), READY, DONE or ABORTed, why the run must stop (the first
fault wins, but a node's own ABORT reason beats the loss of its token), the TABLE batches
(``Collector``) and the counts of what was refused: every message passes the run's guard
(``link.protocol.guard``: tag, structure, sender, sequence), a batch must come from the node its key
names and lie within the run's exchanges. All fields are guarded by ``cond``.
"""

from __future__ import annotations

import threading
from typing import Any

import zenoh

from link.protocol import wire as w
from link.protocol.guard import BadInput, Guard
from link.record.collector import Collector


class RunWatch:
    def __init__(
        self, run_id: str, collector: Collector, stop_event: threading.Event, key: w.WireKey
    ) -> None:
        self.run_id = run_id
        self.bad = BadInput()
        self.guard = Guard(key, run_id, self.count_bad)
        self.collector = collector
        self.stop_event = stop_event
        self.cond = threading.Condition()
        self.present: set[str] = set()
        self.ready: dict[str, dict[str, Any]] = {}
        self.done: dict[str, dict[str, Any]] = {}
        self.aborted: dict[str, str] = {}
        self.abort_reason: str | None = None
        self.lost_first: str | None = None
        """The node whose loss is the abort's reason (until its own ABORT says better)."""
        self.lost_node: str | None = None
        """The node whose loss is the abort's reason, as this watch or its peer saw it
        (its own ABORT clears it: then it said why)."""
        self.bad_messages = 0
        self.running = False
        """START was sent: from now on a node that leaves before DONE is lost."""

    def count_bad(self, category: str) -> None:
        self.bad.add(category)
        with self.cond:
            self.bad_messages += 1

    def on_data(self, sample: zenoh.Sample) -> None:
        parts = str(sample.key_expr).split("/")  # xil/<run>/data/<role>/<table>
        role = parts[3] if len(parts) == 5 else None
        if role not in ("I", "II"):
            self.count_bad("unexpected")
            return
        msg = self.guard.open(sample.payload.to_bytes(), (w.Sender[role],))
        if msg is None:
            return
        batch = msg.body
        if (
            msg.header.kind != w.Kind.TABLE
            or batch.role.name != role
            or batch.table.name.lower() != parts[4]
        ):
            self.count_bad("unexpected")
            return
        with self.cond:
            refused = self.collector.add(batch)
            self.cond.notify_all()
        if refused:
            self.count_bad("out_of_range")

    def on_ctl(self, sample: zenoh.Sample) -> None:
        who = str(sample.key_expr).rsplit("/", 1)[-1]
        if who == "ctl":
            return  # our own START/STOP/ABORT
        if who not in ("I", "II"):
            self.count_bad("unexpected")
            return
        msg = self.guard.open(sample.payload.to_bytes(), (w.Sender[who],))
        if msg is None:
            return
        with self.cond:
            if msg.header.kind == w.Kind.READY:
                self.ready[who] = msg.body
            elif msg.header.kind == w.Kind.DONE:
                self.done[who] = msg.body
            elif msg.header.kind == w.Kind.ABORT:
                self.aborted[who] = msg.body
                # A node that gives up says why, and then leaves: its reason is the better one
                # even if its liveliness token was seen to go first.
                if self.abort_reason is None or self.lost_first == who:
                    # A node that lost its peer says so as this watch would have (whichever
                    # of the two saw the lease go first).
                    lost_peer = str(msg.body).startswith("lost node ")
                    self.abort_reason = str(msg.body) if lost_peer else f"node {who}: {msg.body}"
                    self.lost_first = None
                    named = str(msg.body).split(" ")[2:3] if lost_peer else []
                    self.lost_node = named[0] if named and named[0] in ("I", "II") else None
            else:
                self.bad_messages += 1
                self.bad.add("unexpected")
            self.cond.notify_all()

    def on_alive(self, sample: zenoh.Sample) -> None:
        who = str(sample.key_expr).rsplit("/", 1)[-1]
        with self.cond:
            if sample.kind == zenoh.SampleKind.PUT:
                self.present.add(who)
            else:
                self.present.discard(who)
                if (
                    self.running
                    and who in ("I", "II")
                    and who not in self.done
                    and self.abort_reason is None
                    # After a STOP a node leaves right after its DONE, and the token's drop
                    # may overtake the DONE: that is the stop, not a loss.
                    and not self.stop_event.is_set()
                ):
                    self.abort_reason = f"lost node {who} (it stopped answering)"
                    self.lost_first = self.lost_node = who
            self.cond.notify_all()

    def settled(self) -> bool:
        """Each node has said DONE or ABORT, or is gone (called with ``cond`` held)."""
        return all(
            r in self.done or r in self.aborted or r not in self.present for r in ("I", "II")
        )

    def node_info(self) -> dict[str, dict[str, Any]]:
        """Per node: what it said in READY and DONE (pid, steps, counters, rows, bench)."""
        return {r: {**self.ready.get(r, {}), **self.done.get(r, {})} for r in ("I", "II")}

    def all_rows_in(self) -> bool:
        """Every row each node's DONE announced has arrived (called with ``cond`` held)."""
        for role, info in self.done.items():
            for table, n in info.get("rows", {}).items():
                if self.collector.rows.get((w.Table[table.upper()], w.Role[role]), 0) < n:
                    return False
        return True
