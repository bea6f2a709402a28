"""Checks shared by the run-folder mode tests: every entry's permission bits."""

from __future__ import annotations

import os
import stat
from pathlib import Path


def modes(folder: Path) -> dict[str, str]:
    """Every entry under ``folder`` (itself as ``.``) -> its permission bits in octal."""
    out = {".": oct(stat.S_IMODE(os.lstat(folder).st_mode))}
    for path in Path(folder).rglob("*"):
        out[str(path.relative_to(folder))] = oct(stat.S_IMODE(os.lstat(path).st_mode))
    return out


def assert_private(folder: Path, files: str = "0o600", dirs: str = "0o700") -> dict[str, str]:
    """Each file ``files``, each folder ``dirs``; returns the modes (to say what was checked)."""
    got = modes(folder)
    want = {
        name: dirs if (Path(folder) / name).is_dir() else files for name in got
    }  # fmt: skip
    assert got == want
    return got
