"""Progress over many runs (a study, a sweep): runs done / to do and the time left.

On a terminal one bar line is redrawn in place (other lines are printed above it); otherwise
every finished run is one line, so a log or a pipe reads as a list of runs.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

BAR = 24


def left_text(seconds: float | None) -> str:
    if seconds is None:
        return "time left: ?"
    s = max(0, round(seconds))
    return f"about {s // 60} min {s % 60:02d} s left" if s >= 60 else f"about {s} s left"


class RunsProgress:
    """``done(text)`` after each run; ``say(text)`` for any other line."""

    def __init__(
        self,
        total: int,
        prefix: str,
        *,
        stream: TextIO | None = None,
        tty: bool | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.total = max(total, 0)
        self.prefix = prefix
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.clock = clock
        self.t0 = clock()
        self.count = 0
        self._bar_shown = False

    def left_s(self) -> float | None:
        """Elapsed per run done times the runs to do (runs may go in parallel: wall time)."""
        if not self.count:
            return None
        return (self.clock() - self.t0) / self.count * (self.total - self.count)

    def say(self, text: str) -> None:
        self._clear()
        self.stream.write(f"{self.prefix}: {text}\n")
        self._draw()

    def done(self, text: str) -> None:
        self.count = min(self.count + 1, self.total) if self.total else self.count + 1
        if self.tty:
            self._clear()
            self._draw(text)
        else:
            self.stream.write(
                f"{self.prefix}: [{self.count}/{self.total}] {text}; {left_text(self.left_s())}\n"
            )
        self.stream.flush()

    def close(self) -> None:
        if self._bar_shown:
            self.stream.write("\n")
            self._bar_shown = False
            self.stream.flush()

    def _clear(self) -> None:
        if self.tty and self._bar_shown:
            self.stream.write("\r\033[K")
            self._bar_shown = False

    def _draw(self, last: str = "") -> None:
        if not self.tty:
            return
        frac = self.count / self.total if self.total else 1.0
        bar = "#" * int(frac * BAR)
        tail = f"  {last}" if last else ""
        self.stream.write(
            f"\r{self.prefix}: [{bar:<{BAR}}] {self.count}/{self.total} runs, "
            f"{left_text(self.left_s())}{tail}"
        )
        self._bar_shown = True
