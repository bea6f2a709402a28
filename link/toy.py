"""A tiny deterministic stand-in for Module I / Module II (fast link tests, benchmarks of the
link alone). Module I is a P controller on a speed ramp; Module II a point mass."""

from __future__ import annotations

DT = 0.01


class ToyI:
    """Driver: wheel torque [N·m] proportional to the speed error against a 1 m/s² ramp."""

    def __init__(self) -> None:
        self.k = 0
        self.row: dict[str, float] = {}

    def initial_output(self) -> tuple[float, float] | None:
        return None

    def step(self, incoming: tuple[float, float]) -> tuple[float, float]:
        speed, power = incoming
        t = self.k * DT
        ref = min(t, 10.0)
        torque = 800.0 * (ref - speed)
        self.k += 1
        self.row = {
            "vehicle_speed_ref_mps": ref,
            "toy_torque_demand_nm": torque,
            "toy_power_seen_w": power,
        }
        return torque, 0.0

    def signals(self) -> dict[str, float]:
        return self.row


class ToyII:
    """Vehicle: 1000 kg on a 0.3 m wheel, m·dv/dt = T/r − 20·v."""

    def __init__(self) -> None:
        self.v = 0.0
        self.row: dict[str, float] = {}

    def initial_output(self) -> tuple[float, float] | None:
        return (0.0, 0.0)

    def step(self, incoming: tuple[float, float]) -> tuple[float, float]:
        torque, _brake = incoming
        for _ in range(10):  # 1 ms model steps
            self.v = max(0.0, self.v + 0.001 * (torque / 0.3 - 20.0 * self.v) / 1000.0)
        power = torque * self.v / 0.3
        self.row = {
            "vehicle_speed_mps": self.v,
            "motor_torque_nm": torque / 4.0,
            "motor_power_w": power,
        }
        return self.v, power

    def signals(self) -> dict[str, float]:
        return self.row
