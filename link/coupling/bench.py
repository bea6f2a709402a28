"""Module II's MiniHiL bench (configurations B1–B3): where it is, and opening it for a node.

``open_bench`` opens a ``hw.session.BenchSession`` (the embedded software bench when no CAN
bus is given, else the adapter); ``link.coupling.steppers.ModuleIIStepper`` runs ``ModuleII`` on the
session's ``BenchDrivetrain`` and adds the bench's measurements to each signals row.

Time: a real-time plan has the bench on the wall clock (the client's sender every 10 ms). An
accelerated plan has the software bench in lock step (virtual time): one command frame per
exchange, answered with the status frames of that exchange, deterministic for the plan's
seed. A CAN adapter (the node's own ``--can-*``: a plan never carries one) is refused in an
accelerated plan with one line (``accelerated_bench_error``): a real bench cannot be sped up.

Safety: closing the stepper commands zero torque with enable off, disconnects and stops the
embedded bench; the node closes it at the end of the loop, on every abort and on any error.
Between exchanges the client's own sender thread keeps commanding, and falls back to zero
torque by itself when exchanges stop coming (a stuck loop), and the bench's watchdog covers a
dead node. A bench fault or CAN error in a step aborts the run with the fault in plain words.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hw.bus import BusSpec
    from hw.session import BenchSession
    from link.plan.runplan import RunPlan


@dataclass(frozen=True)
class BenchOptions:
    """Where Module II's bench is: a CAN bus, or None for the embedded software bench."""

    bus: BusSpec | None = None
    can_log: Path | None = None
    """``.blf``/``.asc`` file for the client's CAN traffic, or None."""

    def describe(self) -> str:
        if self.bus is None:
            return "the embedded software bench"
        return f"{self.bus.interface} channel {self.bus.channel}"

    @classmethod
    def for_plan(cls, plan: RunPlan, local: BenchOptions | None) -> BenchOptions:
        """The node's own CAN options (``xilbench node II --can-...``; the controller gives
        its local node the run's): a plan from the wire carries no bus (refused) and no log
        path (dropped), so ``plan.can_log`` is only set where the plan was made here."""
        plan_log = Path(plan.can_log) if plan.can_log else None
        if local is None:
            return cls(None, plan_log)
        return cls(local.bus, local.can_log or plan_log)


def open_bench(plan: RunPlan, options: BenchOptions, log: Callable[[str], None]) -> BenchSession:
    from hw.client import ClientConfig
    from hw.session import BenchSession
    from sim.errors import ConfigError

    lockstep = plan.mode == "accelerated"
    if lockstep and options.bus is not None:
        from link.plan.runplan import accelerated_bench_error

        raise ConfigError(accelerated_bench_error(options.bus))
    log(
        f"opening the bench: {options.describe()}"
        + (" in lock step (virtual time)" if lockstep else "")
    )
    # The node's real-time clock paces the loop: exchange must not wait for a fresh frame.
    session = BenchSession.open(
        plan.preset,
        options.bus,
        config=ClientConfig(wait_for_fresh_status=False),
        can_log=options.can_log,
        seed=plan.seed,
        lockstep=lockstep,
    )
    bench = session.bench
    if bench is not None:
        log(
            f"embedded software bench on {bench.server_path}: "
            f"bridge pid {bench.server_pid}, emulator pid {bench.emulator_pid}"
        )
    log(f"bench connected on {session.drivetrain.spec.describe()}")
    return session
