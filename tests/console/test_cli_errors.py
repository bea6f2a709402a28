"""Bad command lines are one line on stderr naming the option, exit status 2, no run folder."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest import xilbench


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["run", "A1", "--seed", "abc"], "xilbench run: error: argument --seed: invalid int"),
        (["run", "A1", "--duration", "ten"], "argument --duration: invalid float value: 'ten'"),
        (["run", "A1", "--bogus"], "unrecognized arguments: --bogus"),
        (["frobnicate"], "invalid choice: 'frobnicate'"),
        (["run", "A1", "--option", "endpoint=tcp/127.0.0.1:1"], "does not apply"),
    ],
)
def test_a_bad_command_line_is_one_line(tmp_path: Path, args: list[str], says: str) -> None:
    proc = xilbench(*args, "--runs-dir", tmp_path / "runs", check=False, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0], proc.stderr
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())
