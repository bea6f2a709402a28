"""Whole-or-nothing file writes for reports: a reader never sees half a report."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from sim.errors import RunStoreError


def write_text_atomic(path: Path, text: str) -> Path:
    """Write ``text`` to a hidden temporary file beside ``path`` and rename it."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except OSError as err:
        raise RunStoreError(f"cannot write {path}: {err.strerror}") from err
    return path


def publish_dir(staging: Path, final: Path) -> Path:
    """Move a fully written staging folder to ``final`` (replacing an older report there)."""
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
        raise RunStoreError(f"cannot write report folder {final}: {err.strerror}") from err
    return final
