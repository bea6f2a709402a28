"""Writing one run folder: hidden while written, visible under its name only when committed.

A run is written into ``.<run_id>.partial`` and renamed to ``<run_id>`` only when ``run.json``
is in place, so a crash never leaves a folder that looks complete. An aborted run is still
committed (status ``aborted`` with its reason): the data up to the fault is kept.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
from dataclasses import asdict, is_dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sim.errors import RunStoreError
from store.files import write_atomic, write_bytes_atomic
from store.layout import RECORDING, RUN_JSON, TABLES, partial_name
from store.schema import RunMeta

if TYPE_CHECKING:  # pandas loads only when a table is written
    import pandas as pd


def new_run_id(config: str, now: datetime | None = None) -> str:
    """``20261213-081500-A1-3f9c``: sortable by start time, unique, names its configuration."""
    stamp = (now or datetime.now(UTC)).strftime("%Y%m%d-%H%M%S")
    return f"{stamp}-{config}-{secrets.token_hex(2)}"


def parquet_options(frame: pd.DataFrame) -> dict[str, Any]:
    """How a table is encoded: zstd (level 1), dictionaries only for text columns.

    Simulated signals are floats that almost never repeat, sequence numbers never do, and
    flags are one bit anyway: pyarrow's default tries a dictionary for every column first and
    falls back to plain, which was four fifths of the time of writing signals.parquet
    (180,001 × 23: 0.33 s → 0.09 s). zstd at level 1 costs about what snappy does and gives
    smaller files that read faster (signals 28 → 20 MB, link 3.0 → 0.6 MB). Any Parquet
    reader reads them.
    """
    from pandas.api.types import is_object_dtype, is_string_dtype

    dictionary = [
        str(c)
        for c, dtype in frame.dtypes.items()
        if is_string_dtype(dtype) or is_object_dtype(dtype) or dtype == "category"
    ]
    return {"compression": "zstd", "compression_level": 1, "use_dictionary": dictionary}


class RunWriter:
    """Writes one run folder; ``commit`` makes it visible under its final name."""

    def __init__(self, runs_dir: Path, run_id: str) -> None:
        self.runs_dir = Path(runs_dir)
        self.run_id = run_id
        self.final_dir = self.runs_dir / run_id
        self.dir = self.runs_dir / partial_name(run_id)
        try:
            self.runs_dir.mkdir(parents=True, exist_ok=True)
            if self.final_dir.exists():
                raise RunStoreError(f"run folder {self.final_dir} already exists")
            self.dir.mkdir()
            probe = self.dir / ".probe"
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as err:
            raise RunStoreError(
                f"cannot write runs folder {self.runs_dir}: {err.strerror}"
            ) from err

    @property
    def rrd_path(self) -> Path:
        return self.dir / RECORDING

    def write_table(self, name: str, frame: pd.DataFrame) -> Path:
        """Write ``signals``, ``link`` or ``health`` as Parquet (``parquet_options``)."""
        options = parquet_options(frame)
        return write_atomic(
            self.dir / TABLES[name], lambda tmp: frame.to_parquet(tmp, index=False, **options)
        )

    def write_meta(self, meta: RunMeta | dict[str, Any]) -> Path:
        obj = meta.to_json() if isinstance(meta, RunMeta) else meta
        data = json.dumps(obj, indent=2, default=_json_default).encode()
        return write_bytes_atomic(self.dir / RUN_JSON, data)

    def commit(self) -> Path:
        """Rename the folder to its final name; ``run.json`` must have been written."""
        if not (self.dir / RUN_JSON).exists():
            raise RunStoreError(f"run {self.run_id}: run.json was never written")
        os.replace(self.dir, self.final_dir)
        return self.final_dir

    def discard(self) -> None:
        """Remove a run that produced nothing worth keeping (failed before its first sample)."""
        shutil.rmtree(self.dir, ignore_errors=True)


def _json_default(obj: object) -> object:
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, datetime):
        return obj.isoformat()
    if is_dataclass(obj) and not isinstance(obj, type):
        to_json = getattr(obj, "to_json", None)
        if to_json is not None:
            return to_json()
        return asdict(obj)
    if hasattr(obj, "item"):  # numpy scalars
        return obj.item()
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"cannot serialise {type(obj).__name__}")
