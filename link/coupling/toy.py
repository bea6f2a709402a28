"""A tiny deterministic stand-in for Module I / Module II (fast link tests, benchmarks of the
link alone). Module I is a P controller on a speed ramp; Module II a point mass."""

from __future__ import annotations

from typing import Any

import numpy as np

from link.coupling.stepping import step_each
from link.protocol.wire import Role
from sim.coupling import TorqueDemand, VehicleFeedback
from sim.units import EXCHANGE_DT as DT


class _Toy:
    """What both toy modules share: their signals row, stepping a block one by one, no
    hardware."""

    columns: tuple[str, ...]
    receiver: Role
    row: dict[str, float]

    def initial_output(self) -> VehicleFeedback | None:
        raise NotImplementedError

    def step(self, incoming: Any) -> Any:
        raise NotImplementedError

    def signals(self) -> dict[str, float]:
        return self.row

    def step_block(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return step_each(self, self.receiver, a, b)

    def health(self) -> dict[str, Any] | None:
        return None

    def close(self) -> None:
        pass


class ToyI(_Toy):
    """Driver: wheel torque [N·m] proportional to the speed error against a 1 m/s² ramp."""

    columns: tuple[str, ...] = ("vehicle_speed_ref_mps", "toy_torque_demand_nm", "toy_power_seen_w")
    receiver = Role.I

    def __init__(self) -> None:
        self.k = 0
        self.row: dict[str, float] = {}

    def initial_output(self) -> VehicleFeedback | None:
        return None

    def step(self, incoming: VehicleFeedback) -> TorqueDemand:
        speed, power = incoming.vehicle_speed_mps, incoming.motor_power_w
        t = self.k * DT
        ref = min(t, 10.0)
        torque = 800.0 * (ref - speed)
        self.k += 1
        self.row = {
            "vehicle_speed_ref_mps": ref,
            "toy_torque_demand_nm": torque,
            "toy_power_seen_w": power,
        }
        return TorqueDemand(wheel_torque_nm=torque, brake_force_n=0.0)


class ToyII(_Toy):
    """Vehicle: 1000 kg on a 0.3 m wheel, m·dv/dt = T/r − 20·v."""

    columns: tuple[str, ...] = ("vehicle_speed_mps", "motor_torque_nm", "motor_power_w")
    receiver = Role.II

    def __init__(self) -> None:
        self.v = 0.0
        self.row: dict[str, float] = {}

    def initial_output(self) -> VehicleFeedback | None:
        return VehicleFeedback(vehicle_speed_mps=0.0, motor_power_w=0.0)

    def step(self, incoming: TorqueDemand) -> VehicleFeedback:
        torque = incoming.wheel_torque_nm
        for _ in range(10):  # 1 ms model steps
            self.v = max(0.0, self.v + 0.001 * (torque / 0.3 - 20.0 * self.v) / 1000.0)
        power = torque * self.v / 0.3
        self.row = {
            "vehicle_speed_mps": self.v,
            "motor_torque_nm": torque / 4.0,
            "motor_power_w": power,
        }
        return VehicleFeedback(vehicle_speed_mps=self.v, motor_power_w=power)
