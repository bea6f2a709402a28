"""Which configurations this build can run, and why not (said plainly in `configs` and the TUI)."""

from __future__ import annotations

from link.configs import TestConfiguration


def runnable_reason(cfg: TestConfiguration) -> str | None:
    """``None`` if ``cfg`` can run with this build, else a short reason."""
    if cfg.drivetrain == "bench":
        return "not yet: needs the MiniHiL bench (issue 4)"
    return None
