"""Module II with the MiniHiL bench as its drivetrain (configurations B1–B3), inside a node.

The node's stepper for ``drivetrain = "bench"``: it opens a ``hw.launch.BenchSession`` (the
embedded software bench when no CAN adapter is given, else the adapter), runs ``ModuleII``
on the session's ``BenchDrivetrain`` and adds the bench's measurements (shaft speed, torques,
currents, winding temperatures) to each signals row.

Safety: ``close()`` commands zero torque with enable off, disconnects and stops the embedded
bench; the node calls it at the end of the loop, on every abort and on any error. Between
exchanges the client's own sender thread keeps commanding, and falls back to zero torque by
itself when ``exchange`` stops coming (a stuck loop), and the bench's watchdog covers a dead
node. A bench fault or CAN error in ``exchange`` becomes ``RunAbortedError`` with the fault in
plain words, so the run is aborted with that reason and its data kept.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sim.errors import BenchError, RunAbortedError


@dataclass(frozen=True)
class BenchOptions:
    """Where Module II's bench is: a CAN adapter, or none for the embedded software bench."""

    can_interface: str | None = None
    can_channel: str | None = None
    can_bitrate: int | None = None
    can_log: Path | None = None
    """``.blf``/``.asc`` file for the client's CAN traffic, or None."""

    def describe(self) -> str:
        if self.can_interface is None:
            return "the embedded software bench"
        return f"{self.can_interface} channel {self.can_channel}"


def plain_bench_error(err: BenchError) -> str:
    """A bench fault or CAN error as the operator should read it."""
    return f"MiniHiL bench fault, torque commands stopped (zero torque): {err}"


class BenchII:
    """Module II on the bench: the node's ``Stepper`` with ``health()`` and ``close()``."""

    def __init__(
        self,
        preset_name: str,
        options: BenchOptions,
        *,
        log: Callable[[str], None] = lambda text: None,
    ) -> None:
        from hw.bus import spec_from_options
        from hw.client import ClientConfig
        from hw.launch import BenchSession
        from sim.coupling import TorqueDemand
        from sim.modules import ModuleII
        from sim.presets import load_preset

        self._dem = TorqueDemand
        preset = load_preset(preset_name)
        spec = spec_from_options(
            options.can_interface,
            options.can_channel,
            options.can_bitrate,
            where="Module II bench",
        )
        log(f"opening the bench: {options.describe()}")
        # The node's real-time clock paces the loop: exchange must not wait for a fresh frame.
        self.session = BenchSession.open(
            preset,
            spec,
            config=ClientConfig(wait_for_fresh_status=False),
            can_log=options.can_log,
        )
        self._closed = False
        bench = self.session.bench
        if bench is not None:
            log(
                f"embedded software bench on {bench.server_url}: "
                f"can_remote server pid {bench.server_pid}, emulator pid {bench.emulator_pid}"
            )
        log(f"bench connected on {self.session.drivetrain.spec.describe()}")
        self.m = ModuleII(preset, drivetrain=self.session.drivetrain)
        self._health: dict[str, Any] | None = None

    def initial_output(self) -> tuple[float, float] | None:
        fb = self.m.feedback()
        return fb.vehicle_speed_mps, fb.motor_power_w

    def step(self, incoming: tuple[float, float]) -> tuple[float, float]:
        try:
            fb = self.m.advance(self._dem(*incoming))
        except BenchError as err:
            raise RunAbortedError(plain_bench_error(err)) from err
        return fb.vehicle_speed_mps, fb.motor_power_w

    def signals(self) -> dict[str, float]:
        return {**self.m.signals(), **self.session.signals()}

    def health(self) -> dict[str, Any]:
        """Bench health for ``run.json`` (the final one once closed)."""
        return self._health if self._health is not None else self.session.health()

    def close(self) -> None:
        """Zero torque, disconnect, stop the embedded bench; keeps the final health."""
        if self._closed:
            return
        self._closed = True
        try:
            self.session.close()
        finally:
            # After the close: the health then also counts the safe stop of the close.
            self._health = self.session.health()
