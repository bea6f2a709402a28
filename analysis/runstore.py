"""The run store: run folders as DESIGN.md defines them.

A run is written into a hidden ``.<run_id>.partial`` folder and renamed to ``<run_id>`` only
when ``run.json`` is in place, so a crash never leaves a folder that looks complete. An aborted
run is still committed (status ``aborted`` with its reason): the data up to the fault is kept.
Tables are written with a temporary name and renamed, so a reader never sees half a file.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sim.errors import RunStoreError

if TYPE_CHECKING:  # pandas loads when a table is read: listing runs stays quick
    import pandas as pd

RUN_JSON = "run.json"
SIGNALS = "signals.parquet"
LINK = "link.parquet"
HEALTH = "health.parquet"
RECORDING = "recording.rrd"
TABLES = {"signals": SIGNALS, "link": LINK, "health": HEALTH}


def new_run_id(config: str, now: datetime | None = None) -> str:
    """``20261213-081500-A1-3f9c``: sortable by start time, unique, names its configuration."""
    stamp = (now or datetime.now(UTC)).strftime("%Y%m%d-%H%M%S")
    return f"{stamp}-{config}-{secrets.token_hex(2)}"


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


class RunWriter:
    """Writes one run folder; ``commit`` makes it visible under its final name."""

    def __init__(self, runs_dir: Path, run_id: str) -> None:
        self.runs_dir = Path(runs_dir)
        self.run_id = run_id
        self.final_dir = self.runs_dir / run_id
        self.dir = self.runs_dir / f".{run_id}.partial"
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
        """Write ``signals``, ``link`` or ``health`` as Parquet."""
        path = self.dir / TABLES[name]
        tmp = path.with_name(f".{path.name}.tmp")
        frame.to_parquet(tmp, index=False)
        os.replace(tmp, path)
        return path

    def write_meta(self, meta: dict[str, Any]) -> Path:
        path = self.dir / RUN_JSON
        _atomic_write_bytes(path, json.dumps(meta, indent=2, default=_json_default).encode())
        return path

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
    if hasattr(obj, "item"):  # numpy scalars
        return obj.item()
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"cannot serialise {type(obj).__name__}")


@dataclass
class StoredRun:
    """A committed run folder; tables are read on first use."""

    path: Path
    meta: dict[str, Any]
    _tables: dict[str, pd.DataFrame] = field(default_factory=dict, repr=False)

    @property
    def run_id(self) -> str:
        return str(self.meta.get("run_id", self.path.name))

    @property
    def config(self) -> str:
        return str(self.meta.get("config", {}).get("name", "?"))

    @property
    def status(self) -> str:
        return str(self.meta.get("status", "?"))

    def has(self, name: str) -> bool:
        return (self.path / TABLES[name]).exists()

    def table(self, name: str) -> pd.DataFrame:
        if name not in self._tables:
            path = self.path / TABLES[name]
            if not path.exists():
                raise RunStoreError(f"run {self.run_id}: {TABLES[name]} is missing")
            try:
                import pandas as pd

                self._tables[name] = pd.read_parquet(path)
            except Exception as err:  # pyarrow raises several unrelated types
                raise RunStoreError(f"run {self.run_id}: {TABLES[name]} is corrupt: {err}") from err
        return self._tables[name]

    @property
    def signals(self) -> pd.DataFrame:
        return self.table("signals")

    @property
    def link(self) -> pd.DataFrame:
        return self.table("link")

    @property
    def health(self) -> pd.DataFrame:
        return self.table("health")


def load_run(ref: str | Path, runs_dir: Path | None = None) -> StoredRun:
    """Open a run by folder path or by run id (or unique id prefix) inside ``runs_dir``."""
    path = Path(ref)
    if not path.is_dir() and runs_dir is not None:
        candidates = [p for p in Path(runs_dir).glob(f"{ref}*") if p.is_dir()]
        if len(candidates) > 1:
            raise RunStoreError(f"run id {ref!r} is ambiguous in {runs_dir}")
        if candidates:
            path = candidates[0]
    if not path.is_dir():
        raise RunStoreError(f"run {ref}: no such run folder")
    meta_path = path / RUN_JSON
    try:
        meta = json.loads(meta_path.read_text())
    except FileNotFoundError as err:
        raise RunStoreError(f"run {ref}: {RUN_JSON} is missing") from err
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise RunStoreError(f"run {ref}: {RUN_JSON} is corrupt: {err}") from err
    if not isinstance(meta, dict):
        raise RunStoreError(f"run {ref}: {RUN_JSON} is not an object")
    return StoredRun(path=path, meta=meta)


def iter_runs(runs_dir: Path) -> Iterator[StoredRun]:
    """Committed runs in ``runs_dir``, oldest first; unreadable folders are skipped."""
    runs_dir = Path(runs_dir)
    if not runs_dir.is_dir():
        return
    for path in sorted(runs_dir.iterdir()):
        if path.is_dir() and not path.name.startswith(".") and (path / RUN_JSON).exists():
            try:
                yield load_run(path)
            except RunStoreError:
                continue
