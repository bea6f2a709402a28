"""``RunRequest``: what an operator asks for (the options of ``xilbench run`` and the TUI's Setup).

A request is resolved once into a ``link.plan.runplan.RunPlan`` (``link.plan.runplan.resolve``);
nothing after
that looks at the request's strings again.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

Mode = Literal["accelerated", "realtime"]


@dataclass(frozen=True)
class RunRequest:
    """Everything that defines a run (the CLI's `xilbench run` options)."""

    config: str
    """Configuration name (A1..B3 or a user's)."""
    cycle: str = "wltc-class3b"
    """Cycle name (``wltc-class1`` ... ``wltc-class3b``) or a CSV path."""
    duration_s: float | None = None
    """Simulated seconds to run; ``None`` is the whole cycle."""
    mode: Mode = "accelerated"
    preset: str = "default"
    """Preset name (``default``, ``paper``) or a TOML path."""
    runs_dir: Path = Path("runs")
    seed: int = 0
    rrd: Path | None = None
    """Extra copy of the recording; the run folder always gets ``recording.rrd``."""
    viewer: str | None = None
    """Rerun viewer URL to stream to live, or ``None``."""
    config_file: Path | None = None
    """A user's configurations file (adds to / overrides the shipped A1..B3)."""
    options: dict[str, str] = field(default_factory=dict)
    """Configuration-specific options (remote endpoint, CAN interface, ...; see
    ``link.plan.options``)."""
    can_interface: str | None = None
    """B1–B3: the bench's python-can interface (``--can-interface``); None: embedded bench."""
    can_channel: str | None = None
    can_bitrate: int | None = None
    """[bit/s]"""
    fmus: dict[str, Path] = field(default_factory=dict)
    """FMUs by role (``I``, ``II``, ``drivetrain``): their mapping files (``--fmu``)."""
    compensation: str = "none"
    """Delay compensation at the coupling point (``link.emulation.compensation``): none, hold,
    predictor[:WINDOW_S] or model."""
