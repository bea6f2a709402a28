"""Real time: the receiver's hold queue, which applies an emulated link delay in wall time.

A received packet is held until its due time (arrival + the delay drawn for it) and then
delivered by this queue's thread. Deliveries run with the run's condition held (they change
what the loop reads); ``after_deliveries`` runs without it (it publishes, which may block).
"""

from __future__ import annotations

import heapq
import threading
from collections.abc import Callable


class HoldQueue:
    def __init__(
        self,
        cond: threading.Condition,
        clock: Callable[[], int],
        after_deliveries: Callable[[], None] = lambda: None,
    ) -> None:
        self.cond = cond
        self.clock = clock
        self.after_deliveries = after_deliveries
        self._heap: list[tuple[int, int, Callable[[], None]]] = []
        self._order = 0
        self._stopping = False
        self._thread: threading.Thread | None = None

    def __len__(self) -> int:
        return len(self._heap)

    def schedule(self, due_ns: int, deliver: Callable[[], None]) -> None:
        """Run ``deliver`` at ``due_ns`` (monotonic); call with ``cond`` held."""
        self._order += 1
        heapq.heappush(self._heap, (due_ns, self._order, deliver))

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="hold-queue", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        with self.cond:
            self._stopping = True
            self.cond.notify_all()
        if self._thread is not None:
            self._thread.join(timeout_s)

    def _run(self) -> None:
        heap = self._heap
        while True:
            with self.cond:
                while True:
                    if self._stopping:
                        return
                    now = self.clock()
                    if heap and heap[0][0] <= now:
                        while heap and heap[0][0] <= now:
                            heapq.heappop(heap)[2]()
                        self.cond.notify_all()
                        break
                    timeout = (heap[0][0] - now) / 1e9 if heap else 0.05
                    self.cond.wait(min(timeout, 0.05))
            self.after_deliveries()
