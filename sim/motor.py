"""In-wheel motor, quasi-steady: torque limits and a torque–speed–efficiency map (Figure 7).

Losses follow the standard machine loss model P_loss = k_c·T² + k_i·ω + k_w·ω³ + C₀
(copper, iron, windage, constant; Larminie & Lowry, *Electric Vehicle Technology Explained*,
2nd ed., Sec. 7.2). Electrical power is P_e = T·ω + P_loss for motoring and regeneration
alike, so regeneration returns less than the mechanical power.
"""

from __future__ import annotations

from sim.jit import njit
from sim.params import MotorParams
from sim.units import RPM_PER_RADPS


@njit(cache=True)
def torque_limit(omega: float, p: MotorParams) -> float:
    """Largest |T| of one motor at speed ω [N·m]: peak torque, then peak power / ω; 0 past max."""
    w = abs(omega)
    if w * RPM_PER_RADPS >= p.max_speed_rpm:
        return 0.0
    if w * p.peak_torque_nm <= p.peak_power_w:
        return p.peak_torque_nm
    return p.peak_power_w / w


@njit(cache=True)
def losses(torque: float, omega: float, p: MotorParams) -> float:
    """Loss power of one motor [W]; zero when it carries no torque (de-energised)."""
    if torque == 0.0:
        return 0.0
    w = abs(omega)
    return (
        p.copper_loss_coeff * torque * torque
        + p.iron_loss_coeff * w
        + p.windage_loss_coeff * w * w * w
        + p.constant_loss_w
    )


@njit(cache=True)
def electrical_power(torque: float, omega: float, p: MotorParams) -> float:
    """DC power of one motor [W], < 0 when regenerating."""
    return torque * omega + losses(torque, omega, p)


@njit(cache=True)
def operate(torque_cmd: float, omega: float, p: MotorParams) -> tuple[float, float]:
    """(delivered torque within the envelope [N·m], electrical power [W]) of one motor."""
    limit = torque_limit(omega, p)
    torque = min(max(torque_cmd, -limit), limit)
    return torque, electrical_power(torque, omega, p)
