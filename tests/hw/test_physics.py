"""The software bench's pure physics core: shaft dynamics, torque lag, envelope, heat, noise."""

import math
from dataclasses import replace

import numpy as np
import pytest

from hw import bench_physics as phys

P = phys.DEFAULT_BENCH
DT = 0.001


def run(state: phys.ShaftState, inputs: phys.ShaftInputs, steps: int) -> list[phys.ShaftState]:
    out = []
    for _ in range(steps):
        state = phys.step(state, inputs, P, DT)
        out.append(state)
    return out


def test_torque_step_gives_the_acceleration_the_inertia_predicts() -> None:
    torque = 2.0
    states = run(phys.initial_state(P), phys.ShaftInputs(enabled=True, drive_torque_nm=torque), 500)
    # After the torque lag has settled (τ ≈ 0.8 ms, 50 ms ≫ τ), J·dω/dt = T − T_c − b·ω.
    a, b = states[99], states[399]
    measured = (b.speed_radps - a.speed_radps) / (300 * DT)
    omega_mid = 0.5 * (a.speed_radps + b.speed_radps)
    predicted = (
        torque - P.coulomb_friction_nm - P.viscous_friction_nms * omega_mid
    ) / P.inertia_kgm2
    assert measured == pytest.approx(predicted, rel=1e-3)
    assert predicted == pytest.approx(492.5, rel=1e-2)  # (2 − 0.03)/0.004


def test_load_torque_opposes_the_drive_and_equal_torques_hold_speed() -> None:
    start = replace(phys.initial_state(P), speed_radps=100.0)
    inputs = phys.ShaftInputs(enabled=True, drive_torque_nm=3.0, load_torque_nm=3.0)
    states = run(start, inputs, 200)
    # Only friction decelerates: Δω = −(T_c + b·ω)/J · t.
    expected = (
        100.0 - (P.coulomb_friction_nm + P.viscous_friction_nms * 100.0) / P.inertia_kgm2 * 0.2
    )
    assert states[-1].speed_radps == pytest.approx(expected, rel=1e-3)


def test_torque_control_is_a_first_order_lag_of_the_configured_bandwidth() -> None:
    tau = P.torque_time_constant_s
    p = replace(P, coulomb_friction_nm=0.0)
    state = phys.initial_state(p)
    for _ in range(1):
        state = phys.step(state, phys.ShaftInputs(enabled=True, drive_torque_nm=1.0), p, DT)
    assert state.drive_torque_nm == pytest.approx(1.0 - math.exp(-DT / tau))
    assert tau == pytest.approx(1.0 / (2 * math.pi * 200.0))


def test_torque_is_limited_to_the_table7_envelope() -> None:
    motor = P.motor
    assert phys.torque_envelope_nm(motor, 0.0) == 10.3
    corner = 2500 / phys.RPM_PER_RADPS
    assert phys.torque_envelope_nm(motor, corner) == pytest.approx(10.3)
    at_max = phys.torque_envelope_nm(motor, 6000 / phys.RPM_PER_RADPS)
    assert at_max == pytest.approx(10.3 * 2500 / 6000)
    states = run(phys.initial_state(P), phys.ShaftInputs(enabled=True, drive_torque_nm=50.0), 20)
    assert max(s.drive_torque_nm for s in states) <= 10.3 + 1e-12


def test_friction_holds_a_shaft_at_rest_and_cannot_reverse_it() -> None:
    small = phys.ShaftInputs(enabled=True, drive_torque_nm=0.5 * P.coulomb_friction_nm)
    assert run(phys.initial_state(P), small, 50)[-1].speed_radps == 0.0
    spinning = replace(phys.initial_state(P), speed_radps=0.5)
    coast = run(spinning, phys.ShaftInputs(), 500)
    assert coast[-1].speed_radps == 0.0
    assert min(s.speed_radps for s in coast) >= 0.0


def test_speed_mode_reaches_the_setpoint() -> None:
    inputs = phys.ShaftInputs(enabled=True, speed_mode=True, drive_speed_rpm=1000.0)
    states = run(phys.initial_state(P), inputs, 1000)
    assert states[-1].speed_radps * phys.RPM_PER_RADPS == pytest.approx(1000.0, rel=1e-2)


def test_windings_heat_up_under_load_and_not_when_off() -> None:
    loaded = phys.ShaftInputs(enabled=True, drive_torque_nm=8.0, load_torque_nm=8.0)
    hot = run(phys.initial_state(P), loaded, 5000)[-1]
    assert hot.drive_winding_c > P.ambient_c + 0.5
    assert hot.load_winding_c > P.ambient_c + 0.5
    cold = run(phys.initial_state(P), phys.ShaftInputs(), 5000)[-1]
    assert cold.drive_winding_c == pytest.approx(P.ambient_c)


def test_measurement_is_noisy_quantised_and_reproducible_by_seed() -> None:
    state = replace(phys.initial_state(P), speed_radps=100.0, drive_torque_nm=2.0)
    a = [phys.measure(state, P, rng) for rng in [np.random.default_rng(7)] for _ in range(50)]
    rng = np.random.default_rng(7)
    b = [phys.measure(state, P, rng) for _ in range(50)]
    assert a == b
    speeds = np.array([m.shaft_speed_rpm for m in a])
    assert np.all(np.isclose(speeds / P.speed_quantum_rpm, np.round(speeds / P.speed_quantum_rpm)))
    assert speeds.std() > 0.0
    assert speeds.mean() == pytest.approx(100.0 * phys.RPM_PER_RADPS, abs=0.5)


def test_drive_dc_power_is_mechanical_power_plus_losses() -> None:
    state = replace(phys.initial_state(P), speed_radps=200.0, drive_torque_nm=-3.0)
    power = phys.drive_dc_power_w(P, state)
    assert power == pytest.approx(-600.0 + phys.losses_w(P, -3.0, 200.0))
    assert power < 0  # regeneration returns less than the mechanical power


def test_over_limits() -> None:
    fast = replace(phys.initial_state(P), speed_radps=6100 / phys.RPM_PER_RADPS)
    assert phys.over_limits(fast, P) == (True, False)
    hot = replace(phys.initial_state(P), drive_winding_c=P.overtemp_c + 1)
    assert phys.over_limits(hot, P) == (False, True)
