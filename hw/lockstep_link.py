"""The bench client's CAN side in lock step with the software bench (``LockstepLink``).

Virtual time: no threads and no clock. ``exchange`` sends one command frame and reads the
bench's answer — the status frames of the exchange that command started — up to its
mechanical frame (``hw.emulator.BenchEmulator.exchange_step``). What it shares with the
real-time link is ``hw.can_side``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import can

from hw.bus import BusSpec, TrafficLog
from hw.can_side import SAFE_SENDS_ON_STOP, CanSide, Setpoint
from hw.decoder import FrameDecoder
from hw.telemetry import BenchTelemetry
from sim.errors import BenchError

LOCKSTEP_ANSWER_TIMEOUT_S = 5.0
"""Lock step with a bench in another process: how long one answer may take [s]. Nothing moves
while it is awaited (virtual time), so only a bench that is gone should end the wait."""


class LockstepLink(CanSide):
    """Lock step with the software bench: one command frame out, its status frames back.

    Time is the bench's: ``virtual_s`` counts the command frames sent (10 ms each), and
    received frames are stamped with it. Only the deadlines of ``exchange`` are wall time (a
    bench that does not answer is lost).
    """

    def __init__(
        self,
        bus: can.BusABC,
        spec: BusSpec,
        telemetry: BenchTelemetry,
        decoder: FrameDecoder,
        *,
        log: TrafficLog | None = None,
        owns_bus: bool = False,
        clock: Callable[[], float] = time.monotonic,
        pump: Callable[[], None] | None = None,
    ) -> None:
        super().__init__(bus, spec, telemetry, decoder, log=log, owns_bus=owns_bus, clock=clock)
        self.commands = 0
        self._pump = pump
        """A bench in this process that answers when pumped (``hw.service.LockstepPump``)."""

    @property
    def virtual_s(self) -> float:
        """The bench's time [s]: one command cycle per command frame sent."""
        return self.commands * self.cycle_s

    def start(self) -> None:
        pass

    def exchange(self, deadline_s: float) -> bool:
        """Send the current setpoint (an e-stop once latched) and read the answer up to its
        mechanical frame; False if it did not come by ``deadline_s`` (wall clock), True also
        after an error (then ``errors`` says which)."""
        setpoint = Setpoint(estop=True) if self.estop_latched else self.setpoint
        try:
            self.send(setpoint)
        except BenchError as err:
            self.record_error(str(err))
            return True
        self.commands += 1
        self._telemetry.command_cycle(self.virtual_s)
        if self._pump is not None:
            try:
                self._pump()
            except Exception as err:  # the bench's side of the bus failed
                self.record_error(f"software bench: {err}")
                return True
        seq = self.mech_seq
        while self.mech_seq == seq and not self.errors:
            # Read before judging the deadline: a busy machine's stall is not a lost bench.
            # Pumped, the answer is queued already or never comes (the command was rejected).
            left = deadline_s - self._clock()
            wait = 0.0 if self._pump is not None else max(0.0, left)
            try:
                msg = self._bus.recv(timeout=wait)
            except Exception as err:  # drivers raise CanError, OSError or their own types
                self.record_error(f"receive failed: {err}")
                return True
            if msg is not None:
                self._take(msg, self.virtual_s)
            elif self._pump is not None or left <= 0:
                return False
        return True

    def stop(self) -> None:
        """Send the safe command (each one answered, or not: the bench may be gone), close
        the log and release the bus."""
        with self.fresh:
            self.setpoint = Setpoint(time_s=math.inf)  # (an e-stop stays latched: also safe)
        for _ in range(SAFE_SENDS_ON_STOP):
            if self.errors or not self.exchange(self._clock() + 0.2):
                break
        self._close_bus()
