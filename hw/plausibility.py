"""Physical plausibility of the bench's status frames, checked before a value is recorded.

A status frame that passed its ID, checksum and counter may still be junk (a CRC-8 matches one
random frame in 256, and anyone who has the ``.dbc`` can compute it). ``StatusLimits`` says
what the bench can measure, derived from its ratings and physics (``hw.bench_physics``), each
bound with a stated margin so that a genuine frame never fails it:

* envelope: |shaft speed| ≤ 1.1 × the 6000 r/min over-speed trip (the shaft overshoots the
  trip by one 1 ms step, < 50 r/min, before the torques go to zero); |drive|, |load torque| ≤
  1.1 × 10.3 N·m (the inverters clip to it; flange noise is 5 mN·m); phase current ≤ 1.25 ×
  10.3 N·m / k_t; |DC power| ≤ 1.25 × (corner power + the copper and iron losses at full
  torque and speed); winding temperatures from the DBC's −40 °C to the trip + 25 °C;
  ``BenchState`` one of its three states;
* rate limits between two accepted frames of one ID, ``dt`` apart: the shaft cannot change
  speed faster than both motors' full torque against friction accelerates its inertia,
  ``a = (2·T_max + T_c + b·ω_max) / J`` (≈ 49,000 r/min/s, ≈ 490 r/min per 10 ms frame), so
  ``|Δn| ≤ 1.5·a·dt`` plus 16 σ of speed noise and two quanta; a winding cannot heat faster
  than its full losses at the trip temperature allow, ``R_th·P_max / τ_th`` (≈ 0.6 K/s), so
  ``|ΔT| ≤ 2·rate·dt`` plus two 1 °C quanta. Torque has no rate limit of its own: the current
  loop (τ ≈ 0.8 ms) moves it across the whole envelope within one 10 ms frame, so its bound
  is the envelope;
* torque follows the command (``StatusCheck``, the host's own): in torque control each motor's
  torque is its setpoint through a 0.8 ms lag, clipped towards zero by the envelope, and zero
  when the bench is off or in fault; so a measured torque lies between zero and the setpoints
  of the last ``FOLLOW_FRAMES`` command frames this host sent (50 ms: the way to the bench and
  back, with room), widened by ``FOLLOW_MARGIN`` of the rating. This takes the DBC's torques
  as the motors' own (as the software bench reports them); a bench whose flange sits between
  the rotors would also read a rotor's inertial torque, and would need that added here. The
  drive motor's phase current is its torque's, ``|T| / k_t``: at most 1.25 × the largest of
  those setpoints (with the margin) over k_t, plus ten σ of current noise.

An implausible frame is rejected and counted by the signal that failed; the receiver keeps the
last good value. What a random frame that reached this point passes: the speed window
(≈ 1,500 of 16,384 r/min), both torques (≈ 23 of 65.5 N·m each) and the state (3 of 16) —
about 2 in 1,000 mechanical frames; with the torques held to the commands (≈ 2 N·m of 65.5
each in steady driving), about 2 in 1,000,000.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from hw.bench_physics import BenchParams, losses_w
from hw.decoder import Reject
from hw.protocol import STATUS_ELEC, STATUS_MECH, STATUS_THERM, BenchState
from sim.units import RPM_PER_RADPS

ENVELOPE_MARGIN = 1.1
"""Speed and torque: beyond the ratings by the one-step overshoot and the transducer noise."""
ELECTRICAL_MARGIN = 1.25
"""Current and power: their model (k_t, losses) is less exact than the ratings."""
RATE_MARGIN = 1.5
"""Speed rate: the friction and inertia of a real bench are known to a few tens of percent."""
NOISE_SIGMAS = 16.0
"""Speed: the noise of two measurements (8 σ each) on top of the physical change."""
THERMAL_RATE_MARGIN = 2.0
"""Winding temperature rate: the thermal model is first order and approximate."""
TEMPERATURE_MARGIN_C = 25.0
"""Above the over-temperature trip: the winding keeps heating briefly after a trip."""
DBC_MIN_TEMPERATURE_C = -40.0
"""Lowest winding temperature the DBC can carry (offset −40)."""
FOLLOW_FRAMES = 5
"""Command frames whose setpoints a measured torque may still show (50 ms)."""
FOLLOW_MARGIN = 0.1
"""Of the torque rating: transducer calibration and noise (5 mN·m) beyond the setpoints."""


@dataclass(frozen=True)
class StatusLimits:
    """The bench's measurement envelope and rate limits (module docstring)."""

    max_speed_rpm: float
    max_torque_nm: float
    max_accel_rpm_per_s: float
    speed_noise_rpm: float
    max_current_a: float
    max_power_w: float
    min_temperature_c: float
    max_temperature_c: float
    max_heating_c_per_s: float
    temperature_quantum_c: float

    @classmethod
    def from_bench(cls, params: BenchParams) -> StatusLimits:
        motor = params.motor
        omega_max = motor.max_speed_rpm / RPM_PER_RADPS
        net = 2.0 * motor.max_torque_nm + params.coulomb_friction_nm
        accel_radps2 = (net + params.viscous_friction_nms * omega_max) / params.inertia_kgm2
        loss_max = losses_w(params, motor.max_torque_nm, omega_max)
        tau_th = params.thermal_resistance_k_per_w * params.thermal_capacitance_j_per_k
        heat_eq_c = params.ambient_c + params.thermal_resistance_k_per_w * loss_max
        return cls(
            max_speed_rpm=ENVELOPE_MARGIN * motor.max_speed_rpm,
            max_torque_nm=ENVELOPE_MARGIN * motor.max_torque_nm,
            max_accel_rpm_per_s=RATE_MARGIN * accel_radps2 * RPM_PER_RADPS,
            speed_noise_rpm=NOISE_SIGMAS * params.speed_noise_rpm + 2 * params.speed_quantum_rpm,
            max_current_a=ELECTRICAL_MARGIN
            * (motor.max_torque_nm / params.torque_constant_nm_per_a + 10 * params.current_noise_a),
            max_power_w=ELECTRICAL_MARGIN * (motor.peak_power_w + loss_max),
            min_temperature_c=DBC_MIN_TEMPERATURE_C,
            max_temperature_c=params.overtemp_c + TEMPERATURE_MARGIN_C,
            max_heating_c_per_s=THERMAL_RATE_MARGIN * (heat_eq_c - DBC_MIN_TEMPERATURE_C) / tau_th,
            temperature_quantum_c=params.temperature_quantum_c,
        )

    def max_speed_step_rpm(self, dt_s: float) -> float:
        """Largest plausible change of the measured speed over ``dt_s`` [r/min]."""
        return self.max_accel_rpm_per_s * dt_s + self.speed_noise_rpm

    def check(
        self,
        frame: str,
        signals: Mapping[str, Any],
        prev: Mapping[str, Any] | None,
        dt_s: float,
    ) -> tuple[Reject, str] | None:
        """(why, signal) if ``signals`` of ``frame`` are implausible, else None
        (``hw.decoder.Check``; ``prev``: the last accepted frame's, ``dt_s`` after it)."""
        if frame == STATUS_MECH:
            return self._mechanical(signals, prev, dt_s)
        if frame == STATUS_ELEC:
            return _within(
                signals,
                (("PhaseCurrent", 0.0, self.max_current_a),
                 ("DcPower", -self.max_power_w, self.max_power_w)),
            )  # fmt: skip
        if frame == STATUS_THERM:
            return self._thermal(signals, prev, dt_s)
        return None

    def _mechanical(
        self, signals: Mapping[str, Any], prev: Mapping[str, Any] | None, dt_s: float
    ) -> tuple[Reject, str] | None:
        if int(signals["BenchState"]) not in BenchState._value2member_map_:
            return Reject.ENVELOPE, "BenchState"
        torque = self.max_torque_nm
        bad = _within(
            signals,
            (("ShaftSpeed", -self.max_speed_rpm, self.max_speed_rpm),
             ("DriveTorque", -torque, torque), ("LoadTorque", -torque, torque)),
        )  # fmt: skip
        if bad is None and prev is not None:
            change = abs(float(signals["ShaftSpeed"]) - float(prev["ShaftSpeed"]))
            if change > self.max_speed_step_rpm(dt_s):
                return Reject.RATE, "ShaftSpeed"
        return bad

    def _thermal(
        self, signals: Mapping[str, Any], prev: Mapping[str, Any] | None, dt_s: float
    ) -> tuple[Reject, str] | None:
        lo, hi = self.min_temperature_c, self.max_temperature_c
        names = ("DriveWindingTemp", "LoadWindingTemp")
        bad = _within(signals, tuple((name, lo, hi) for name in names))
        if bad is not None or prev is None:
            return bad
        allowed = self.max_heating_c_per_s * dt_s + 2 * self.temperature_quantum_c
        for name in names:
            if abs(float(signals[name]) - float(prev[name])) > allowed:
                return Reject.RATE, name
        return None


def _within(
    signals: Mapping[str, Any], bounds: tuple[tuple[str, float, float], ...]
) -> tuple[Reject, str] | None:
    for name, lo, hi in bounds:
        value = float(signals[name])
        if not (math.isfinite(value) and lo <= value <= hi):
            return Reject.ENVELOPE, name
    return None


class StatusCheck:
    """The host's check of its bench's status frames: ``StatusLimits`` and the torques it
    commanded (``command_sent`` from the sender, ``check`` from the receiver: the history is a
    tuple replaced whole, so neither thread sees it half updated)."""

    def __init__(self, limits: StatusLimits, params: BenchParams) -> None:
        self.limits = limits
        self._margin_nm = FOLLOW_MARGIN * params.motor.max_torque_nm
        self._params = params
        self._sent: tuple[tuple[float, float], ...] = ((0.0, 0.0),)

    def command_sent(self, drive_torque_nm: float, load_torque_nm: float) -> None:
        """A command frame with these setpoints went out."""
        self._sent = (*self._sent[-(FOLLOW_FRAMES - 1) :], (drive_torque_nm, load_torque_nm))

    def check(
        self,
        frame: str,
        signals: Mapping[str, Any],
        prev: Mapping[str, Any] | None,
        dt_s: float,
    ) -> tuple[Reject, str] | None:
        """``StatusLimits.check``, then (mechanical frames) the torques against the commands."""
        bad = self.limits.check(frame, signals, prev, dt_s)
        if bad is not None or frame not in (STATUS_MECH, STATUS_ELEC):
            return bad
        slack = self._margin_nm
        sent = self._sent
        if frame == STATUS_ELEC:  # the phase current is the drive torque's, |T| / k_t
            torque = max(abs(s[0]) for s in sent) + slack
            p = self._params
            most = ELECTRICAL_MARGIN * torque / p.torque_constant_nm_per_a + 10 * p.current_noise_a
            return (
                None if float(signals["PhaseCurrent"]) <= most else (Reject.COMMAND, "PhaseCurrent")
            )
        for index, name in ((0, "DriveTorque"), (1, "LoadTorque")):
            values = [s[index] for s in sent]
            lo, hi = min(0.0, *values) - slack, max(0.0, *values) + slack
            if not lo <= float(signals[name]) <= hi:
                return Reject.COMMAND, name
        return None
