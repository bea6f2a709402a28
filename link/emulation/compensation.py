"""Delay compensation at the coupling point: what a module makes of the peer's delayed data.

``--compensation`` (``RunPlan.compensation``):

* ``none`` (or ``hold``): the newest record that has arrived, held until the next one — a
  zero-order hold, what every loop without compensation does;
* ``predictor[:WINDOW_S]``: model-free first-order prediction, after the predictor framework for
  networked closed-loop systems of Zheng, Brudnak, Jayakumar, Stein and Ersal (IEEE/ASME Trans.
  Mechatronics, 2018): the record's values extrapolated over their measured age along the slope
  the received records show over the last ``WINDOW_S`` (the one design parameter, default
  0.2 s: longer is smoother, shorter follows faster);
* ``model``: Module I predicts the vehicle speed now from the delayed feedback and the torque it
  has demanded since (Smith-predictor-like, with the driver's nominal vehicle model); Module II
  holds.

Causality: a prediction at exchange k uses only records that have arrived by k (the schedule's
``usable_from``), so a module never uses data that has not arrived.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from sim.errors import ConfigError
from sim.units import EXCHANGE_DT

if TYPE_CHECKING:
    from sim.params import Preset

Kind = Literal["none", "predictor", "model"]
DEFAULT_WINDOW_S = 0.2


@dataclass(frozen=True)
class Compensation:
    kind: Kind = "none"
    window_s: float = DEFAULT_WINDOW_S
    """``predictor``: the slope is taken over this span of received records [s]."""

    @property
    def spec(self) -> str:
        if self.kind == "predictor":
            return f"predictor:{self.window_s:g}"
        return self.kind

    @property
    def window(self) -> int:
        """The slope's span in exchanges (≥ 1)."""
        return max(1, round(self.window_s / EXCHANGE_DT))


def parse_compensation(spec: str, where: str = "--compensation") -> Compensation:
    kind, _, arg = spec.strip().partition(":")
    if kind in ("none", "hold") and not arg:
        return Compensation("none")
    if kind == "model" and not arg:
        return Compensation("model")
    if kind == "predictor":
        if not arg:
            return Compensation("predictor")
        try:
            window = float(arg)
        except ValueError:
            window = math.nan
        if not (math.isfinite(window) and EXCHANGE_DT <= window <= 10.0):
            raise ConfigError(
                f"{where} {spec!r}: the predictor's window must be {EXCHANGE_DT:g}–10 s"
            )
        return Compensation("predictor", window)
    raise ConfigError(f"{where} {spec!r}: expected none, hold, predictor[:WINDOW_S] or model")


def predict_block(
    comp: Compensation,
    ks: np.ndarray,
    needed: np.ndarray,
    values: np.ndarray,
    usable_from: np.ndarray,
    got: np.ndarray,
    *,
    floor: float | None = None,
) -> np.ndarray:
    """The predictor's output at exchanges ``ks``, which use records ``needed`` (−1: none yet)
    whose values are ``values[needed]``: x_s + age · slope, the slope over the newest record
    j ≤ s − window that had arrived by k (else no slope: hold). ``floor`` clips below."""
    out = np.where(needed >= 0, values[np.maximum(needed, 0)], np.nan)
    if comp.kind != "predictor":
        return out
    j = needed - comp.window
    ok = (needed >= 0) & (j >= 0)
    jj = np.maximum(j, 0)
    ok &= got[jj] & (usable_from[jj] <= ks)  # j had arrived by exchange k: causal
    slope = np.zeros(len(ks))
    slope[ok] = (values[needed[ok]] - values[jj[ok]]) / ((needed[ok] - jj[ok]) * EXCHANGE_DT)
    age = (ks - needed) * EXCHANGE_DT
    pred = out + np.where(ok, age * slope, 0.0)
    if floor is not None:
        pred = np.where(np.isfinite(pred), np.maximum(pred, floor), pred)
    return pred


class SmithPredictor:
    """``model``, at Module I: the vehicle speed now, from feedback that is ``age`` old.

    The feedback record s shows the vehicle at s·10 ms, which had felt the demands sent until
    about one forward delay before; the demands since then have not shown yet. With the path
    taken as symmetric (forward delay = the feedback's age), those are the demands of the last
    two ages: v̂ = v_s + Σ over them of (T_j / r − F_brake,j − F_road(v_s)) · Δt / m, the driver's
    nominal vehicle (mass, road load) with the road load held at v_s — over at most a few
    seconds of delay it changes little (its time constant is tens of seconds). Prefix sums of
    the demanded force make each prediction O(1).
    """

    def __init__(
        self, n: int, *, mass_kg: float, f0_n: float, f2: float, tyre_radius_m: float
    ) -> None:
        self.mass, self.f0, self.f2, self.radius = mass_kg, f0_n, f2, tyre_radius_m
        self.cum = np.zeros(n + 1)
        """cum[j]: Σ of the net demanded wheel force of exchanges < j [N]."""

    @classmethod
    def for_preset(cls, n: int, preset: Preset) -> SmithPredictor:
        """Module I's, with the driver's nominal vehicle of ``preset``."""
        d = preset.driver
        return cls(
            n,
            mass_kg=d.nominal_mass_kg,
            f0_n=d.nominal_f0_n,
            f2=d.nominal_f2_n_s2pm2,
            tyre_radius_m=preset.vehicle.tyre_radius_m,
        )

    def sent(self, k: int, wheel_torque_nm: float, brake_force_n: float) -> None:
        self.cum[k + 1] = self.cum[k] + wheel_torque_nm / self.radius - brake_force_n

    def speed(self, k: int, s: int, v_s: float) -> float:
        """Predicted speed at exchange k from record s (its speed ``v_s``); k > s ≥ 0."""
        span = min(2 * (k - s), k)
        force = self.cum[k] - self.cum[k - span]
        road = (self.f0 if v_s > 0 else 0.0) + self.f2 * v_s * v_s
        return max(0.0, v_s + EXCHANGE_DT * (force - span * road) / self.mass)
