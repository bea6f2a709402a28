"""Physics of the software MiniHiL: two motors on one shaft (paper Section 2.2.6, Table 7).

A pure core — ``step(state, inputs, params, dt) -> state`` and ``measure(state, params, rng)`` —
with no clock, no bus and no globals; the CAN edge (``hw.emulator``) drives it in fixed 1 ms
steps from an injected clock. What is modelled:

* one rigid shaft with the inertia of both rotors, the coupling and the torque flange, and
  Coulomb + viscous friction: ``J dω/dt = T_drive − T_load − T_c·sign(ω) − b·ω``;
* each motor's torque control as a first-order lag of the closed current loop's bandwidth,
  discretised exactly (``exp(−dt/τ)``) so that the 1 ms step stays stable for any bandwidth;
* the torque envelope of Table 7: 10.3 N·m up to the rated 2500 r/min, then constant power
  (10.3 N·m × 2500 r/min ≈ 2.7 kW) up to the maximum 6000 r/min — an assumption, the paper
  gives only the corner values;
* an optional speed controller (PI) on the drive motor for speed mode;
* copper and iron losses, the drive motor's DC power, and a first-order thermal model per
  winding (temperature rise);
* measurement: Gaussian noise (seeded ``numpy`` generator) and quantisation of each transducer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.units import RPM_PER_RADPS


@dataclass(frozen=True)
class MotorRating:
    """One MiniHiL motor, Table 7 of the paper."""

    rated_power_w: float = 1500.0
    """Rated power [W]."""
    rated_torque_nm: float = 2.4
    """Rated (continuous) torque [N·m]."""
    rated_speed_rpm: float = 2500.0
    """Rated speed [r/min]; the envelope's corner between constant torque and constant power."""
    max_torque_nm: float = 10.3
    """Maximum torque [N·m]."""
    max_speed_rpm: float = 6000.0
    """Maximum speed [r/min]; above it the bench trips (over-speed)."""

    @property
    def peak_power_w(self) -> float:
        """Power at the envelope corner, max torque × rated speed [W]."""
        return self.max_torque_nm * self.rated_speed_rpm / RPM_PER_RADPS


TABLE_7 = MotorRating()
"""The MiniHiL motors as the paper gives them."""


@dataclass(frozen=True)
class BenchParams:
    """Parameters of the software bench. Defaults are plausible for a 1.5 kW, 48 V MiniHiL."""

    motor: MotorRating = TABLE_7
    """Rating of each of the two (identical) motors."""
    inertia_kgm2: float = 4.0e-3
    """Shaft inertia: two rotors (≈1.5e-3 each), coupling and torque flange [kg·m²]."""
    coulomb_friction_nm: float = 0.03
    """Bearing and seal Coulomb friction [N·m]."""
    viscous_friction_nms: float = 2.0e-5
    """Viscous friction [N·m per rad/s]."""
    torque_bandwidth_hz: float = 200.0
    """Closed current-loop bandwidth of each inverter [Hz] (first-order lag, τ = 1/(2πf))."""
    speed_bandwidth_hz: float = 10.0
    """Bandwidth of the drive motor's speed controller in speed mode [Hz]."""
    torque_constant_nm_per_a: float = 0.37
    """Torque per RMS phase ampere [N·m/A] (2.4 N·m rated ≈ 6.5 A)."""
    phase_resistance_ohm: float = 0.15
    """Winding resistance per phase [Ω], for copper losses 3·R·I²."""
    iron_loss_w_per_radps2: float = 5.0e-5
    """Iron and windage loss coefficient [W per (rad/s)²] (≈20 W at 6000 r/min)."""
    dc_voltage_v: float = 48.0
    """DC-link voltage at no load [V]."""
    dc_source_resistance_ohm: float = 0.05
    """Internal resistance of the DC supply [Ω] (voltage sag under load)."""
    thermal_resistance_k_per_w: float = 1.2
    """Winding-to-ambient thermal resistance [K/W]."""
    thermal_capacitance_j_per_k: float = 600.0
    """Winding and stator heat capacity [J/K] (time constant ≈ 12 min)."""
    ambient_c: float = 25.0
    """Ambient and initial winding temperature [°C]."""
    overtemp_c: float = 140.0
    """Winding temperature at which the bench trips [°C]."""
    speed_noise_rpm: float = 0.5
    """Speed measurement noise, 1σ [r/min]."""
    speed_quantum_rpm: float = 0.25
    """Speed measurement resolution [r/min]."""
    torque_noise_nm: float = 0.005
    """Torque flange noise, 1σ [N·m]."""
    torque_quantum_nm: float = 0.001
    """Torque measurement resolution [N·m]."""
    current_noise_a: float = 0.02
    """Phase-current measurement noise, 1σ [A]."""
    temperature_quantum_c: float = 1.0
    """Temperature sensor resolution [°C]."""

    @property
    def torque_time_constant_s(self) -> float:
        """τ of the torque lag [s]."""
        return 1.0 / (2.0 * math.pi * self.torque_bandwidth_hz)


DEFAULT_BENCH = BenchParams()
"""The software bench's default parameters (a shared immutable instance)."""


def torque_envelope_nm(motor: MotorRating, speed_radps: float) -> float:
    """Largest torque the motor can give at ``speed_radps`` [N·m]: constant torque, then power."""
    omega = abs(speed_radps)
    corner = motor.rated_speed_rpm / RPM_PER_RADPS
    if omega <= corner:
        return motor.max_torque_nm
    return min(motor.max_torque_nm, motor.peak_power_w / omega)


@dataclass(frozen=True)
class ShaftState:
    """State of the bench at one instant."""

    speed_radps: float = 0.0
    """Shaft speed [rad/s]."""
    drive_torque_nm: float = 0.0
    """Air-gap torque of the drive motor [N·m], positive drives positive speed."""
    load_torque_nm: float = 0.0
    """Air-gap torque of the load motor [N·m], positive opposes positive speed."""
    speed_integral_nm: float = 0.0
    """Integral part of the speed controller [N·m]."""
    drive_winding_c: float = 25.0
    """Drive-motor winding temperature [°C]."""
    load_winding_c: float = 25.0
    """Load-motor winding temperature [°C]."""


@dataclass(frozen=True)
class ShaftInputs:
    """Setpoints held over one step. ``enabled`` False means both inverters are off."""

    enabled: bool = False
    speed_mode: bool = False
    """Drive motor in speed control (``drive_speed_rpm``) instead of torque control."""
    drive_torque_nm: float = 0.0
    drive_speed_rpm: float = 0.0
    load_torque_nm: float = 0.0


def initial_state(params: BenchParams) -> ShaftState:
    """The bench at rest at ambient temperature."""
    return ShaftState(drive_winding_c=params.ambient_c, load_winding_c=params.ambient_c)


def clip_symmetric(value: float, limit: float) -> float:
    """``value`` limited to ``[-limit, limit]`` (a torque envelope is symmetric in sign)."""
    return min(max(value, -limit), limit)


def phase_current_a(params: BenchParams, torque_nm: float) -> float:
    """RMS phase current for an air-gap torque [A]."""
    return abs(torque_nm) / params.torque_constant_nm_per_a


def losses_w(params: BenchParams, torque_nm: float, speed_radps: float) -> float:
    """Copper + iron losses of one motor [W]."""
    current = phase_current_a(params, torque_nm)
    return (
        3.0 * params.phase_resistance_ohm * current**2
        + params.iron_loss_w_per_radps2 * speed_radps**2
    )


def drive_dc_power_w(params: BenchParams, state: ShaftState) -> float:
    """DC power drawn by the drive inverter [W]; < 0 is regeneration."""
    mech = state.drive_torque_nm * state.speed_radps
    return mech + losses_w(params, state.drive_torque_nm, state.speed_radps)


@dataclass(frozen=True)
class _StepConstants:
    """What ``step`` needs of ``params`` and ``dt`` that does not change from step to step."""

    alpha: float
    beta: float
    r_th: float
    ambient_c: float
    coulomb: float
    viscous: float
    inertia: float
    loss_r3: float
    """3·R / k_t²: copper loss per (N·m)²."""
    iron: float
    corner_radps: float
    max_torque_nm: float
    peak_power_w: float


_CONSTANTS: dict[tuple[int, float], tuple[BenchParams, _StepConstants]] = {}


def _constants(params: BenchParams, dt: float) -> _StepConstants:
    key = (id(params), dt)
    hit = _CONSTANTS.get(key)
    if hit is not None and hit[0] is params:
        return hit[1]
    motor = params.motor
    tau_th = params.thermal_resistance_k_per_w * params.thermal_capacitance_j_per_k
    out = _StepConstants(
        alpha=1.0 - math.exp(-dt / params.torque_time_constant_s),
        beta=1.0 - math.exp(-dt / tau_th),
        r_th=params.thermal_resistance_k_per_w,
        ambient_c=params.ambient_c,
        coulomb=params.coulomb_friction_nm,
        viscous=params.viscous_friction_nms,
        inertia=params.inertia_kgm2,
        loss_r3=3.0 * params.phase_resistance_ohm / params.torque_constant_nm_per_a**2,
        iron=params.iron_loss_w_per_radps2,
        corner_radps=motor.rated_speed_rpm / RPM_PER_RADPS,
        max_torque_nm=motor.max_torque_nm,
        peak_power_w=motor.peak_power_w,
    )
    _CONSTANTS[key] = (params, out)  # the params object is kept alive with its id
    return out


def step(state: ShaftState, inputs: ShaftInputs, params: BenchParams, dt: float) -> ShaftState:
    """Advance the bench by ``dt`` [s] with ``inputs`` held."""
    c = _constants(params, dt)
    omega = state.speed_radps
    speed = abs(omega)
    limit = (
        c.max_torque_nm if speed <= c.corner_radps else min(c.max_torque_nm, c.peak_power_w / speed)
    )  # torque_envelope_nm, inlined: ten steps per exchange
    integral = state.speed_integral_nm
    if not inputs.enabled:
        drive_ref, load_ref, integral = 0.0, 0.0, 0.0
    elif inputs.speed_mode:
        # PI speed loop tuned for ``speed_bandwidth_hz`` on the shaft inertia; the integrator
        # stops at the torque limit (anti-windup).
        wc = 2.0 * math.pi * params.speed_bandwidth_hz
        kp = params.inertia_kgm2 * wc
        ki = kp * wc / 4.0
        error = inputs.drive_speed_rpm / RPM_PER_RADPS - omega
        integral = clip_symmetric(integral + ki * error * dt, limit)
        drive_ref = clip_symmetric(kp * error + integral, limit)
        load_ref = clip_symmetric(inputs.load_torque_nm, limit)
    else:
        drive_ref = min(max(inputs.drive_torque_nm, -limit), limit)
        load_ref = min(max(inputs.load_torque_nm, -limit), limit)

    alpha = c.alpha
    drive = state.drive_torque_nm + (drive_ref - state.drive_torque_nm) * alpha
    load = state.load_torque_nm + (load_ref - state.load_torque_nm) * alpha

    net = drive - load
    coulomb = c.coulomb
    if omega == 0.0 and abs(net) <= coulomb:
        omega_next = 0.0  # static friction holds the shaft
    else:
        direction = math.copysign(1.0, omega if omega != 0.0 else net)
        accel = (net - coulomb * direction - c.viscous * omega) / c.inertia
        omega_next = omega + accel * dt
        if omega != 0.0 and omega_next * omega < 0.0 and abs(net) <= coulomb:
            omega_next = 0.0  # friction brings it to rest; it cannot reverse it

    # Thermal: exact first-order step towards ambient + R·P_loss (losses_w, inlined).
    beta, r_th = c.beta, c.r_th
    iron = c.iron * omega**2
    drive_eq = c.ambient_c + r_th * (c.loss_r3 * drive**2 + iron)
    load_eq = c.ambient_c + r_th * (c.loss_r3 * load**2 + iron)
    return ShaftState(  # every field anew (faster than dataclasses.replace, 10 per exchange)
        speed_radps=omega_next,
        drive_torque_nm=drive,
        load_torque_nm=load,
        speed_integral_nm=integral,
        drive_winding_c=state.drive_winding_c + (drive_eq - state.drive_winding_c) * beta,
        load_winding_c=state.load_winding_c + (load_eq - state.load_winding_c) * beta,
    )


@dataclass(frozen=True)
class Measurement:
    """What the bench's transducers report (noisy, quantised)."""

    shaft_speed_rpm: float
    drive_torque_nm: float
    load_torque_nm: float
    phase_current_a: float
    dc_power_w: float
    dc_voltage_v: float
    drive_winding_c: float
    load_winding_c: float


def _quantise(value: float, quantum: float) -> float:
    return round(value / quantum) * quantum


def measure(state: ShaftState, params: BenchParams, rng: np.random.Generator) -> Measurement:
    """Sample the transducers: noise from ``rng`` (seeded by the caller), then quantisation."""
    noise = rng.standard_normal(4)
    power = drive_dc_power_w(params, state)
    voltage = params.dc_voltage_v - params.dc_source_resistance_ohm * power / params.dc_voltage_v
    current = phase_current_a(params, state.drive_torque_nm) + params.current_noise_a * noise[3]
    return Measurement(
        shaft_speed_rpm=_quantise(
            state.speed_radps * RPM_PER_RADPS + params.speed_noise_rpm * noise[0],
            params.speed_quantum_rpm,
        ),
        drive_torque_nm=_quantise(
            state.drive_torque_nm + params.torque_noise_nm * noise[1], params.torque_quantum_nm
        ),
        load_torque_nm=_quantise(
            state.load_torque_nm + params.torque_noise_nm * noise[2], params.torque_quantum_nm
        ),
        phase_current_a=max(0.0, current),
        dc_power_w=round(power),
        dc_voltage_v=voltage,
        drive_winding_c=_quantise(state.drive_winding_c, params.temperature_quantum_c),
        load_winding_c=_quantise(state.load_winding_c, params.temperature_quantum_c),
    )


def over_limits(state: ShaftState, params: BenchParams) -> tuple[bool, bool]:
    """(over-speed, over-temperature) of the physical state."""
    overspeed = abs(state.speed_radps) * RPM_PER_RADPS > params.motor.max_speed_rpm
    overtemp = max(state.drive_winding_c, state.load_winding_c) > params.overtemp_c
    return overspeed, overtemp
