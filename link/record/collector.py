"""The controller's collection of what the nodes publish: TABLE batches into the run's tables.

Batches arrive per node and table in order; the collector keeps them, hands each to
``on_table`` (the run's journal: on disk within a second), merges both nodes' signal rows of
the same exchanges for the live view, and rebuilds the tables at the end. A batch that does not
fit the run is refused whole (``add`` says so, the caller counts it): rows outside the run's
exchanges, more rows than the run has, other columns than the table's first batch, signal rows
that do not continue where the last batch ended.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from link.protocol import wire as w
from sim.units import EXCHANGE_DT

SignalsCallback = Callable[[np.ndarray, dict[str, np.ndarray]], None]
TableCallback = Callable[[w.TableBatch], None]


class Collector:
    """TABLE batches by (table, role), and the live merge of both nodes' signal rows."""

    def __init__(
        self,
        on_signals: SignalsCallback | None,
        on_link: SignalsCallback | None = None,
        *,
        n_exchanges: int | None = None,
        on_table: TableCallback | None = None,
    ) -> None:
        self.n_exchanges = n_exchanges
        """The run's exchanges (None: no range check, for tools that read any batches)."""
        self.on_link = on_link
        self.on_table = on_table
        self.batches: dict[tuple[w.Table, w.Role], list[w.TableBatch]] = {}
        self.rows: dict[tuple[w.Table, w.Role], int] = {}
        self.on_signals = on_signals
        self._pending: dict[w.Role, list[w.TableBatch]] = {w.Role.I: [], w.Role.II: []}
        self._emitted = 0

    def refusal(self, batch: w.TableBatch) -> str | None:
        """Why ``batch`` does not fit the run (None: it does)."""
        key = (batch.table, batch.role)
        n = len(next(iter(batch.columns.values())))
        have = self.rows.get(key, 0)
        first = self.batches.get(key)
        if first and list(first[0].columns) != list(batch.columns):
            return "other columns than the table's first batch"
        if batch.table == w.Table.SIGNALS and batch.first_step != have:
            return f"signal rows from {batch.first_step}, expected {have}"
        if self.n_exchanges is None:
            return None
        limit = self.n_exchanges + 1  # Module I's feedback records 0 .. n
        if batch.first_step + n > limit or have + n > limit:
            return f"rows beyond the run's {self.n_exchanges} exchanges"
        seq = batch.columns.get("seq") if batch.table == w.Table.LINK else None
        if (
            seq is not None
            and len(seq)
            and not (np.isfinite(seq).all() and seq.min() >= 0 and seq.max() < self.n_exchanges)
        ):
            return "link rows of packets outside the run"
        return None

    def add(self, batch: w.TableBatch) -> str | None:
        """Keep ``batch``; or refuse it and say why (nothing of it is kept)."""
        refused = self.refusal(batch)
        if refused is not None:
            return refused
        key = (batch.table, batch.role)
        self.batches.setdefault(key, []).append(batch)
        n = len(next(iter(batch.columns.values())))
        self.rows[key] = self.rows.get(key, 0) + n
        if self.on_table is not None:
            self.on_table(batch)
        if batch.table == w.Table.SIGNALS and self.on_signals is not None:
            self._pending[batch.role].append(batch)
            self._emit()
        elif self.on_link is not None:
            self._emit_link(batch)
        return None

    def _emit_link(self, batch: w.TableBatch) -> None:
        """Link rows (Module I's echoes) and health rows, passed on as they come."""
        cols = batch.columns
        if batch.table == w.Table.LINK and {"sent_s", "rtt_s", "late"} <= set(cols):
            assert self.on_link is not None
            self.on_link(cols["sent_s"], {"rtt_s": cols["rtt_s"], "link_late": cols["late"]})
        elif batch.table == w.Table.HEALTH and {"step", "lateness_s", "compute_s"} <= set(cols):
            assert self.on_link is not None
            node = batch.role.name
            self.on_link(
                cols["step"] * EXCHANGE_DT,
                {
                    f"health_{node}_lateness_s": cols["lateness_s"],
                    f"health_{node}_compute_s": cols["compute_s"],
                },
            )

    def _emit(self) -> None:
        # Both nodes' rows of the same exchanges, in order (batches arrive in order per node).
        avail = min(self.rows.get((w.Table.SIGNALS, r), 0) for r in (w.Role.I, w.Role.II))
        if avail <= self._emitted or self.on_signals is None:
            return
        merged: dict[str, np.ndarray] = {}
        time_s = None
        for role in (w.Role.I, w.Role.II):
            cols = _concat(self._pending[role])
            start = self._pending[role][0].first_step if self._pending[role] else 0
            lo, hi = self._emitted - start, avail - start
            for name, col in cols.items():
                if name == "time_s":
                    time_s = col[lo:hi]
                else:
                    merged[name] = col[lo:hi]
            rest = {n: c[hi:] for n, c in cols.items()}
            left = len(next(iter(rest.values()), ()))
            self._pending[role] = [w.TableBatch(w.Table.SIGNALS, role, avail, rest)] if left else []
        self._emitted = avail
        if time_s is not None:
            self.on_signals(time_s, merged)

    def frame(self, table: w.Table, role: w.Role) -> pd.DataFrame:
        batches = self.batches.get((table, role), [])
        if not batches:
            return pd.DataFrame()
        df = pd.DataFrame(_concat(batches))
        if table != w.Table.LINK:
            df = df.drop_duplicates(subset=df.columns[0:1]).reset_index(drop=True)
        return df


def _concat(batches: list[w.TableBatch]) -> dict[str, np.ndarray]:
    if not batches:
        return {}
    names = list(batches[0].columns)
    return {n: np.concatenate([b.columns[n] for b in batches]) for n in names}


def merge_signals(one: pd.DataFrame, two: pd.DataFrame) -> pd.DataFrame:
    if one.empty or two.empty:
        return one if two.empty else two
    dup = [c for c in two.columns if c in one.columns and c != "time_s"]
    two = two.drop(columns=dup)
    return one.merge(two, on="time_s", how="outer").sort_values("time_s").reset_index(drop=True)


def health_frame(col: Collector) -> pd.DataFrame:
    frames = []
    for role in (w.Role.I, w.Role.II):
        df = col.frame(w.Table.HEALTH, role)
        if not df.empty:
            df.insert(0, "node", role.name)
            frames.append(df)
    if not frames:
        return pd.DataFrame(
            {
                "node": pd.Series(dtype=str),
                "step": pd.Series(dtype=np.int64),
                "lateness_s": pd.Series(dtype=float),
                "period_s": pd.Series(dtype=float),
                "compute_s": pd.Series(dtype=float),
                "late": pd.Series(dtype=bool),
                "overrun": pd.Series(dtype=bool),
            }
        )
    out = pd.concat(frames, ignore_index=True)
    out["step"] = out["step"].astype(np.int64)
    out["late"] = out["late"].astype(bool)
    out["overrun"] = out["overrun"].astype(bool)
    return out
