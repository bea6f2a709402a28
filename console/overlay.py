"""The baseline beside the live run: its traces on the same ``sim_time`` and the deviation so far.

When a baseline is marked for the configuration's group (``console.baselines``) and was run on
the same cycle, its signals are read once at the start. Exchange ``k`` of the live run is
compared with exchange ``k`` of the baseline (both step at ``EXCHANGE_DT`` from 0): the
deviation live − baseline, its running RMSE, and a provisional level from the RMSE alone
against τ (``analysis.tolerances``, resolved with the baseline's preset: HIGH while RMSE ≤ τ,
MIDDLE up to ``middle_factor``·τ, LOW beyond). The full comparison at the end (``compare``)
tests the RMS against τ with its confidence interval and is the verdict; this is what an
operator watches meanwhile.
Pure numpy; the recorder and the TUI each keep their own ``DeviationTracker``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sim.errors import XilbenchError
from sim.units import EXCHANGE_DT

if TYPE_CHECKING:
    from link.plan.configs import TestConfiguration

OVERLAY_SIGNALS = (
    "vehicle_speed_mps",
    "fc_power_w",
    "battery_power_w",
    "battery_soc_pct",
    "motor_torque_nm",
)
"""Signals drawn beside the live ones (the live plots' signals)."""
LEVELS = ("high", "middle", "low")
DEVIATION_SIGNALS = ("vehicle_speed_mps", "fc_power_w", "battery_power_w", "motor_torque_nm")
"""The paper's four: their deviation and running RMSE are shown live."""


@dataclass(frozen=True)
class Baseline:
    run_id: str
    config: str
    columns: dict[str, np.ndarray] = field(repr=False)
    """Signal -> values by exchange index (row k is at k · EXCHANGE_DT)."""
    tolerances: dict[str, float] = field(default_factory=dict)
    middle_factor: float = 2.0
    span_note: str = ""
    """Set when the baseline's length is not the run's: what the overlay then compares."""

    def __len__(self) -> int:
        return min((len(v) for v in self.columns.values()), default=0)

    def window(self, t0_s: float, t1_s: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The baseline's samples from ``t0_s`` to ``t1_s`` (inclusive), as (time, columns)."""
        k0 = max(0, round(t0_s / EXCHANGE_DT))
        k1 = min(len(self), round(t1_s / EXCHANGE_DT) + 1)
        if k1 <= k0:
            return np.empty(0), {}
        k = np.arange(k0, k1)
        return k * EXCHANGE_DT, {n: v[k0:k1] for n, v in self.columns.items()}

    def level(self, signal: str, rmse: float | None) -> str | None:
        codes = None if rmse is None else self.level_codes(signal, np.array([rmse]))
        return None if codes is None else LEVELS[codes[0]]

    def level_codes(self, signal: str, rmse: np.ndarray) -> np.ndarray | None:
        """The level of each RMSE as an index into ``LEVELS`` (HIGH while RMSE ≤ τ, MIDDLE up
        to ``middle_factor`` · τ, LOW beyond), or ``None`` without a τ for ``signal``."""
        tol = self.tolerances.get(signal)
        if tol is None:
            return None
        return (rmse > tol).astype(np.int8) + (rmse > self.middle_factor * tol)


class DeviationTracker:
    """Live − baseline per exchange, and the RMSE of all deviations so far, per signal."""

    def __init__(self, baseline: Baseline) -> None:
        self.baseline = baseline
        self._sumsq = dict.fromkeys(DEVIATION_SIGNALS, 0.0)
        self._n = dict.fromkeys(DEVIATION_SIGNALS, 0)

    def add(self, time_s: np.ndarray, columns: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The deviations of one batch (NaN where the baseline has no sample)."""
        out = self._deviations(time_s, columns)
        for name, dev in out.items():
            # einsum, not a BLAS dot: OpenBLAS wakes its threads for it, which on two busy
            # cores stalled a call for milliseconds now and then
            sumsq = float(np.einsum("i,i->", dev, dev))
            if np.isfinite(sumsq):  # as a rule: every sample has its baseline
                self._sumsq[name] += sumsq
                self._n[name] += len(dev)
            else:
                ok = dev[np.isfinite(dev)]
                self._sumsq[name] += float(np.einsum("i,i->", ok, ok))
                self._n[name] += len(ok)
        return out

    def running(
        self, time_s: np.ndarray, columns: dict[str, np.ndarray]
    ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Per signal the deviations of these samples and the running RMSE after each of them
        (NaN until one could be compared), in one pass over the whole block."""
        out = {}
        for name, dev in self._deviations(time_s, columns).items():
            ok = np.isfinite(dev)
            sumsq = self._sumsq[name] + np.cumsum(np.where(ok, dev, 0.0) ** 2)
            n = self._n[name] + np.cumsum(ok)
            if len(n):
                self._sumsq[name], self._n[name] = float(sumsq[-1]), int(n[-1])
            out[name] = (dev, np.where(n > 0, np.sqrt(sumsq / np.maximum(n, 1)), np.nan))
        return out

    def _deviations(
        self, time_s: np.ndarray, columns: dict[str, np.ndarray]
    ) -> dict[str, np.ndarray]:
        t = np.asarray(time_s)
        names = [n for n in DEVIATION_SIGNALS if n in columns and n in self.baseline.columns]
        if not len(t) or not names:
            return {}
        n_base = len(self.baseline)
        k0, k1 = round(float(t[0]) / EXCHANGE_DT), round(float(t[-1]) / EXCHANGE_DT)
        out = {}
        if k1 - k0 == len(t) - 1:  # consecutive exchanges (a run's samples): slices
            lo, hi = min(max(k0, 0), n_base), min(max(k1 + 1, 0), n_base)
            for name in names:
                dev = np.full(len(t), np.nan)
                live = np.asarray(columns[name], dtype=float)
                dev[lo - k0 : hi - k0] = (
                    live[lo - k0 : hi - k0] - self.baseline.columns[name][lo:hi]
                )
                out[name] = dev
            return out
        k = np.rint(t / EXCHANGE_DT).astype(np.int64)
        inside = (k >= 0) & (k < n_base)
        for name in names:
            dev = np.full(len(k), np.nan)
            live = np.asarray(columns[name], dtype=float)
            dev[inside] = live[inside] - self.baseline.columns[name][k[inside]]
            out[name] = dev
        return out

    def rmse(self, name: str) -> float | None:
        n = self._n.get(name, 0)
        return float(np.sqrt(self._sumsq[name] / n)) if n else None

    def level(self, name: str) -> str | None:
        return self.baseline.level(name, self.rmse(name))


def load_baseline(
    runs_dir: Path, config: TestConfiguration, cycle: str, duration_s: float | None = None
) -> tuple[Baseline | None, str]:
    """The baseline to overlay for a run of ``config`` on ``cycle`` lasting ``duration_s``
    (``None``: the whole cycle), and a line saying so (or why there is none). A baseline of
    another length is overlaid on the common span, and the line says so. Never raises: a
    missing or unreadable baseline only means no overlay."""
    from console.baselines import load_baselines
    from store import load_run

    group = config.criterion
    try:
        run_id = load_baselines(runs_dir).get(group)
        if run_id is None:
            return None, f"no baseline marked for group {group}: no live comparison"
        run = load_run(run_id, runs_dir)
        base_cycle = run.meta.get("cycle")
        name = base_cycle.get("name") if isinstance(base_cycle, dict) else base_cycle
        if name != Path(cycle).stem and name != cycle:
            return None, f"baseline {run_id} ran cycle {name}, this run {cycle}: no overlay"
        if not run.has("signals"):
            return None, f"baseline {run_id} has no signals to overlay"
        cols = [c for c in OVERLAY_SIGNALS if c in run.table_columns("signals")]
        signals = run.table("signals", cols) if cols else None
    except XilbenchError as err:
        return None, f"baseline of group {group} not usable ({err}): no overlay"
    if signals is None or not len(signals):
        return None, f"baseline {run_id} has no signals to overlay"
    tolerances, factor = _tolerances(run.info.preset)
    base_s = (len(signals) - 1) * EXCHANGE_DT
    run_s = _run_length_s(cycle, duration_s)
    span = ""
    if run_s is not None and abs(run_s - base_s) > EXCHANGE_DT / 2:
        span = (
            f"baseline {run_id} is {base_s:.1f} s long, this run {run_s:.1f} s: overlaid and "
            f"Δrms over the common first {min(run_s, base_s):.1f} s only (as Compare does)"
        )
    base = Baseline(
        run_id=run_id,
        config=run.config,
        columns={c: signals[c].to_numpy(np.float64) for c in cols},
        tolerances=tolerances,
        middle_factor=factor,
        span_note=span,
    )
    note = (
        f"baseline {run_id} ({run.config}) overlaid; Δrms: running RMSE live − baseline, "
        "its level so far from the RMSE alone (the verdict in Compare tests the RMS with "
        "its confidence interval)"
    )
    return base, span or note


def _run_length_s(cycle: str, duration_s: float | None) -> float | None:
    """The run's simulated span in s (``None`` if its cycle does not load: the run says why)."""
    if duration_s is not None:
        return (round(duration_s / EXCHANGE_DT)) * EXCHANGE_DT
    from sim.cycles import load_cycle

    try:
        return float(load_cycle(cycle).duration_s)
    except XilbenchError:
        return None


LIVE_MIDDLE_FACTOR = 2.0
"""The provisional level's MIDDLE band: RMSE up to this many τ (an indication only)."""


def _tolerances(preset: dict[str, object]) -> tuple[dict[str, float], float]:
    try:
        from analysis.tolerances import load_tolerances

        tol = load_tolerances()
        return {
            s: tol.of(s, preset).value for s in DEVIATION_SIGNALS if tol.has(s)
        }, LIVE_MIDDLE_FACTOR
    except (ImportError, XilbenchError):
        return {}, LIVE_MIDDLE_FACTOR
