"""Stopping a run from the console: stop in order, abort, quit (asking first while a run goes),
and the operator's markers into the recording (a base of ``RunControl``)."""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING

from console.tui.base import ConsoleBase
from console.tui.dialogs import ConfirmScreen, MarkerScreen
from console.tui.live_link import LogLine

if TYPE_CHECKING:
    from console.viewer import ViewerServer
    from link.run import RunObserver, StopRequest

QUIT_REASON = "stopped by operator (console closed)"
STOP_WAIT_S = 60.0
"""How long closing the console waits for a run's orderly stop before it gives up on it."""


class RunStopping(ConsoleBase):
    """Stop, abort, quit and markers; the run's state is ``RunControl``'s."""

    stop_event: StopRequest | None
    recorder: RunObserver | None
    viewer_server: ViewerServer | None
    quit_after_run: bool
    _run_thread: threading.Thread | None
    _held_lines: list[LogLine]
    _markers: int

    # -- stop, abort, quit ----------------------------------------------------------------
    def action_stop(self) -> None:
        if not self.model.active or self.stop_event is None:
            self.notify("no run is going", severity="warning")
            return
        self._request_stop("stopped by operator", "info", "stop requested by operator")

    def _request_stop(self, reason: str, level: str, text: str) -> None:
        assert self.stop_event is not None
        if self.model.state != "stopping":
            self.model.state = "stopping"
            self._operator_event(level, text)
        self.stop_event.request(reason)
        self.live_pane.show(self.model, [], plots=False)

    def action_abort(self) -> None:
        if not self.model.active:
            self.notify("no run is going", severity="warning")
            return

        def answered(yes: bool | None) -> None:
            if yes and self.stop_event is not None and self.model.active:
                self._request_stop("aborted by operator", "error", "run aborted by operator")

        self.push_screen(ConfirmScreen("Abort the run now? Its data so far is kept."), answered)

    def action_quit_console(self) -> None:
        """``q`` / Ctrl-C: quit at once when idle; during a run ask, stop in order, then quit."""
        if isinstance(self.screen, ConfirmScreen):
            return
        if not self.model.active:
            self.exit()
            return
        if self.quit_after_run:
            self.notify("stopping the run; the console closes when it has stopped")
            return

        def answered(yes: bool | None) -> None:
            if yes and self.stop_event is not None and self.model.active:
                self.quit_after_run = True
                self._request_stop(QUIT_REASON, "info", "console closing: stopping the run")
                self.notify("stopping the run in order; the console closes when it has stopped")

        self.push_screen(
            ConfirmScreen(
                "A run is going. Stop it in order (bench to zero torque, data kept) and quit?"
            ),
            answered,
        )

    def on_unmount(self) -> None:
        # However the console ends, a run it started does not run on without it.
        if self.model.active and self.stop_event is not None:
            self.stop_event.request(QUIT_REASON)
            if self._run_thread is not None and self._run_thread is not threading.current_thread():
                self._run_thread.join(STOP_WAIT_S)
        if self.viewer_server is not None:
            self.viewer_server.stop()
            self.viewer_server = None

    # -- markers --------------------------------------------------------------------------
    def action_marker(self) -> None:
        if not self.model.active:
            self.notify("markers go into a running run's recording", severity="warning")
            return
        at = self.model.sim_time_s  # where the operator pressed m, not where the text ends

        def answered(text: str | None) -> None:
            if text is None:
                return
            self._markers += 1
            label = f"operator marker {self._markers}" + (f": {text}" if text else "")
            self._operator_event("info", label, at)

        self.push_screen(MarkerScreen(at), answered)

    def _operator_event(self, level: str, text: str, at: float | None = None) -> None:
        """Into the log pane and, at the current sim time, into the Rerun recording."""
        t = self.model.sim_time_s if at is None else at
        mark = getattr(self.recorder, "mark", None)
        if mark is not None:
            mark(level, text, t)
        lines, self._held_lines = [*self._held_lines, LogLine(level, text, t)], []
        self.live_pane.show(self.model, lines, plots=False)
