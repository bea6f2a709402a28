"""The bench client's CAN side in real time (``BenchLink``).

A command sender and a status receiver, one thread each. The sender puts the current
``Setpoint`` on the bus every command cycle (10 ms, from the DBC) with the rolling counter and
checksum, whatever the caller does, and falls back to zero torque with enable off by itself
when the setpoint has not been renewed for ``stale_command_s`` (Module II stopped, the site
link was lost, the run was stopped). The receiver keeps the newest decoded status frame of
each kind and wakes waiters on every mechanical frame. What it shares with the lock-step link
(the bus, the encoder, the handling of errors and received frames) is ``hw.can_side``.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

import can

from hw.bus import BusSpec, TrafficLog
from hw.can_side import SAFE_SENDS_ON_STOP, CanSide, Setpoint
from hw.decoder import FrameDecoder
from hw.telemetry import BenchTelemetry
from sim.errors import BenchError

SEND_LOCK_TIMEOUT_S = 1.0
"""How long ``stop`` waits for a sender stuck in the driver before it gives up its safe sends
(the bench's watchdog then brings it to zero torque)."""


class BenchLink(CanSide):
    """Real time: the bus, the sender and receiver threads, and the state they share."""

    def __init__(
        self,
        bus: can.BusABC,
        spec: BusSpec,
        telemetry: BenchTelemetry,
        decoder: FrameDecoder,
        *,
        stale_command_s: float,
        log: TrafficLog | None = None,
        owns_bus: bool = False,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        super().__init__(bus, spec, telemetry, decoder, log=log, owns_bus=owns_bus, clock=clock)
        self._stale_command_s = stale_command_s
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    def start(self) -> None:
        for target, name in ((self._receive_loop, "bench-rx"), (self._send_loop, "bench-tx")):
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)

    def stop(self) -> None:
        """Stop the threads, send the safe command, close the log and release the bus.

        The safe command is set first, so a sender that does not stop in time sends it
        itself; the closing thread's own safe sends go through the same send lock as the
        sender's (never two frames encoded at once).
        """
        with self.fresh:
            self.setpoint = Setpoint(time_s=math.inf)
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=1.0)
        for _ in range(SAFE_SENDS_ON_STOP):
            try:
                self.send(Setpoint(), lock_timeout_s=SEND_LOCK_TIMEOUT_S)
            except BenchError as err:
                self.errors.append(f"safe command on close: {err}")
                break
            time.sleep(self.cycle_s)
        self._close_bus()

    def wait_for_status(self, after_seq: int, deadline_s: float) -> bool:
        """With ``fresh`` held: wait for a mechanical frame newer than ``after_seq`` or an
        error; False at the deadline."""
        while self.mech_seq <= after_seq and not self.errors:
            left = deadline_s - self._clock()
            if left <= 0:
                return False
            self.fresh.wait(timeout=left)
        return True

    def _send_loop(self) -> None:
        period = self.cycle_s
        # Cycles are scheduled on a fixed grid from the start, so one late wake-up does not
        # shift every later frame.
        start = time.monotonic()
        slot = 0
        while not self._stop.is_set():
            now = self._clock()
            with self.fresh:
                setpoint = self.setpoint
                if setpoint.enable and now - setpoint.time_s > self._stale_command_s:
                    # The caller stopped exchanging: Module II or the site link is gone.
                    self.setpoint = setpoint = Setpoint(time_s=now)
                    self._telemetry.safe_stop("stale_command")
                if self.estop_latched:
                    setpoint = Setpoint(estop=True)
            try:
                self.send(setpoint)
            except BenchError as err:
                self.record_error(str(err))
                return
            self._telemetry.command_cycle(time.monotonic())
            slot += 1
            wait = start + slot * period - time.monotonic()
            if wait < 0:
                # Late by more than a cycle: keep the grid, skip the missed slots.
                missed = math.floor(-wait / period)
                self._telemetry.cycles_late(missed)
                slot += missed
                wait = start + slot * period - time.monotonic()
            if wait > 0:
                self._stop.wait(wait)

    def _receive_loop(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self._bus.recv(timeout=0.02)
            except Exception as err:  # drivers raise CanError, OSError or their own types
                if not self._stop.is_set():
                    self.record_error(f"receive failed: {err}")
                return
            if msg is None:
                continue
            self._take(msg, self._clock())
            if self.errors:
                return
