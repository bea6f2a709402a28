"""The module behind a node: Module I, or Module II on any ``Drivetrain`` (model or bench).

A stepper takes the peer's newest coupling signal (typed: ``VehicleFeedback`` into Module I,
``TorqueDemand`` into Module II) and returns its own for the peer. The two floats of each type
are what a wire ``CouplingRecord`` carries (``to_values`` / ``from_values``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from link.wire import Role
from sim.coupling import Drivetrain, TorqueDemand, VehicleFeedback
from sim.errors import BenchError, RunAbortedError

if TYPE_CHECKING:
    from link.bench import BenchOptions
    from link.plan import RunPlan

Coupling = TorqueDemand | VehicleFeedback

# Until the peer's first packet arrives a module holds the peer's initial state: the vehicle
# at rest (Module I) and no torque demanded (Module II).
INITIAL_INCOMING: dict[Role, Coupling] = {
    Role.I: VehicleFeedback(vehicle_speed_mps=0.0, motor_power_w=0.0),
    Role.II: TorqueDemand(wheel_torque_nm=0.0, brake_force_n=0.0),
}


def to_values(signal: Coupling) -> tuple[float, float]:
    if isinstance(signal, TorqueDemand):
        return signal.wheel_torque_nm, signal.brake_force_n
    return signal.vehicle_speed_mps, signal.motor_power_w


def from_values(receiver: Role, a: float, b: float) -> Coupling:
    """The coupling signal a record carries to ``receiver``."""
    if receiver == Role.I:
        return VehicleFeedback(vehicle_speed_mps=a, motor_power_w=b)
    return TorqueDemand(wheel_torque_nm=a, brake_force_n=b)


class Stepper(Protocol):
    columns: tuple[str, ...]
    """The names of ``signals()``, in order (the node's signals table after ``time_s``)."""

    def initial_output(self) -> Coupling | None:
        """What the module sends before its first step (Module II's feedback at t = 0)."""
        ...

    def step(self, incoming: Any) -> Coupling: ...

    def signals(self) -> dict[str, float]: ...

    def step_block(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``len(a)`` steps with incoming values (a[j], b[j]) (``to_values`` order): the
        outgoing values and one signals row per step (``columns`` order) — the same as
        ``len(a)`` calls of ``step`` and ``signals``, to the last bit."""
        ...

    def health(self) -> dict[str, Any] | None:
        """Hardware health for run.json (the bench's), or None."""
        ...

    def close(self) -> None:
        """Make the hardware safe (zero torque) and release it; idempotent."""
        ...


class ModuleIStepper:
    """Driver, ECU, EMS, fuel cell and battery (``sim.modules.ModuleI``)."""

    def __init__(self, plan: RunPlan) -> None:
        from sim.modules import ModuleI

        self.module = ModuleI(plan.preset, plan.cycle, plan.duration_s)
        self.columns: tuple[str, ...] = ModuleI.SIGNALS

    def initial_output(self) -> Coupling | None:
        return None

    def step(self, incoming: VehicleFeedback) -> TorqueDemand:
        return self.module.advance(incoming)

    def step_block(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.module.advance_many(a, b)

    def signals(self) -> dict[str, float]:
        return self.module.signals()

    def health(self) -> dict[str, Any] | None:
        return None

    def close(self) -> None:
        pass


class ModuleIIStepper:
    """The drivetrain (any ``Drivetrain``) and the vehicle (``sim.modules.ModuleII``).

    ``extra_signals`` adds to every signals row (the bench's measurements); ``on_close`` runs
    after the drivetrain is closed (the bench session's own shutdown); ``health`` reports the
    hardware's health. A ``BenchError`` in a step becomes ``RunAbortedError`` in plain words.
    """

    def __init__(
        self,
        plan: RunPlan,
        drivetrain: Drivetrain,
        *,
        extra_signals: Callable[[], dict[str, float]] | None = None,
        health: Callable[[], dict[str, Any]] | None = None,
        on_close: Callable[[], None] | None = None,
    ) -> None:
        from sim.modules import ModuleII

        self.module = ModuleII(plan.preset, drivetrain=drivetrain)
        self.columns: tuple[str, ...] = ModuleII.SIGNALS
        self._extra_signals = extra_signals
        self._health = health
        self._final_health: dict[str, Any] | None = None
        self._on_close = on_close
        self._closed = False

    def initial_output(self) -> Coupling | None:
        return self.module.feedback()

    def step(self, incoming: TorqueDemand) -> VehicleFeedback:
        try:
            return self.module.advance(incoming)
        except BenchError as err:
            raise RunAbortedError(plain_bench_error(err)) from err

    def step_block(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self._extra_signals is not None:
            # Blocks are for virtual time; a plan with the bench is real time only.
            raise NotImplementedError("the bench steps in real time, one exchange at a time")
        try:
            return self.module.advance_many(a, b)
        except BenchError as err:
            raise RunAbortedError(plain_bench_error(err)) from err

    def signals(self) -> dict[str, float]:
        row = self.module.signals()
        return {**row, **self._extra_signals()} if self._extra_signals else row

    def health(self) -> dict[str, Any] | None:
        if self._final_health is not None:
            return self._final_health
        return self._health() if self._health is not None else None

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self.module.drivetrain.close()
            if self._on_close is not None:
                self._on_close()
        finally:
            # After the close: the health then also counts the safe stop of the close.
            if self._health is not None:
                self._final_health = self._health()


def step_each(
    stepper: Stepper, receiver: Role, a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``step_block`` for a stepper without a compiled one: step by step."""
    out_a, out_b = np.empty(len(a)), np.empty(len(a))
    rows = np.empty((len(a), len(stepper.columns)))
    for j in range(len(a)):
        out_a[j], out_b[j] = to_values(
            stepper.step(from_values(receiver, float(a[j]), float(b[j])))
        )
        row = stepper.signals()
        rows[j] = [row[name] for name in stepper.columns]
    return out_a, out_b, rows


def plain_bench_error(err: BenchError) -> str:
    """A bench fault or CAN error as the operator should read it."""
    return f"MiniHiL bench fault, torque commands stopped (zero torque): {err}"


def build_stepper(
    role: Role,
    plan: RunPlan,
    *,
    bench: BenchOptions | None = None,
    warmup: bool = False,
    log: Callable[[str], None] = lambda text: None,
) -> Stepper:
    """The module of ``role``; ``warmup``: a throwaway one (never the bench, only the models)."""
    if plan.model == "toy":
        from link.toy import ToyI, ToyII

        return ToyI() if role == Role.I else ToyII()
    if role == Role.I:
        return ModuleIStepper(plan)
    if plan.drivetrain == "bench" and not warmup:
        from link.bench import BenchOptions, open_bench

        session = open_bench(plan, BenchOptions.for_plan(plan, bench), log)
        return ModuleIIStepper(
            plan,
            session.drivetrain,
            extra_signals=session.signals,
            health=session.health,
            on_close=session.close,
        )
    from sim.modules import ModelDrivetrain

    return ModuleIIStepper(plan, ModelDrivetrain(plan.preset))
