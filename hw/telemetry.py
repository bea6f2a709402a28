"""Health of the bench client's CAN traffic: frame rates, periods, counters, faults seen.

``BenchTelemetry`` is fed by the client's sender and receiver threads and by ``exchange``, and
``health()`` builds the ``bench`` section of ``run.json`` from it. It holds no bus and no
clock: callers pass the times they measured. Each record call takes the telemetry's own lock
briefly; ``health()`` copies under it and computes outside it, because the sender records
every 10 ms cycle and a slow report once starved it into the bench's watchdog.
"""

from __future__ import annotations

import math
import threading
from array import array
from collections.abc import Mapping, Sequence
from typing import Any

from hw.decoder import Decoded, FrameDecoder, reported_faults
from hw.protocol import (
    STATUS_ELEC,
    STATUS_MECH,
    BenchState,
    Fault,
    cycle_time_s,
    describe_faults,
    fault_names,
)

SUSPECT_BAD_FRAMES = 10
"""More status frames rejected (and frames on the command ID this host did not send) than this
in one run make it suspect. CAN's own CRC-15 and retransmission deliver a frame whole or not at
all, so on a healthy bench bus there are none: each one was sent so, by a faulty bench or by
another sender. Ten leave room for a bench restart (the counter resynchronises within three
frames) without excusing a flood, which gives hundreds a second. The threshold is per run, as
``link.protocol.guard.SUSPECT_BAD_MESSAGES`` is for the wire: a healthy run of any length has none.
One command frame with a valid checksum from another sender makes the run suspect at once:
someone else may have commanded the motors."""


def suspect_reasons(bench: Mapping[str, Any] | None) -> list[str]:
    """Why the bench's traffic makes a run suspect (empty: it does not), from its health."""
    if not isinstance(bench, Mapping):
        return []
    rejected = _count(bench.get("rejected_frames"))
    bad_frames = bench.get("bad_frames")
    bad_frames = bad_frames if isinstance(bad_frames, Mapping) else {}
    foreign = bad_frames.get("foreign_commands")
    foreign = foreign if isinstance(foreign, Mapping) else {}
    valid, others = _count(foreign.get("valid_checksum")), _count(foreign.get("bad"))
    reasons = []
    if valid:
        reasons.append(
            f"MiniHiL bench: {valid} command frame(s) with a valid checksum from another sender "
            "on the bench's bus"
        )
    bad = rejected + valid + others
    if bad > SUSPECT_BAD_FRAMES:
        by_reason = bad_frames.get("rejected_by_reason")
        detail = ", ".join(
            f"{n} {why}" for why, n in (by_reason.items() if isinstance(by_reason, Mapping) else ())
        )
        reasons.append(
            f"MiniHiL bench: {bad} bad CAN frames (more than {SUSPECT_BAD_FRAMES}): "
            f"{rejected} status frames rejected"
            + (f" ({detail})" if detail else "")
            + f", {valid + others} foreign command frames"
        )
    return reasons


def _count(value: object) -> int:
    return value if isinstance(value, int) and not isinstance(value, bool) and value > 0 else 0


def percentiles(values: Sequence[float]) -> tuple[float | None, float | None]:
    """(p50, p99) with linear interpolation, as numpy's default; (None, None) when empty.

    Plain Python on purpose: numpy's first ``percentile`` call takes about 0.1 s of lazy
    set-up with the GIL held, long enough to starve the sender thread into the watchdog.
    """
    if len(values) == 0:
        return None, None
    data = sorted(values)

    def pick(q: float) -> float:
        pos = q * (len(data) - 1)
        lo = math.floor(pos)
        hi = min(lo + 1, len(data) - 1)
        return data[lo] + (data[hi] - data[lo]) * (pos - lo)

    return pick(0.50), pick(0.99)


def event_rate_hz(count: int, first_s: float | None, last_s: float | None) -> float:
    """Events per second between the first and the last of ``count`` events [Hz]."""
    if count < 2 or first_s is None or last_s is None or last_s <= first_s:
        return 0.0
    return (count - 1) / (last_s - first_s)


class PeriodLog:
    """The times of successive events of one kind (a frame sent or received)."""

    def __init__(self) -> None:
        self.count = 0
        self.first_s: float | None = None
        self.last_s: float | None = None
        self.periods: array[float] = array("d")
        """Interval between each event and the one before [s]."""

    def tick(self, now_s: float) -> None:
        """One event at ``now_s`` [s]."""
        if self.last_s is None:
            self.first_s = now_s
        else:
            self.periods.append(now_s - self.last_s)
        self.last_s = now_s
        self.count += 1

    def copy(self) -> PeriodLog:
        out = PeriodLog()
        out.count, out.first_s, out.last_s = self.count, self.first_s, self.last_s
        out.periods = array("d", self.periods)
        return out

    def summary(self, nominal_period_s: float) -> dict[str, Any]:
        """Nominal and measured rate and the period's p50 and p99, for ``run.json``."""
        p50, p99 = percentiles(self.periods)
        return {
            "nominal_hz": 1.0 / nominal_period_s,
            "rate_hz": event_rate_hz(self.count, self.first_s, self.last_s),
            "period_p50_s": p50,
            "period_p99_s": p99,
        }


class BenchTelemetry:
    """Counters and timing of one client's traffic with the bench, and the faults it saw.

    ``decoder`` is the client's status-frame decoder, which counts accepted, missed and
    rejected frames itself; the report includes its counts.
    """

    def __init__(self, decoder: FrameDecoder, command_cycle_s: float) -> None:
        self._lock = threading.Lock()
        self._decoder = decoder
        self._command_cycle_s = command_cycle_s
        self.started_s: float | None = None
        self._commands = PeriodLog()
        self._sent = 0
        self._late_cycles = 0
        self._limited = 0
        self._status = {name: PeriodLog() for name in decoder.stats}
        self._error_frames = 0
        self._foreign = {"valid_checksum": 0, "bad": 0}
        self._faults_seen = Fault.NONE
        self._fault_events: list[tuple[float, Fault]] = []
        self._safe_stops: dict[str, int] = {}

    def start(self, now_s: float) -> None:
        """The client started at ``now_s``: the origin of ``elapsed_s`` and fault times."""
        self.started_s = now_s

    # -- records ------------------------------------------------------------------------

    def command_sent(self) -> None:
        """A command frame went out (the sender's cycle or a safe command on close)."""
        with self._lock:
            self._sent += 1

    def command_cycle(self, now_s: float) -> None:
        """The sender's cycle sent its frame at ``now_s`` (for its rate and period)."""
        with self._lock:
            self._commands.tick(now_s)

    def command_gap_s(self, now_s: float, last: int = 100) -> float | None:
        """The longest time between two of the sender's command frames over its last ``last``
        cycles (a second), counting the time since the newest; None before its first."""
        with self._lock:
            log = self._commands
            if log.last_s is None:
                return None
            return max(max(log.periods[-last:], default=0.0), now_s - log.last_s)

    def cycles_late(self, missed: int) -> None:
        """The sender woke too late and skipped ``missed`` cycles."""
        with self._lock:
            self._late_cycles += missed

    def setpoint_limited(self) -> None:
        """A setpoint was clipped to the Table 7 envelope."""
        with self._lock:
            self._limited += 1

    def safe_stop(self, why: str) -> None:
        """Zero torque was commanded for ``why`` (``close``, ``estop``, ``stale_command``...)."""
        with self._lock:
            self._safe_stops[why] = self._safe_stops.get(why, 0) + 1

    def error_frame(self) -> None:
        """The bus delivered a CAN error frame."""
        with self._lock:
            self._error_frames += 1

    def foreign_command(self, valid_checksum: bool) -> None:
        """A frame on the command ID that this host did not send."""
        with self._lock:
            self._foreign["valid_checksum" if valid_checksum else "bad"] += 1

    def status_received(self, frame: str, now_s: float) -> None:
        """An accepted status frame ``frame`` arrived at ``now_s``."""
        with self._lock:
            self._status[frame].tick(now_s)

    def faults_reported(self, bits: Fault, now_s: float) -> None:
        """The bench reported fault ``bits`` at ``now_s``; new ones become events."""
        with self._lock:
            if bits & ~self._faults_seen:
                since_start = now_s - (self.started_s if self.started_s is not None else now_s)
                self._fault_events.append((since_start, bits))
            self._faults_seen |= bits

    def forget_faults(self) -> None:
        """The bench was reset: faults before it are history, not this run's."""
        with self._lock:
            self._faults_seen = Fault.NONE
            self._fault_events.clear()

    # -- report -------------------------------------------------------------------------

    def health(
        self,
        *,
        now_s: float,
        bus: dict[str, Any],
        latest: Mapping[str, Decoded],
        errors: list[str],
        scaling: dict[str, Any],
    ) -> dict[str, Any]:
        """The ``bench`` section of ``run.json``; ``latest`` are the newest status frames."""
        with self._lock:
            elapsed = now_s - self.started_s if self.started_s is not None else 0.0
            commands = self._commands.copy()
            status_logs = {name: log.copy() for name, log in self._status.items()}
            counters = (self._sent, self._late_cycles, self._limited, self._error_frames)
            faults_seen = self._faults_seen
            fault_events = list(self._fault_events)
            safe_stops = dict(self._safe_stops)
            foreign = dict(self._foreign)
        # The receiver thread updates the decoder's counts without a lock; a copy is at worst
        # one frame behind.
        frame_stats = {name: self._decoder.stats[name].as_dict() for name in status_logs}
        rejected = self._decoder.rejected_total()
        sent, late, limited, error_frames = counters
        mech, elec = latest.get(STATUS_MECH), latest.get(STATUS_ELEC)
        status = {
            name: {**frame_stats[name], **log.summary(cycle_time_s(name))}
            for name, log in status_logs.items()
        }
        return {
            "bus": bus,
            "elapsed_s": elapsed,
            "command": {
                "sent": sent,
                **commands.summary(self._command_cycle_s),
                "late_cycles": late,
                "limited": limited,
            },
            "status": status,
            "missed_frames": sum(s["missed"] for s in status.values()),
            "rejected_frames": rejected,
            "error_frames": error_frames,
            "bench_state": (
                BenchState(int(mech.signals["BenchState"])).name.lower() if mech else None
            ),
            "faults_now": fault_names(reported_faults(elec) if elec else Fault.NONE),
            "faults_seen": fault_names(faults_seen),
            "fault_text": describe_faults(faults_seen),
            "fault_events": [
                {"time_s": round(at_s, 3), "faults": fault_names(bits)}
                for at_s, bits in fault_events
            ],
            "safe_stops": safe_stops,
            "errors": errors,
            "scaling": scaling,
            "bad_frames": self._bad_frames(foreign),
        }

    def _bad_frames(self, foreign: dict[str, int]) -> dict[str, Any]:
        """What the receiver refused, by reason, and what it ignored, by kind."""
        implausible: dict[str, int] = {}
        for stats in list(self._decoder.stats.values()):
            for signal, n in list(stats.implausible.items()):
                implausible[signal] = implausible.get(signal, 0) + n
        return {
            "rejected_by_reason": self._decoder.rejected_by_reason(),
            "implausible": implausible,
            "foreign_commands": foreign,
            "ignored": dict(self._decoder.ignored),
            "suspect_above": SUSPECT_BAD_FRAMES,
        }
