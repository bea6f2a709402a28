"""Typed coupling signals between Module I and Module II, and the drivetrain protocol.

Module I (driver, ECU, EMS, fuel cell, battery) sends a ``TorqueDemand``; Module II
(drivetrain, vehicle) answers with ``VehicleFeedback``. These are the only things that cross
the link between the two sites (ARCHITECTURE.md, "The loop"). The drivetrain is a protocol so that
the MiniHiL bench (``hw/``) can stand in for the in-wheel motor model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol


@dataclass(frozen=True, slots=True)
class TorqueDemand:
    """Module I → Module II, sent at the exchange rate (100 Hz)."""

    wheel_torque_nm: float
    """Total torque demanded at the wheels from the 4 in-wheel motors [N·m]; < 0 regenerates."""
    brake_force_n: float
    """Friction-brake force demanded at the tyres [N], ≥ 0 (what regeneration cannot take)."""


@dataclass(frozen=True, slots=True)
class VehicleFeedback:
    """Module II → Module I, sent at the exchange rate (100 Hz)."""

    vehicle_speed_mps: float
    """Longitudinal vehicle speed [m/s], ≥ 0."""
    motor_power_w: float
    """Electrical power drawn by the four motors from the DC bus [W]; < 0 is regeneration."""


@dataclass(frozen=True, slots=True)
class DrivetrainCommand:
    """What Module II asks of its drivetrain for the next exchange interval."""

    wheel_torque_nm: float
    """Total torque demanded at the wheels [N·m] (from ``TorqueDemand``)."""
    wheel_speed_radps: float
    """Present wheel angular speed [rad/s], from the vehicle model."""
    road_load_nm: float
    """Resisting torque at the wheels [N·m] from rolling and air resistance (for a load motor)."""
    interval_s: float
    """Length of the interval this command holds for [s]."""


@dataclass(frozen=True, slots=True)
class DrivetrainState:
    """What the drivetrain delivered over the last interval."""

    wheel_torque_nm: float
    """Total torque delivered at the wheels by the four motors [N·m]."""
    electrical_power_w: float
    """DC power drawn by the four motors [W]; < 0 is regeneration."""
    motor_speed_rpm: float
    """Motor (wheel) speed [r/min]."""


class Drivetrain(Protocol):
    """The in-wheel motors: a quasi-steady model (``sim``) or the MiniHiL bench (``hw``)."""

    def exchange(self, command: DrivetrainCommand) -> DrivetrainState:
        """Apply ``command`` for one interval and return what was delivered."""
        ...

    def close(self) -> None:
        """Bring the drivetrain to a safe state (zero torque) and release it."""
        ...
