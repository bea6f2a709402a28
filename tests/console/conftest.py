"""Fixtures for the console tests."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from tests.console.console_helpers import write_run


@pytest.fixture
def make_run(tmp_path: Path) -> Callable[..., Path]:
    def make(run_id: str, **kw: object) -> Path:
        return write_run(tmp_path / "runs", run_id, **kw)  # type: ignore[arg-type]

    return make
