"""Whole-or-nothing writes: a reader never sees half a file or half a folder.

Every file is written under a hidden temporary name beside its target and renamed over it
(``os.replace`` is atomic on one file system).
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Callable
from pathlib import Path

from sim.errors import RunStoreError


def _tmp(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp")


def write_atomic(path: Path, write: Callable[[Path], object]) -> Path:
    """Let ``write(tmp)`` fill a temporary file, then rename it to ``path``."""
    path = Path(path)
    tmp = _tmp(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write(tmp)
        os.replace(tmp, path)
    except OSError as err:
        with contextlib.suppress(OSError):  # e.g. the parent is a file: there is no tmp
            tmp.unlink(missing_ok=True)
        raise RunStoreError(f"cannot write {path}: {err.strerror or err}") from err
    return path


def write_bytes_atomic(path: Path, data: bytes) -> Path:
    return write_atomic(path, lambda tmp: tmp.write_bytes(data))


def write_text_atomic(path: Path, text: str) -> Path:
    return write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def publish_dir(staging: Path, final: Path) -> Path:
    """Move a fully written staging folder to ``final`` (replacing an older one there)."""
    try:
        if final.exists():
            old = final.with_name(f".{final.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            os.replace(final, old)
            os.replace(staging, final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(staging, final)
    except OSError as err:
        raise RunStoreError(f"cannot write folder {final}: {err.strerror}") from err
    return final
