"""Scaling between one vehicle in-wheel motor and the MiniHiL bench.

The bench's 1.5 kW motors stand in for one of the vehicle's in-wheel motors (the paper: four
of 0.8 kW rated / 2.5 kW peak, direct drive, 0.3 m tyres; the default preset may use larger
ones). Torque and speed are scaled separately so that the vehicle motor's whole envelope fits
inside the bench's (Table 7) with a margin:

* speed factor ``k_n = margin · n_bench,max / n_vehicle,max``  (bench r/min per motor r/min),
* torque factor ``k_T = margin · T_bench,max / T_vehicle,peak`` (bench N·m per motor N·m),
  lowered if needed so that the scaled peak power ``k_T·k_n·P_vehicle,peak`` stays within the
  bench's constant-power region,
* power factor ``k_P = k_T · k_n`` (bench W per motor W).

All factors come from the rating values passed in (``VehicleMotorRating.from_preset``), never
from constants here, and ``BenchScaling.as_dict()`` puts them into ``run.json``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from hw.bench_physics import TABLE_7, MotorRating
from sim.errors import ConfigError

DEFAULT_MARGIN = 0.9
"""Fraction of the bench's maximum torque and speed that the vehicle's maximum maps to."""


@dataclass(frozen=True)
class VehicleMotorRating:
    """One in-wheel motor of the vehicle and how it meets the wheel."""

    count: int = 4
    """Number of in-wheel motors (they share the wheel torque equally)."""
    rated_power_w: float = 800.0
    """Rated power of one motor [W] (Table 6)."""
    peak_power_w: float = 2500.0
    """Peak power of one motor [W] (Table 6)."""
    peak_torque_nm: float = 100.0
    """Peak torque of one motor [N·m] (assumed in the paper preset)."""
    max_speed_rpm: float = 1400.0
    """Maximum motor speed [r/min] (assumed in the paper preset)."""
    tyre_radius_m: float = 0.3
    """Tyre radius [m] (Table 1)."""
    gear_ratio: float = 1.0
    """Motor speed / wheel speed (1: direct drive)."""

    @classmethod
    def from_preset(cls, preset: Any) -> VehicleMotorRating:
        """From a ``sim.presets`` preset (its ``motor`` and ``vehicle`` sections)."""
        try:
            motor, vehicle = preset.motor, preset.vehicle
            return cls(
                count=int(motor.n_motors),
                rated_power_w=float(motor.rated_power_w),
                peak_power_w=float(motor.peak_power_w),
                peak_torque_nm=float(motor.peak_torque_nm),
                max_speed_rpm=float(motor.max_speed_rpm),
                tyre_radius_m=float(vehicle.tyre_radius_m),
                gear_ratio=float(vehicle.gear_ratio),
            )
        except AttributeError as err:
            name = getattr(preset, "name", "?")
            raise ConfigError(
                f"preset {name!r}: no motor/vehicle rating for the bench: {err}"
            ) from err


@dataclass(frozen=True)
class BenchScaling:
    """Factors between one vehicle motor and the bench (bench value = factor × vehicle value)."""

    torque_factor: float
    """Bench N·m per vehicle-motor N·m."""
    speed_factor: float
    """Bench r/min per vehicle-motor r/min."""
    vehicle: VehicleMotorRating
    bench: MotorRating

    @property
    def power_factor(self) -> float:
        """Bench W per vehicle-motor W."""
        return self.torque_factor * self.speed_factor

    def bench_torque_nm(self, wheel_torque_nm: float) -> float:
        """Bench torque for a total wheel torque of all motors [N·m]."""
        per_motor = wheel_torque_nm / (self.vehicle.count * self.vehicle.gear_ratio)
        return per_motor * self.torque_factor

    def wheel_torque_nm(self, bench_torque_nm: float) -> float:
        """Total wheel torque of all motors for a bench torque [N·m]."""
        per_motor = bench_torque_nm / self.torque_factor
        return per_motor * self.vehicle.count * self.vehicle.gear_ratio

    def bench_speed_radps(self, wheel_speed_radps: float) -> float:
        """Bench shaft speed for a wheel speed [rad/s]."""
        return wheel_speed_radps * self.vehicle.gear_ratio * self.speed_factor

    def motor_speed_rpm(self, bench_speed_rpm: float) -> float:
        """Vehicle motor speed for a bench shaft speed [r/min]."""
        return bench_speed_rpm / self.speed_factor

    def vehicle_power_w(self, bench_power_w: float) -> float:
        """Electrical power of all vehicle motors for the bench drive motor's power [W]."""
        return bench_power_w / self.power_factor * self.vehicle.count

    def as_dict(self) -> dict[str, Any]:
        """For ``run.json``: the factors and the ratings they came from."""
        return {
            "torque_factor": self.torque_factor,
            "speed_factor": self.speed_factor,
            "power_factor": self.power_factor,
            "vehicle_motor": {
                "count": self.vehicle.count,
                "rated_power_w": self.vehicle.rated_power_w,
                "peak_power_w": self.vehicle.peak_power_w,
                "peak_torque_nm": self.vehicle.peak_torque_nm,
                "max_speed_rpm": self.vehicle.max_speed_rpm,
                "tyre_radius_m": self.vehicle.tyre_radius_m,
                "gear_ratio": self.vehicle.gear_ratio,
            },
            "bench_motor": {
                "rated_power_w": self.bench.rated_power_w,
                "rated_torque_nm": self.bench.rated_torque_nm,
                "rated_speed_rpm": self.bench.rated_speed_rpm,
                "max_torque_nm": self.bench.max_torque_nm,
                "max_speed_rpm": self.bench.max_speed_rpm,
            },
        }


def derive_scaling(
    vehicle: VehicleMotorRating,
    bench: MotorRating = TABLE_7,
    margin: float = DEFAULT_MARGIN,
) -> BenchScaling:
    """The factors that fit ``vehicle``'s envelope into ``bench``'s (module docstring)."""
    for name in ("peak_torque_nm", "max_speed_rpm", "peak_power_w", "tyre_radius_m", "gear_ratio"):
        value = getattr(vehicle, name)
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"vehicle motor rating {name} = {value}: must be positive")
    if vehicle.count < 1:
        raise ConfigError(f"vehicle motor rating count = {vehicle.count}: must be at least 1")
    if not 0 < margin <= 1:
        raise ConfigError(f"bench scaling margin = {margin}: must be in (0, 1]")
    speed_factor = margin * bench.max_speed_rpm / vehicle.max_speed_rpm
    torque_factor = margin * bench.max_torque_nm / vehicle.peak_torque_nm
    # The vehicle's constant-power region must stay inside the bench's: k_T·k_n·P_v ≤ P_b.
    power_room = margin * bench.peak_power_w / (speed_factor * vehicle.peak_power_w)
    torque_factor = min(torque_factor, power_room)
    return BenchScaling(torque_factor, speed_factor, vehicle, bench)
