"""The software bench's status frames (``encode_status``) and its check of a command's
setpoints against Table 7 (``beyond_table7``): what ``hw.emulator.BenchEmulator`` sends and
refuses, as functions of their inputs."""

from __future__ import annotations

import can

from hw import bench_physics as phys
from hw.protocol import (
    FAULT_SIGNALS,
    STATUS_ELEC,
    STATUS_MECH,
    STATUS_THERM,
    BenchState,
    Fault,
    FrameEncoder,
)

MAX_REPORTED_REJECTS = 65535
"""``CmdRejectedPerS`` saturates here (16 bits)."""
_FAULT_BITS = tuple((int(bit), sig) for bit, sig in FAULT_SIGNALS.items())


def encode_status(
    encoder: FrameEncoder,
    name: str,
    measurement: phys.Measurement,
    state: BenchState,
    faults: Fault,
    rejected_per_s: int,
) -> can.Message:
    """One status frame ``name`` of the bench in ``state`` with ``faults`` set, measuring
    ``measurement``; the thermal frame also reports ``rejected_per_s`` (saturated)."""
    if name == STATUS_MECH:
        return encoder.encode(
            STATUS_MECH,
            {
                "BenchState": int(state),
                "ShaftSpeed": measurement.shaft_speed_rpm,
                "DriveTorque": measurement.drive_torque_nm,
                "LoadTorque": measurement.load_torque_nm,
            },
        )
    if name == STATUS_ELEC:
        bits = int(faults)  # plain ints: an IntFlag's & costs a microsecond, seven per frame
        signals: dict[str, float | int] = {sig: int(bool(bits & bit)) for bit, sig in _FAULT_BITS}
        signals.update(
            PhaseCurrent=measurement.phase_current_a,
            DcPower=measurement.dc_power_w,
            DcVoltage=measurement.dc_voltage_v,
        )
        return encoder.encode(STATUS_ELEC, signals)
    return encoder.encode(
        STATUS_THERM,
        {
            "DriveWindingTemp": measurement.drive_winding_c,
            "LoadWindingTemp": measurement.load_winding_c,
            "CmdRejectedPerS": min(rejected_per_s, MAX_REPORTED_REJECTS),
        },
    )


def beyond_table7(signals: dict[str, float], motor: phys.MotorRating) -> bool:
    """A command's setpoints beyond the motor's envelope (Table 7)."""
    speed_mode = bool(signals["CmdDriveMode"])
    eps = 1e-6  # a setpoint exactly at the limit survives the 0.001 N·m fixed point
    return (
        abs(signals["CmdDriveTorque"]) > motor.max_torque_nm + eps
        or abs(signals["CmdLoadTorque"]) > motor.max_torque_nm + eps
        or (speed_mode and abs(signals["CmdDriveSpeed"]) > motor.max_speed_rpm + eps)
    )
