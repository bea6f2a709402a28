"""Disk space for a run's recording: the run's own rows come first.

A full disk once took the journal's place: Rerun's file writer had filled a 2 MB disk with
``recording.rrd`` before the journal's first write, so the run failed with nothing to recover.
The recording is a view of the tables, rebuilt from them at will (``runs recover``, ``runs
export --rrd``); the journal, the Parquet tables and run.json are the run. So before each
chunk goes into the recording the free space is measured (``statvfs``) and the recording
goes on only if, after the chunk, what the rest of the run still needs stays free:

* the journal's rows still to come (8 bytes a value, every column of every part),
* the Parquet tables, all written at the end while the journal is still there (at most the
  journal's size: zstd only makes them smaller),
* ``FIXED_RESERVE`` for run.json, the nodes' logs, a bench's CAN log, and slack.
"""

from __future__ import annotations

import os
from pathlib import Path

from sim.units import EXCHANGE_DT

MIB = 1 << 20
FIXED_RESERVE = 8 * MIB
RRD_BYTES_PER_VALUE = 24
"""What a sample of one entity costs in the recording at most (time, value, offsets)."""


class RecordingSpace:
    """Whether the recording in ``folder`` may take another chunk (``lacks``)."""

    def __init__(self, folder: Path, duration_s: float) -> None:
        self.folder = Path(folder)
        self.rows_total = max(0.0, duration_s) / EXCHANGE_DT + 1
        self.columns = 0
        """The tables' width, from the batches seen: until the first, only ``FIXED_RESERVE``
        is kept (the recording's file then holds a few kilobytes of header and views)."""
        self._kinds: dict[tuple[str, ...], int] = {}

    def saw(self, names: tuple[str, ...]) -> None:
        """A batch of these columns came: the tables' width is every kind's columns seen."""
        if names not in self._kinds:
            self._kinds[names] = len(names) + 1  # + its time column
            self.columns = sum(self._kinds.values())

    def reserve(self, t_s: float) -> int:
        """Bytes the run's tables still need once ``t_s`` simulated seconds are recorded."""
        rows_left = max(0.0, self.rows_total - t_s / EXCHANGE_DT)
        row = 8 * self.columns
        return int((rows_left + self.rows_total) * row) + FIXED_RESERVE

    def free(self) -> int:
        st = os.statvfs(self.folder)
        return st.f_bavail * st.f_frsize

    def lacks(self, t_s: float, values: int) -> str | None:
        """Why the recording must stop before ``values`` more samples, or None if they fit."""
        try:
            free = self.free()
        except OSError:
            return None  # the folder's own writes will say what is wrong
        keep = self.reserve(t_s)
        if free - values * RRD_BYTES_PER_VALUE >= keep:
            return None
        return (
            f"recording.rrd not written: {free / MIB:.1f} MiB free in {self.folder.parent}, "
            f"{keep / MIB:.0f} MiB kept for the run's tables"
        )
