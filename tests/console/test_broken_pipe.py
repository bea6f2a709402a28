"""A reader that stops reading: `xilbench run A1 | true` and the like, through real pipes.

The command finishes as it would have (the run is committed) with its own exit status, and
says nothing about the pipe: no traceback, no "Exception ignored" at exit.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from store import iter_partials, iter_runs


def closed_early(args: list[str], close: str) -> tuple[int, bytes, bytes]:
    """Run `xilbench ARGS` with stdout or stderr (``close``) a pipe whose reader closes it at
    once (before the command, still starting, writes); returns (status, stdout, stderr)."""
    r, w = os.pipe()
    other = subprocess.PIPE
    proc = subprocess.Popen(
        [sys.executable, "-m", "console.cli", *args],
        stdin=subprocess.DEVNULL,
        stdout=w if close == "stdout" else other,
        stderr=w if close == "stderr" else other,
    )
    os.close(w)
    os.close(r)  # the reader goes: the command's first write meets a broken pipe
    out, err = proc.communicate(timeout=300)
    return proc.returncode, out or b"", err or b""


def test_control_the_same_pipe_read_to_the_end_gets_the_output() -> None:
    r, w = os.pipe()
    proc = subprocess.Popen(
        [sys.executable, "-m", "console.cli", "configs"], stdout=w, stderr=subprocess.PIPE
    )
    os.close(w)
    with os.fdopen(r, "rb") as reader:
        text = reader.read()
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0 and err == b""
    assert text.startswith(b"config") and b"A1" in text


@pytest.mark.slow
def test_a_run_piped_into_true_completes_quietly(tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    code, _, err = closed_early(
        ["run", "A1", "--duration", "20", "--runs-dir", str(runs)], close="stdout"
    )
    assert (code, err) == (0, b"")
    (run,) = list(iter_runs(runs))
    assert run.status == "complete" and len(run.signals) == 2001
    assert list(iter_partials(runs)) == []


def test_a_listing_into_a_closed_pipe_exits_quietly() -> None:
    code, out, err = closed_early(["configs"], close="stdout")
    assert (code, out, err) == (0, b"", b"")


def test_an_error_line_to_a_closed_stderr_keeps_its_status() -> None:
    code, out, _ = closed_early(["run", "A1", "--duration", "-1"], close="stderr")
    assert code == 2 and out == b""
