"""Which configurations this build can run, and why not (said plainly in `configs` and the TUI)."""

from __future__ import annotations

from link.configs import TestConfiguration


def runnable_reason(cfg: TestConfiguration) -> str | None:
    """``None`` if ``cfg`` can run with this build, else a short reason."""
    if cfg.coupling == "network":
        return "not yet: needs the Zenoh link (issue 3)"
    if cfg.drivetrain == "bench":
        return "not yet: needs the MiniHiL bench (issue 4)"
    return None
