"""A run's status in the operator's words (the console's tables and the TUI alike)."""


def display_status(status: str, reason: str | None) -> str:
    """A run's status as the operator tells it: an aborted run that the operator (or Ctrl-C,
    or closing the console) stopped in order is *stopped*, a run cut short otherwise *aborted*."""
    if status == "aborted" and (reason or "").startswith(("stopped", "interrupted")):
        return "stopped"
    return status
