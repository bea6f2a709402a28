"""The Live view's plot window: the last ``WINDOW_S`` of the plotted signals (pure data, no
Textual). ``LiveModel`` keeps one and answers the panes' ``series`` questions from it."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from console.tui.live_link import WINDOW_S

if TYPE_CHECKING:
    from link.run import SampleBatch


@dataclass
class PlotWindow:
    """``time_s`` and the kept signals over the newest ``WINDOW_S`` of simulated time."""

    columns: dict[str, np.ndarray] = field(default_factory=dict)

    def add(self, batches: list[SampleBatch], names: Iterable[str]) -> None:
        """Append ``names`` of the (non-empty) ``batches``: only the batches that reach into
        the window are joined (an accelerated run drains hundreds of them a second)."""
        end = batches[-1].time_s[-1]
        first = len(batches) - 1
        while first > 0 and batches[first - 1].time_s[-1] >= end - WINDOW_S:
            first -= 1
        recent = batches[first:]
        new = {"time_s": np.concatenate([b.time_s for b in recent])}
        new |= {n: np.concatenate([b.columns[n] for b in recent]) for n in names}
        old = self.columns
        # Columns must line up: other signals than before start a fresh window.
        if old and set(old) == set(new) and old["time_s"][-1] >= end - WINDOW_S:
            new = {k: np.concatenate([old[k], v]) for k, v in new.items()}
        keep = new["time_s"] >= new["time_s"][-1] - WINDOW_S
        self.columns = {k: v[keep] for k, v in new.items()}

    def span(self) -> tuple[float, float] | None:
        """(first, last) simulated time in the window, ``None`` before the first sample."""
        t = self.columns.get("time_s")
        return (float(t[0]), float(t[-1])) if t is not None and len(t) else None

    def series(self, name: str) -> tuple[np.ndarray, np.ndarray] | None:
        """(time_s, values) of ``name``, or ``None`` if the window lacks it."""
        if name == "time_s" or name not in self.columns:
            return None
        return self.columns["time_s"], self.columns[name]
