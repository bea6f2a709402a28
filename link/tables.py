"""A node's table rows (signals, link, health) and their publishing in TABLE batches.

Rows are collected as tuples and published as float64 columns under
``xil/<run_id>/data/<role>/<table>`` once a batch is full (``RunPlan.rows_per_batch``), and
whatever is left when the run ends (``flush``). The controller (or any subscriber) rebuilds the
tables from the batches; DONE says how many rows each table had.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import zenoh

from link import keys
from link import wire as w


@dataclass
class TableRows:
    """Rows of one table of one node (columns fixed by the first row)."""

    table: w.Table
    role: w.Role
    names: list[str] = field(default_factory=list)
    rows: list[tuple[float, ...]] = field(default_factory=list)
    first_step: int = 0
    published: int = 0

    def add(self, step: int, row: dict[str, float]) -> None:
        if not self.names:
            self.names = list(row)
        if not self.rows:
            self.first_step = step
        self.rows.append(tuple(float(row.get(n, np.nan)) for n in self.names))

    def take(self) -> w.TableBatch | None:
        if not self.rows:
            return None
        arr = np.array(self.rows, dtype=np.float64).reshape(len(self.rows), len(self.names))
        cols = {n: arr[:, i] for i, n in enumerate(self.names)}
        batch = w.TableBatch(self.table, self.role, self.first_step, cols)
        self.published += len(self.rows)
        self.rows = []
        return batch


class TablePublisher:
    """The three tables of a node and their publishing (the link table from two threads)."""

    def __init__(
        self,
        session: zenoh.Session,
        run_id: str,
        role: w.Role,
        rows_per_batch: int,
        *,
        clock: Callable[[], int],
        next_seq: Callable[[], int],
    ) -> None:
        self.session = session
        self.run_id = run_id
        self.role = role
        self.rows_per_batch = rows_per_batch
        self.clock = clock
        self.next_seq = next_seq
        self.signals = TableRows(w.Table.SIGNALS, role)
        self.link = TableRows(w.Table.LINK, role)
        self.health = TableRows(w.Table.HEALTH, role)
        self.link_lock = threading.Lock()
        """Echoes add link rows from Zenoh's thread (accelerated) or the hold queue's."""

    def add_link_row(self, step: int, row: dict[str, float]) -> None:
        with self.link_lock:
            self.link.add(step, row)

    def publish(self, rows: TableRows, force: bool = False) -> None:
        if not force and len(rows.rows) < self.rows_per_batch:
            return
        batch = rows.take()
        if batch is None:
            return
        key = keys.data(self.run_id, self.role.name, batch.table.name.lower())
        self.session.put(
            key,
            w.encode_table(self.run_id, self.next_seq(), batch.first_step, self.clock(), batch),
            congestion_control=zenoh.CongestionControl.BLOCK,
        )

    def publish_link(self, force: bool = False) -> None:
        with self.link_lock:
            if force or len(self.link.rows) >= self.rows_per_batch:
                self.publish(self.link, force=True)

    def flush(self) -> None:
        self.publish(self.signals, force=True)
        self.publish(self.health, force=True)
        self.publish_link(force=True)

    def published(self) -> dict[str, int]:
        """Rows published per table (DONE's ``rows``: the controller waits for all of them)."""
        return {
            "signals": self.signals.published,
            "link": self.link.published,
            "health": self.health.published,
        }
