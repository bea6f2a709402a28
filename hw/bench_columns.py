"""The bench's columns of ``signals.parquet``: what the client commanded and what it measured.

``hw.client.BenchDrivetrain.latest_signals`` fills one row with ``signals_row``; the runs
that record the bench add ``BENCH_COLUMNS`` to their table.
"""

from __future__ import annotations

from hw.can_side import Setpoint
from hw.decoder import Decoded
from hw.protocol import STATUS_ELEC, STATUS_MECH, STATUS_THERM

BENCH_COLUMNS = (
    "bench_drive_torque_cmd_nm",
    "bench_load_torque_cmd_nm",
    "bench_road_load_nm",
    "bench_shaft_speed_rpm",
    "bench_drive_torque_nm",
    "bench_load_torque_nm",
    "bench_phase_current_a",
    "bench_dc_power_w",
    "bench_drive_winding_c",
    "bench_load_winding_c",
)
"""The columns of ``signals_row``, in order (a measurement not received yet is left out)."""


def signals_row(
    latest: dict[str, Decoded], setpoint: Setpoint, road_load_bench_nm: float
) -> dict[str, float]:
    """The bench columns of one ``signals.parquet`` row: commands, then what was measured."""
    out: dict[str, float] = {
        "bench_drive_torque_cmd_nm": setpoint.drive_torque_nm,
        "bench_load_torque_cmd_nm": setpoint.load_torque_nm,
        "bench_road_load_nm": road_load_bench_nm,
    }
    if mech := latest.get(STATUS_MECH):
        out["bench_shaft_speed_rpm"] = float(mech.signals["ShaftSpeed"])
        out["bench_drive_torque_nm"] = float(mech.signals["DriveTorque"])
        out["bench_load_torque_nm"] = float(mech.signals["LoadTorque"])
    if elec := latest.get(STATUS_ELEC):
        out["bench_phase_current_a"] = float(elec.signals["PhaseCurrent"])
        out["bench_dc_power_w"] = float(elec.signals["DcPower"])
    if therm := latest.get(STATUS_THERM):
        out["bench_drive_winding_c"] = float(therm.signals["DriveWindingTemp"])
        out["bench_load_winding_c"] = float(therm.signals["LoadWindingTemp"])
    return out
