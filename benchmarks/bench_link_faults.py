"""How fast a lost node is detected: kill -9 and SIGSTOP (hung) of node II in a real-time run.

Prints the time from the signal to the controller's fault event (goal: within about 1 s,
the Zenoh lease; the run is then stopped, its data written and committed).

    uv run python benchmarks/bench_link_faults.py
"""

from __future__ import annotations

import os
import re
import signal
import tempfile
import threading
import time
from pathlib import Path

from link.run import RunRequest, execute_run
from sim.errors import RunAbortedError


class Watch:
    def __init__(self) -> None:
        self.pid: int | None = None
        self.rows = 0
        self.ready = threading.Event()
        self.aborted_at: float | None = None

    def on_start(self, *args: object) -> None:
        pass

    def on_samples(self, batch: object) -> None:
        self.rows += 1
        if self.rows > 20:
            self.ready.set()

    def on_event(self, level: str, text: str) -> None:
        m = re.match(r"started node II \(pid (\d+)\)", text)
        if m:
            self.pid = int(m.group(1))
        if text.startswith("fault:") and self.aborted_at is None:
            self.aborted_at = time.monotonic()

    def on_finish(self, status: str, reason: str | None) -> None:
        pass


def one(sig: signal.Signals) -> float:
    watch = Watch()
    with tempfile.TemporaryDirectory() as tmp:
        req = RunRequest(
            config="A2",
            duration_s=60,
            mode="realtime",
            runs_dir=Path(tmp),
            options={"model": "toy"},
        )

        def target() -> None:
            try:
                execute_run(req, watch)
            except RunAbortedError:
                pass

        th = threading.Thread(target=target)
        th.start()
        watch.ready.wait(60)
        assert watch.pid is not None
        t0 = time.monotonic()
        os.kill(watch.pid, sig)
        th.join(60)
        if sig == signal.SIGSTOP:
            try:
                os.kill(watch.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    assert watch.aborted_at is not None
    return watch.aborted_at - t0


def main() -> None:
    for sig in (signal.SIGKILL, signal.SIGSTOP):
        print(f"{sig.name}: fault detected {one(sig):.3f} s after the signal")


if __name__ == "__main__":
    main()
