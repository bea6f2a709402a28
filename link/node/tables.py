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

from link.protocol import keys
from link.protocol import wire as w


@dataclass
class TableRows:
    """Rows of one table of one node (columns fixed by the first row or block)."""

    table: w.Table
    role: w.Role
    names: list[str] = field(default_factory=list)
    rows: list[tuple[float, ...]] = field(default_factory=list)
    """Rows added one at a time (real time), not yet in ``blocks``."""
    blocks: list[np.ndarray] = field(default_factory=list)
    """Row blocks (accelerated: one per stepped block), in order."""
    pending: int = 0
    first_step: int = 0
    published: int = 0

    def __len__(self) -> int:
        return self.pending

    def add(self, step: int, row: dict[str, float]) -> None:
        if not self.names:
            self.names = list(row)
        if not self.pending:
            self.first_step = step
        self.rows.append(tuple(float(row.get(n, np.nan)) for n in self.names))
        self.pending += 1

    def add_block(self, first_step: int, names: list[str], block: np.ndarray) -> None:
        """Consecutive rows from ``first_step`` on, columns ``names`` (as the first block's)."""
        if not self.names:
            self.names = list(names)
        elif names != self.names:
            raise ValueError(f"{self.table.name}: columns changed within a run")
        if not self.pending:
            self.first_step = first_step
        self._rows_to_block()
        self.blocks.append(block)
        self.pending += len(block)

    def _rows_to_block(self) -> None:
        if self.rows:
            arr = np.array(self.rows, dtype=np.float64).reshape(len(self.rows), len(self.names))
            self.blocks.append(arr)
            self.rows = []

    def take(self) -> w.TableBatch | None:
        if not self.pending:
            return None
        self._rows_to_block()
        arr = self.blocks[0] if len(self.blocks) == 1 else np.concatenate(self.blocks)
        cols = {n: np.ascontiguousarray(arr[:, i]) for i, n in enumerate(self.names)}
        batch = w.TableBatch(self.table, self.role, self.first_step, cols)
        self.published += self.pending
        self.blocks, self.pending = [], 0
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
        if not force and len(rows) < self.rows_per_batch:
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
            if force or len(self.link) >= self.rows_per_batch:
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
