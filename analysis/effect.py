"""Effect sizes and descriptive summaries: what a p-value on 180,001 samples cannot say.

* epsilon-squared for Kruskal–Wallis lives on ``KruskalResult`` (H/(N − 1));
* Vargha–Delaney A per pair lives on ``PairwiseRow`` (from the shared ranking);
* box-plot summaries (Figures 14–17) are here, with Tukey's hinges as SPSS box plots draw them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BoxSummary:
    """One box of a box plot, in the signal's unit."""

    label: str
    n: int
    median: float
    q1: float
    """Lower hinge (Tukey)."""
    q3: float
    """Upper hinge (Tukey)."""
    whisker_low: float
    """Smallest value ≥ q1 − 1.5 IQR."""
    whisker_high: float
    """Largest value ≤ q3 + 1.5 IQR."""
    n_outliers: int
    """Values beyond the whiskers (SPSS draws ○ for 1.5–3 IQR, * beyond 3 IQR)."""
    n_extremes: int
    """Values beyond 3 IQR from the box."""
    minimum: float
    maximum: float
    mean: float


def _depth_value(xs: np.ndarray, depth: float) -> float:
    """Value at a 1-based (possibly half-integer) depth of the sorted array."""
    lo = xs[math.floor(depth) - 1]
    hi = xs[math.ceil(depth) - 1]
    return float(0.5 * (lo + hi))


def box_summary(label: str, sorted_values: np.ndarray) -> BoxSummary:
    """Box-plot numbers from an ascending array (Tukey's hinges, 1.5 IQR whiskers)."""
    xs = sorted_values
    n = xs.size
    d_med = (n + 1) / 2.0
    d_hinge = (math.floor(d_med) + 1) / 2.0
    median = _depth_value(xs, d_med)
    q1 = _depth_value(xs, d_hinge)
    q3 = _depth_value(xs, n + 1 - d_hinge)
    iqr = q3 - q1
    lo_fence, hi_fence = q1 - 1.5 * iqr, q3 + 1.5 * iqr
    i_lo = int(np.searchsorted(xs, lo_fence, side="left"))
    i_hi = int(np.searchsorted(xs, hi_fence, side="right")) - 1
    lo_x, hi_x = q1 - 3.0 * iqr, q3 + 3.0 * iqr
    n_ext = int(np.searchsorted(xs, lo_x, side="left")) + int(
        n - np.searchsorted(xs, hi_x, side="right")
    )
    return BoxSummary(
        label=label,
        n=n,
        median=median,
        q1=q1,
        q3=q3,
        whisker_low=float(xs[i_lo]),
        whisker_high=float(xs[i_hi]),
        n_outliers=int(i_lo + (n - 1 - i_hi)),
        n_extremes=n_ext,
        minimum=float(xs[0]),
        maximum=float(xs[-1]),
        mean=float(xs.mean()),
    )


def vd_a_magnitude(a: float) -> str:
    """Vargha & Delaney (2000) thresholds on |A − 0.5|: negligible/small/medium/large."""
    d = abs(a - 0.5)
    if d < 0.06:
        return "negligible"
    if d < 0.14:
        return "small"
    if d < 0.21:
        return "medium"
    return "large"
