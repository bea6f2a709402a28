"""An FMU as the drivetrain (``sim.coupling.Drivetrain``), as Module II (``TorqueDemand`` in,
``VehicleFeedback`` out) or as Module I (``VehicleFeedback`` in, ``TorqueDemand`` out).

The two modules have the shape of a node's stepper (``link.coupling.stepping.Stepper``):
``columns``, ``initial_output``, ``step``, ``step_block``, ``signals``, ``health``, ``close``.
Their signals row is the module's own columns (``sim.modules.ModuleI/II.SIGNALS``) followed by
the mapping's ``[record]`` columns. A column is what the mapping's ``[signals]`` binds, else
the coupling output of the same meaning, else NaN: never invented (``missing_columns``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fmu.model import Binding
from fmu.slave import FmuSlave
from sim.coupling import (
    DrivetrainCommand,
    DrivetrainState,
    TorqueDemand,
    VehicleFeedback,
)

ALIASES = {
    "I": {"torque_demand_nm": "wheel_torque_nm", "brake_force_n": "brake_force_n"},
    "II": {"vehicle_speed_mps": "vehicle_speed_mps", "motor_power_w": "motor_power_w"},
}
"""Module column -> the coupling output that is the same quantity (when [signals] is silent)."""


def module_columns(role: str) -> tuple[str, ...]:
    from sim.modules import ModuleI, ModuleII

    return ModuleI.SIGNALS if role == "I" else ModuleII.SIGNALS


def missing_columns(binding: Binding) -> list[str]:
    """The module's columns this FMU's mapping cannot provide (NaN in signals.parquet)."""
    bound = {c for c, _ in binding.signals} | set(ALIASES[binding.role])
    return [c for c in module_columns(binding.role) if c not in bound]


class FmuDrivetrain:
    """The in-wheel motors as an FMU (implements ``sim.coupling.Drivetrain``)."""

    def __init__(
        self, binding: Binding, *, budget_s: float | None = None, hang_s: float | None = None
    ) -> None:
        self.slave = FmuSlave(binding, "drivetrain", budget_s=budget_s, hang_s=hang_s)
        self._inputs = [name for name, _ in binding.inputs]

    def exchange(self, command: DrivetrainCommand) -> DrivetrainState:
        values = self.slave.step([getattr(command, name) for name in self._inputs])
        return DrivetrainState(
            wheel_torque_nm=values[0], electrical_power_w=values[1], motor_speed_rpm=values[2]
        )

    def close(self) -> None:
        self.slave.close()


class FmuModule:
    """Module I or Module II as an FMU (a node's stepper)."""

    def __init__(
        self, binding: Binding, *, budget_s: float | None = None, hang_s: float | None = None
    ) -> None:
        self.binding = binding
        self.role = binding.role
        self.slave = FmuSlave(binding, f"module{binding.role}", budget_s=budget_s, hang_s=hang_s)
        own = module_columns(self.role)
        record = tuple(c for c, _ in binding.record)
        self.columns: tuple[str, ...] = (*own, *record)
        self.missing = missing_columns(binding)
        # Where each column's value is in the slave's read-out (outputs, signals, record).
        n_out, n_sig = len(binding.outputs), len(binding.signals)
        outputs = [name for name, _ in binding.outputs]
        signals = {c: n_out + i for i, (c, _) in enumerate(binding.signals)}
        index: list[int] = []
        for column in own:
            if column in signals:
                index.append(signals[column])
            elif column in ALIASES[self.role]:
                index.append(outputs.index(ALIASES[self.role][column]))
            else:
                index.append(-1)
        index += [n_out + n_sig + i for i in range(len(record))]
        self._index = index
        self._inputs = [name for name, _ in binding.inputs]
        self._row = [math.nan] * len(self.columns)
        self._closed = False

    def _take(self, values: list[float]) -> tuple[float, float]:
        self._row = [values[i] if i >= 0 else math.nan for i in self._index]
        return values[0], values[1]

    def initial_output(self) -> VehicleFeedback | None:
        """Module II's feedback at t = 0 (its outputs after initialisation)."""
        if self.role != "II":
            return None
        values = self.slave.read()
        return VehicleFeedback(vehicle_speed_mps=values[0], motor_power_w=values[1])

    def step(self, incoming: Any) -> TorqueDemand | VehicleFeedback:
        a, b = self._take(self.slave.step([getattr(incoming, name) for name in self._inputs]))
        if self.role == "I":
            return TorqueDemand(wheel_torque_nm=a, brake_force_n=b)
        return VehicleFeedback(vehicle_speed_mps=a, motor_power_w=b)

    def step_values(self, a: float, b: float) -> tuple[float, float]:
        """One step with the incoming coupling values (``to_values`` order)."""
        # The inputs are bound in COUPLING order, which is the coupling signal's field order.
        return self._take(self.slave.step([a, b]))

    def step_block(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = len(a)
        out_a, out_b = np.empty(n), np.empty(n)
        rows = np.empty((n, len(self.columns)))
        for j in range(n):
            out_a[j], out_b[j] = self.step_values(float(a[j]), float(b[j]))
            rows[j] = self._row
        return out_a, out_b, rows

    def sample(self) -> list[float]:
        return self._row

    def signals(self) -> dict[str, float]:
        return dict(zip(self.columns, self._row, strict=True))

    def health(self) -> dict[str, Any] | None:
        return None

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.slave.close()
