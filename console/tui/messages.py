"""Messages from a run's worker thread to the App (posted by ``TuiObserver``)."""

from __future__ import annotations

from pathlib import Path

from textual.message import Message


class RunStarted(Message):
    def __init__(self, run_id: str, run_dir: Path, duration_s: float) -> None:
        super().__init__()
        self.run_id = run_id
        self.run_dir = run_dir
        self.duration_s = duration_s


class RunUpdated(Message):
    """New samples or events wait in the observer; the handler drains them.

    It carries no data, so a newer one may replace an unhandled older one without losing
    anything: at most one is ever queued, however fast the run produces samples.
    """

    def can_replace(self, message: Message) -> bool:
        return isinstance(message, RunUpdated)


class RunFinished(Message):
    """The run thread is done: ``path`` is the committed run folder, or ``error`` says why not."""

    def __init__(
        self,
        status: str,
        reason: str | None,
        path: Path | None = None,
        error: str | None = None,
        meta: dict[str, object] | None = None,
    ) -> None:
        super().__init__()
        self.meta = meta or {}
        """The committed run's run.json (link and health summaries over the whole run)."""
        self.status = status
        self.reason = reason
        self.path = path
        self.error = error
