"""What a node's module looks like to the node: the ``Stepper`` protocol, and the coupling
signals (typed: ``VehicleFeedback`` into Module I, ``TorqueDemand`` into Module II) as the two
floats a wire ``CouplingRecord`` carries (``to_values`` / ``from_values``)."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from link.protocol.wire import Role
from sim.coupling import TorqueDemand, VehicleFeedback

Coupling = TorqueDemand | VehicleFeedback

# Until the peer's first packet arrives a module holds the peer's initial state: the vehicle
# at rest (Module I) and no torque demanded (Module II).
INITIAL_INCOMING: dict[Role, Coupling] = {
    Role.I: VehicleFeedback(vehicle_speed_mps=0.0, motor_power_w=0.0),
    Role.II: TorqueDemand(wheel_torque_nm=0.0, brake_force_n=0.0),
}


AGE_COLUMN = {Role.I: "feedback_age_s", Role.II: "demand_age_s"}
COUPLING_COLUMNS = {
    Role.I: ("feedback_speed_received_mps", "feedback_speed_used_mps"),
    Role.II: ("demand_torque_received_nm", "demand_torque_used_nm"),
}
"""The peer's main coupling value as received (the newest record) and as the module used it
(after ``--compensation``; the same without): the speed at Module I, the wheel torque at II."""
"""The signals column with the age [s] of the peer's record each exchange used (NaN: none yet).
Accelerated: (k − s)·10 ms for record s at exchange k. Real time, where Module II ticks half an
exchange after Module I: (k − s + ½)·10 ms, from the ticks, not clocks (valid between sites)."""


FLOORS: dict[Role, tuple[float | None, float | None]] = {
    Role.I: (0.0, None),  # speed ≥ 0; motor power of either sign
    Role.II: (None, 0.0),  # wheel torque of either sign; brake force ≥ 0
}
"""Where a predicted coupling value is clipped: what the signal physically cannot go below."""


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
