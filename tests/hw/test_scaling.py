"""Vehicle in-wheel motor ↔ bench scaling, derived from the two motors' ratings."""

from types import SimpleNamespace

import numpy as np
import pytest

from hw.bench_physics import RPM_PER_RADPS, TABLE_7, torque_envelope_nm
from hw.scaling import VehicleMotorRating, derive_scaling
from sim.errors import ConfigError

PAPER = VehicleMotorRating()  # Table 6 + the paper preset's assumptions
LARGER = VehicleMotorRating(rated_power_w=5120, peak_power_w=16000, peak_torque_nm=275)


def vehicle_envelope(v: VehicleMotorRating, omega: float) -> float:
    return min(v.peak_torque_nm, v.peak_power_w / omega) if omega > 0 else v.peak_torque_nm


@pytest.mark.parametrize("vehicle", [PAPER, LARGER], ids=["paper", "larger"])
def test_the_vehicle_envelope_fits_inside_the_bench_envelope(vehicle: VehicleMotorRating) -> None:
    s = derive_scaling(vehicle)
    for rpm in np.linspace(1.0, vehicle.max_speed_rpm, 200):
        omega = rpm / RPM_PER_RADPS
        bench_omega = omega * s.speed_factor
        assert bench_omega * RPM_PER_RADPS <= TABLE_7.max_speed_rpm * 0.9 + 1e-9
        assert (
            s.torque_factor * vehicle_envelope(vehicle, omega)
            <= torque_envelope_nm(TABLE_7, bench_omega) * 0.9 + 1e-9
        )


def test_paper_factors() -> None:
    s = derive_scaling(PAPER)
    assert s.speed_factor == pytest.approx(0.9 * 6000 / 1400)
    assert s.torque_factor == pytest.approx(0.9 * 10.3 / 100)
    assert s.power_factor == pytest.approx(s.torque_factor * s.speed_factor)


def test_a_larger_motor_is_limited_by_the_bench_power() -> None:
    big = VehicleMotorRating(peak_power_w=40000.0, peak_torque_nm=300.0)
    s = derive_scaling(big)
    assert s.torque_factor < 0.9 * 10.3 / 300.0
    assert s.power_factor * big.peak_power_w == pytest.approx(0.9 * TABLE_7.peak_power_w)


def test_round_trips_between_vehicle_and_bench() -> None:
    s = derive_scaling(PAPER)
    assert s.wheel_torque_nm(s.bench_torque_nm(321.0)) == pytest.approx(321.0)
    bench_rpm = s.bench_speed_radps(10.0) * RPM_PER_RADPS
    assert s.motor_speed_rpm(bench_rpm) == pytest.approx(10.0 * RPM_PER_RADPS)
    # One bench motor stands for one of four: the vehicle power is 4 × bench / k_P.
    assert s.vehicle_power_w(100.0) == pytest.approx(4 * 100.0 / s.power_factor)


def test_from_preset_and_as_dict() -> None:
    preset = SimpleNamespace(
        name="t",
        motor=SimpleNamespace(
            n_motors=4, rated_power_w=800.0, peak_power_w=2500.0, peak_torque_nm=100.0,
            max_speed_rpm=1400.0,
        ),
        vehicle=SimpleNamespace(tyre_radius_m=0.3, gear_ratio=1.0),
    )  # fmt: skip
    rating = VehicleMotorRating.from_preset(preset)
    assert rating == PAPER
    d = derive_scaling(rating).as_dict()
    assert set(d) >= {"torque_factor", "speed_factor", "power_factor", "vehicle_motor"}
    assert d["bench_motor"]["max_torque_nm"] == 10.3
    from sim.presets import load_preset

    paper = VehicleMotorRating.from_preset(load_preset("paper"))
    assert paper == PAPER
    default = VehicleMotorRating.from_preset(load_preset("default"))
    assert default.peak_torque_nm == 275.0
    with pytest.raises(ConfigError, match="preset 'x'"):
        VehicleMotorRating.from_preset(SimpleNamespace(name="x"))
    with pytest.raises(ConfigError, match="peak_torque_nm"):
        derive_scaling(VehicleMotorRating(peak_torque_nm=0.0))


def test_can_options_give_a_bus_spec_or_the_embedded_default() -> None:
    from hw.bus import BusSpec, spec_from_options

    assert spec_from_options(None, None) is None
    assert spec_from_options("pcan", "PCAN_USBBUS1", 250_000) == BusSpec(
        "pcan", "PCAN_USBBUS1", 250_000
    )
    with pytest.raises(ConfigError, match="--can-channel is missing"):
        spec_from_options("socketcan", None, where="xilbench run B1")
    with pytest.raises(ConfigError, match="udp_multicast"):
        spec_from_options("udp_multicast", "239.0.0.1")
