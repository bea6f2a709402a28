"""What Module II's node holds for a bench run (``BenchSession``): the drivetrain, its
signals, its health, and the software bench it started (``hw.launch``'s launchers).
"""

from __future__ import annotations

import contextlib
from dataclasses import replace
from pathlib import Path
from typing import Any

from hw.bus import BusSpec
from hw.client import DEFAULT_CLIENT, BenchDrivetrain, ClientConfig
from hw.emulator import DEFAULT_WATCHDOG_S
from hw.launch import (
    LOCKSTEP_NEEDS_SOFTWARE_BENCH,
    EmbeddedBench,
    LockstepBench,
    bench_drivetrain,
    embedded_bench,
    lockstep_bench,
)
from hw.scaling import VehicleMotorRating, derive_scaling
from sim.errors import BenchError


class BenchSession:
    """What Module II's node holds for a bench run: the drivetrain, its signals, its health.

    ``BenchSession.open(preset)`` derives the scaling from the preset's motor and vehicle,
    starts the embedded software bench when ``spec`` is None, connects and resets the bench;
    ``close()`` commands zero torque, disconnects and stops what it started. For a node loop
    that has no ``with`` around it. ``lockstep=True`` (virtual time) is the software bench in
    lock step on a thread (``lockstep_bench``); a CAN adapter is refused then: a real bench
    runs on the wall clock only.
    """

    def __init__(
        self,
        stack: contextlib.ExitStack,
        drivetrain: BenchDrivetrain,
        bench: EmbeddedBench | None = None,
        *,
        lockstep: LockstepBench | None = None,
    ) -> None:
        self._stack = stack
        self.drivetrain = drivetrain
        self.bench = bench
        """The embedded software bench this BenchSession started (its pids), or None."""
        self.lockstep = lockstep
        """The software bench in lock step this BenchSession started, or None."""
        # Started here, not "on a loopback server": a site may run its own software bench on
        # 127.0.0.1 and point the node at it; that one is not ours to stop.
        self.embedded = bench is not None or lockstep is not None

    @classmethod
    def open(
        cls,
        preset: Any,
        spec: BusSpec | None = None,
        *,
        config: ClientConfig = DEFAULT_CLIENT,
        can_log: Path | None = None,
        seed: int = 0,
        timeout_ms: float = DEFAULT_WATCHDOG_S * 1000.0,
        emulator_log: Path | None = None,
        lockstep: bool = False,
    ) -> BenchSession:
        scaling = derive_scaling(VehicleMotorRating.from_preset(preset))
        if lockstep:
            if spec is not None:
                raise BenchError(LOCKSTEP_NEEDS_SOFTWARE_BENCH.format(where=spec.describe()))
            stack = contextlib.ExitStack()
            try:
                virtual = stack.enter_context(lockstep_bench(seed=seed, timeout_ms=timeout_ms))
                drivetrain = stack.enter_context(
                    bench_drivetrain(
                        scaling,
                        virtual.spec,
                        config=replace(config, lockstep=True),
                        can_log=can_log,
                        pump=virtual.pump.pump,
                        bus=virtual.client_bus(),
                    )
                )
            except BaseException:
                stack.close()
                raise
            return cls(stack, drivetrain, lockstep=virtual)
        stack = contextlib.ExitStack()
        bench = None
        try:
            if spec is None:
                bench = stack.enter_context(
                    embedded_bench(timeout_ms=timeout_ms, seed=seed, emulator_log=emulator_log)
                )
                spec = bench.spec
            drivetrain = stack.enter_context(
                bench_drivetrain(
                    scaling, spec, config=config, can_log=can_log, seed=seed, timeout_ms=timeout_ms
                )
            )
        except BaseException:
            stack.close()
            raise
        return cls(stack, drivetrain, bench)

    def signals(self) -> dict[str, float]:
        """Bench signals of the newest measurement, for ``signals.parquet``."""
        return self.drivetrain.latest_signals()

    def health(self) -> dict[str, Any]:
        """Bench health for ``run.json`` (frame rates, missed frames, faults, scaling)."""
        out = {**self.drivetrain.health(), "embedded": self.embedded}
        if self.lockstep is not None:
            emulator = self.lockstep.pump.emulator
            out["emulator"] = {
                "ignored": dict(emulator.decoder.ignored),
                "rejected": emulator.decoder.rejected_total(),
                "stale_commands": emulator.stale_commands,
            }
        if self.bench is not None:
            out["embedded_pids"] = {
                "can_remote_server": self.bench.server_pid,
                "emulator": self.bench.emulator_pid,
            }
        return out

    def close(self) -> None:
        """Zero torque, disconnect, and stop the embedded bench if this BenchSession started it."""
        self._stack.close()
