"""Reading committed run folders: by path, run id or unique id prefix; tables on first use."""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sim.errors import RunStoreError
from store.layout import PARTIAL_SUFFIX, RUN_JSON, TABLES
from store.schema import RunMeta
from store.writer import is_being_written

if TYPE_CHECKING:  # pandas loads when a table is read: listing runs stays quick
    import numpy as np
    import pandas as pd


class StoredRun:
    """A committed run folder. ``meta`` is run.json as stored; ``info`` its typed view."""

    def __init__(self, path: Path, meta: dict[str, Any]) -> None:
        self.path = Path(path)
        self.meta = meta
        self._tables: dict[str, pd.DataFrame] = {}

    def __repr__(self) -> str:
        return f"StoredRun({str(self.path)!r})"

    @cached_property
    def info(self) -> RunMeta:
        return RunMeta.from_json(self.meta, f"run {self.path.name}: {RUN_JSON}")

    @property
    def run_id(self) -> str:
        return str(self.meta.get("run_id", self.path.name))

    @property
    def config(self) -> str:
        cfg = self.meta.get("config")
        return str(cfg.get("name", "?")) if isinstance(cfg, dict) else "?"

    @property
    def status(self) -> str:
        return str(self.meta.get("status", "?"))

    def has(self, name: str) -> bool:
        return (self.path / TABLES[name]).exists()

    def table(self, name: str, columns: Sequence[str] | None = None) -> pd.DataFrame:
        """A table, whole (kept for the next caller) or only ``columns`` (read from the file
        unless the whole table is already in memory)."""
        if name in self._tables:
            frame = self._tables[name]
            if columns is None:
                return frame
            missing = [c for c in columns if c not in frame.columns]
            if missing:
                raise RunStoreError(f"run {self.run_id}: {TABLES[name]} has no {missing[0]!r}")
            return frame[list(columns)]
        path = self.path / TABLES[name]
        if not path.exists():
            raise RunStoreError(f"run {self.run_id}: {TABLES[name]} is missing")
        try:
            import pandas as pd

            frame = pd.read_parquet(path, columns=list(columns) if columns is not None else None)
        except Exception as err:  # pyarrow raises several unrelated types
            raise RunStoreError(
                f"run {self.run_id}: {TABLES[name]} is corrupt: {_first_line(err)}"
            ) from err
        if columns is None:
            self._tables[name] = frame
        return frame

    def arrays(self, name: str, columns: Sequence[str]) -> dict[str, np.ndarray]:
        """``columns`` of a table as numpy arrays, read with pyarrow alone: a command that only
        computes on numbers (``compare``) need not import pandas (~0.2 s). A whole table
        already in memory is used as it is; a missing column names the run."""
        if name in self._tables:
            frame = self._tables[name]
            missing = [c for c in columns if c not in frame.columns]
            if missing:
                raise RunStoreError(f"run {self.run_id}: {TABLES[name]} has no {missing[0]!r}")
            return {c: frame[c].to_numpy(copy=True) for c in columns}
        path = self.path / TABLES[name]
        if not path.exists():
            raise RunStoreError(f"run {self.run_id}: {TABLES[name]} is missing")
        try:
            import pyarrow.parquet as pq

            with pq.ParquetFile(path) as file:
                present = set(file.schema_arrow.names)
                missing = [c for c in columns if c not in present]
                if missing:
                    raise RunStoreError(f"run {self.run_id}: {TABLES[name]} has no {missing[0]!r}")
                table = file.read(columns=list(columns))
            return {c: _numpy(table.column(c)) for c in columns}
        except RunStoreError:
            raise
        except Exception as err:  # pyarrow raises several unrelated types
            raise RunStoreError(
                f"run {self.run_id}: {TABLES[name]} is corrupt: {_first_line(err)}"
            ) from err

    def table_columns(self, name: str) -> list[str]:
        """Column names of a table, from the file's schema (no data read)."""
        if name in self._tables:
            return list(self._tables[name].columns)
        path = self.path / TABLES[name]
        try:
            import pyarrow.parquet as pq

            return list(pq.read_schema(path).names)
        except FileNotFoundError as err:
            raise RunStoreError(f"run {self.run_id}: {TABLES[name]} is missing") from err
        except Exception as err:
            raise RunStoreError(
                f"run {self.run_id}: {TABLES[name]} is corrupt: {_first_line(err)}"
            ) from err

    @property
    def signals(self) -> pd.DataFrame:
        return self.table("signals")

    @property
    def link(self) -> pd.DataFrame:
        return self.table("link")

    @property
    def health(self) -> pd.DataFrame:
        return self.table("health")


def _numpy(column: Any) -> np.ndarray:
    """A pyarrow column as a (writable) numpy array without importing pandas, which pyarrow's
    own ``to_numpy`` does: numbers through DLPack, booleans from Arrow's bit-packed layout
    (least significant bit first); anything else, or a column with nulls, through
    ``to_numpy`` (nulls become NaN or None, as in a pandas frame)."""
    import numpy as np
    import pyarrow.types as pt

    array = column.combine_chunks()
    if array.null_count == 0:
        if pt.is_boolean(array.type):
            bits = np.frombuffer(array.buffers()[1], dtype=np.uint8)
            unpacked = np.unpackbits(bits, bitorder="little")
            return unpacked[array.offset : array.offset + len(array)].astype(bool)
        if pt.is_integer(array.type) or pt.is_floating(array.type):
            return np.array(np.from_dlpack(array))
    return np.asarray(array.to_numpy(zero_copy_only=False))


def _first_line(err: Exception) -> str:
    """Errors name the run in one line; pyarrow's messages can run over several."""
    text = str(err)
    return text.splitlines()[0] if text else type(err).__name__


def _by_id(ref: str, runs_dir: Path) -> Path | None:
    """The committed folder ``ref`` names in ``runs_dir``: the exact run id first (an id that
    is the prefix of another is still that run), else the one folder it is a prefix of."""
    runs_dir = Path(runs_dir)
    if ref and "/" not in ref and not ref.startswith(".") and (runs_dir / ref).is_dir():
        return runs_dir / ref
    if not ref or not runs_dir.is_dir():
        return None
    candidates = [
        p for p in runs_dir.iterdir()
        if p.name.startswith(ref) and not p.name.startswith(".") and p.is_dir()
    ]  # fmt: skip
    if len(candidates) > 1:
        raise RunStoreError(f"run id {ref!r} is ambiguous in {runs_dir}")
    return candidates[0] if candidates else None


def load_run(ref: str | Path, runs_dir: Path | None = None) -> StoredRun:
    """Open a run by folder path or by run id (or unique id prefix) inside ``runs_dir``."""
    path = Path(ref)
    if not path.is_dir() and runs_dir is not None:
        path = _by_id(str(ref), runs_dir) or path
    if not path.is_dir():
        raise RunStoreError(f"run {ref}: no such run folder")
    return StoredRun(path=path, meta=_read_meta(path, str(ref)))


def _read_meta(path: Path, ref: str) -> dict[str, Any]:
    meta_path = path / RUN_JSON
    try:
        meta = json.loads(meta_path.read_bytes())
    except FileNotFoundError as err:
        raise RunStoreError(f"run {ref}: {RUN_JSON} is missing") from err
    except OSError as err:
        raise RunStoreError(f"run {ref}: {RUN_JSON} is unreadable: {err.strerror}") from err
    except (ValueError, RecursionError) as err:  # bad JSON, bad UTF-8, nesting
        raise RunStoreError(f"run {ref}: {RUN_JSON} is corrupt: {_first_line(err)}") from err
    if not isinstance(meta, dict):
        raise RunStoreError(f"run {ref}: {RUN_JSON} is not an object")
    return meta


def iter_runs(runs_dir: Path) -> Iterator[StoredRun]:
    """Committed runs in ``runs_dir``, oldest first; unreadable folders are skipped."""
    for entry in scan_runs(runs_dir):
        if isinstance(entry, StoredRun):
            yield entry


@dataclass(frozen=True)
class BrokenRun:
    """A committed folder that cannot be read as a run, and why (one line)."""

    path: Path
    reason: str
    meta: dict[str, Any] | None = None
    """run.json, if it parsed as an object (its values may still be mistyped)."""

    @property
    def run_id(self) -> str:
        return self.path.name


def scan_runs(runs_dir: Path) -> Iterator[StoredRun | BrokenRun]:
    """Every committed run folder of ``runs_dir``, oldest first: a run, or a broken one with
    why. A run folder holds run.json or a table; other folders (``comparisons``, an operator's
    own) are not runs."""
    runs_dir = Path(runs_dir)
    if not runs_dir.is_dir():
        return
    for path in sorted(runs_dir.iterdir()):
        if path.name.startswith(".") or not path.is_dir():
            continue
        if not any((path / f).exists() for f in (RUN_JSON, *TABLES.values())):
            continue
        try:
            yield load_run(path)
        except RunStoreError as err:
            yield BrokenRun(path, str(err).removeprefix(f"run {path}: "))


def check_run(run: StoredRun) -> str | None:
    """Why a committed run is broken, or None: its run.json against the schema, and each
    table's Parquet footer (the file's schema and row count, not its data) — a folder a
    listing can show without reading its tables."""
    try:
        info = run.info
    except RunStoreError as err:
        return str(err).removeprefix(f"run {run.path.name}: ")
    import pyarrow.parquet as pq

    for name, file in TABLES.items():
        path = run.path / file
        if not path.exists():
            if name == "signals":
                return f"{file} is missing"
            continue
        try:
            rows = pq.read_metadata(path).num_rows
        except Exception as err:  # pyarrow raises several unrelated types
            return f"{file} is corrupt: {_first_line(err)}"
        if name == "signals" and info.samples is not None and rows != info.samples:
            return f"{file} has {rows} rows, {RUN_JSON} says {info.samples} samples"
    return None


@dataclass(frozen=True)
class PartialRun:
    """A hidden ``.<run_id>.partial`` folder: a run being written, or the remains of a crash."""

    path: Path
    run_id: str
    writing: bool
    """A live process holds its writer lock: the run is still going."""
    meta: dict[str, Any] | None
    """run.json as written when the run began (status ``running``), or None if unreadable."""


def iter_partials(runs_dir: Path) -> Iterator[PartialRun]:
    """Partial run folders in ``runs_dir``, oldest first."""
    runs_dir = Path(runs_dir)
    if not runs_dir.is_dir():
        return
    for path in sorted(runs_dir.iterdir()):
        name = path.name
        if path.is_dir() and name.startswith(".") and name.endswith(PARTIAL_SUFFIX):
            try:
                meta = json.loads((path / RUN_JSON).read_text())
            except (OSError, ValueError):
                meta = None
            yield PartialRun(
                path=path,
                run_id=name[1 : -len(PARTIAL_SUFFIX)],
                writing=is_being_written(path),
                meta=meta if isinstance(meta, dict) else None,
            )


def find_partial(ref: str | Path, runs_dir: Path | None = None) -> Path:
    """A partial folder by path, or by run id (or unique id prefix) inside ``runs_dir``."""
    path = Path(ref)
    if path.is_dir() and path.name.endswith(PARTIAL_SUFFIX):
        return path
    if runs_dir is not None:
        partials = list(iter_partials(runs_dir))
        exact = [p.path for p in partials if p.run_id == str(ref)]
        found = exact or [p.path for p in partials if p.run_id.startswith(str(ref))]
        if len(found) > 1:
            raise RunStoreError(f"run id {ref!r} is ambiguous among the partial runs in {runs_dir}")
        if found:
            return found[0]
    if path.is_dir():
        raise RunStoreError(f"{path} is not a partial run folder (.<run_id>.partial)")
    raise RunStoreError(f"run {ref}: no partial run folder in {runs_dir or '.'}")
