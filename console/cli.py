"""The ``xilbench`` entry point: one command, one subcommand per operator action.

Each subcommand lives in ``console/commands/<name>.py`` with ``register(subparsers)`` and
``main(args) -> int``. Errors of the ``XilbenchError`` tree become one line on stderr and a
non-zero exit status; anything else is a bug and keeps its traceback.

A reader that stops reading (``xilbench run A1 | true``, ``runs list | head -1``) does not
stop the command: what it would still have printed goes to ``/dev/null`` and the command
finishes as it would have — a run is run to its end and committed, a recovery of several
folders recovers them all — with its own exit status. Killing the command at the first
write to the closed pipe (SIGPIPE's default) would leave a run's folder half written.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any, NoReturn, TextIO

from sim.errors import XilbenchError

# Order is the order in --help.
COMMANDS = (
    "configs",
    "run",
    "node",
    "router",
    "bench_emulator",
    "compare",
    "study",
    "sweep",
    "runs",
    "fmu",
)


class OneLineParser(argparse.ArgumentParser):
    """A bad option is one line naming it (``xilbench run: error: argument --seed: invalid int
    value: 'abc'``) and exit status 2; ``--help`` still shows the usage."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser with every subcommand, or with only the one of module ``only`` (``COMMANDS``).

    Registering a subcommand imports its module; some import a lot (``bench-emulator`` loads
    python-can, cantools and the bench emulator: half a second), so a command line that
    names its subcommand gets a parser with only that one. Its options, help and errors are
    the same; ``xilbench --help`` and unknown commands still get the full list.
    """
    parser = OneLineParser(
        prog="xilbench",
        description="Operator console for distributed X-in-the-loop FCEV powertrain tests. "
        "With no subcommand, opens the console (TUI).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS if only is None else (only,):
        importlib.import_module(f"console.commands.{name}").register(sub)
    return parser


RUST_LOG = (
    "warn,re_log_encoding::rrd::file_sink=off,re_log_encoding::rrd::encoder=off,"
    "re_sdk::recording_stream=off"
)
"""Rerun's own log lines about its file writer (a full disk) are off: the recorder reports
what became of ``recording.rrd`` itself, in the run's one line (``console.rerun.recorder``)."""


class PipeSafe:
    """A text stream whose writes never raise ``BrokenPipeError``: once the reader has gone,
    its file descriptor is pointed at ``/dev/null`` and writing goes on there."""

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            self._to_devnull()
            return len(text)

    def flush(self) -> None:
        try:
            self._stream.flush()
        except BrokenPipeError:
            self._to_devnull()

    def _to_devnull(self) -> None:
        with contextlib.suppress(OSError, ValueError):
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._stream.fileno())
            os.close(devnull)
        with contextlib.suppress(OSError, ValueError):
            self._stream.flush()  # what the buffer still held goes to /dev/null now

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


@contextlib.contextmanager
def _pipe_safe() -> Iterator[None]:
    """stdout and stderr as ``PipeSafe`` while a command runs (the TUI keeps the real ones)."""
    out, err = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = PipeSafe(out), PipeSafe(err)
    try:
        yield
    finally:
        for stream in (sys.stdout, sys.stderr):
            stream.flush()  # a closed pipe shows here at the latest, not at exit
        sys.stdout, sys.stderr = out, err


def main(argv: Sequence[str] | None = None) -> int:
    os.environ.setdefault("RERUN_ANALYTICS", "0")
    os.environ.setdefault("RUST_LOG", RUST_LOG)
    argv = sys.argv[1:] if argv is None else list(argv)
    module = {name.replace("_", "-"): name for name in COMMANDS}.get(argv[0]) if argv else None
    with _pipe_safe():
        parser = build_parser(module)
        args = parser.parse_args(argv)
    if args.command is None:
        from console.commands import tui

        return _run(lambda: tui.main(args))
    with _pipe_safe():
        return _run(lambda: int(args.func(args)))


def _run(command: Callable[[], int]) -> int:
    try:
        return int(command())
    except XilbenchError as err:
        print(f"xilbench: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("xilbench: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
