"""Box plot pictures (the paper's Figures 14–17) from the precomputed box summaries.

matplotlib lives in ``console`` (``analysis`` stays numpy/scipy/pandas only); the Agg backend
draws without a display. The outliers are not drawn one by one — 180,001 samples give tens of
thousands — their number is printed under each box instead.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt

from analysis.effect import BoxSummary


def draw_boxplots(
    groups: Sequence[tuple[str, Sequence[BoxSummary]]], title: str, unit: str, path: Path
) -> Path:
    """One panel per criterion group: (a) A1–A4, (b) B1–B3, as in the paper."""
    fig, axes = plt.subplots(1, len(groups), figsize=(4.5 * len(groups), 4.0), squeeze=False)
    for k, (ax, (crit, boxes)) in enumerate(zip(axes[0], groups, strict=True)):
        stats = [
            {
                "label": f"{b.label}\n({b.n_outliers:,} outl.)",
                "med": b.median,
                "q1": b.q1,
                "q3": b.q3,
                "whislo": b.whisker_low,
                "whishi": b.whisker_high,
                "fliers": [],
            }
            for b in boxes
        ]
        ax.bxp(stats, showfliers=False)
        ax.set_title(f"({chr(ord('a') + k)}) criterion {crit}")
        ax.set_ylabel(f"{title} ({unit})")
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
