"""Which configurations this build can run, and why not (said plainly in `configs` and the TUI)."""

from __future__ import annotations

from link.configs import TestConfiguration


def runnable_reason(cfg: TestConfiguration) -> str | None:
    """``None`` if ``cfg`` can run with this build, else a short reason."""
    return None


def default_mode(cfg: TestConfiguration) -> str:
    """The mode a run of ``cfg`` takes when none is asked for: a bench only runs in real time."""
    return "realtime" if cfg.drivetrain == "bench" else "accelerated"


def mode_error(cfg: TestConfiguration, mode: str) -> str | None:
    """Why ``cfg`` cannot run in ``mode`` (``None``: it can)."""
    if cfg.drivetrain == "bench" and mode != "realtime":
        return (
            f"configuration {cfg.name} has the MiniHiL bench in the loop, which runs in real "
            f"time only (a bench cannot be accelerated): use --mode realtime (the default for "
            f"bench configurations)"
        )
    return None
