"""Which configurations this build can run, and why not (said plainly in `configs` and the TUI)."""

from __future__ import annotations

from link.plan.configs import TestConfiguration


def runnable_reason(cfg: TestConfiguration) -> str | None:
    """``None`` if ``cfg`` can run with this build, else a short reason."""
    return None


def default_mode(cfg: TestConfiguration) -> str:
    """The mode a run of ``cfg`` takes when none is asked for: a bench configuration runs in
    real time (the bench on the wall clock, as in the lab); ``--mode accelerated`` runs the
    software bench in lock step (virtual time)."""
    return "realtime" if cfg.drivetrain == "bench" else "accelerated"


def mode_error(cfg: TestConfiguration, mode: str) -> str | None:
    """Why ``cfg`` cannot run in ``mode`` (``None``: it can). Every configuration runs in both
    modes; a bench configuration with a CAN adapter in real time only (``link.plan.runplan.resolve``
    says so, it knows the adapter)."""
    return None
