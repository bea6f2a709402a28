"""The xilbench console: the App composes three tabs (Setup, Live, Runs) and routes actions.

Runs happen only in a worker thread through ``link.run.execute_run``; their data comes back as
``RunUpdated`` messages that the handler drains from the ``TuiObserver`` (a few per second), so
the UI never blocks and never touches Zenoh or CAN itself.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

from textual import work
from textual.app import App, ComposeResult
from textual.binding import Binding, BindingType
from textual.notifications import SeverityLevel
from textual.widgets import Footer, Header, TabbedContent, TabPane

from console.baselines import set_baseline
from console.tui.dialogs import ConfirmScreen, HelpScreen
from console.tui.live import LiveModel, LogLine
from console.tui.live_pane import LivePane
from console.tui.messages import RunFinished, RunStarted, RunUpdated
from console.tui.observer import TuiObserver
from console.tui.runs_pane import RunsPane
from console.tui.setup_pane import SetupPane
from link.configs import load_configurations
from sim.errors import RunAbortedError, XilbenchError

if TYPE_CHECKING:
    from console.viewer import ViewerServer
    from link.run import RunObserver, RunRequest, StopRequest

    RunFn = Callable[[RunRequest, RunObserver | None, threading.Event | None], Path]
    RecorderFactory = Callable[[RunRequest], RunObserver | None]

SERVE = "serve"
"""The viewer option that serves a web viewer on 127.0.0.1 for the console's lifetime."""


def default_recorder(request: RunRequest) -> RunObserver | None:
    """The Rerun recorder: the run's ``recording.rrd`` and, if asked, a live viewer."""
    from console.recording import recorder_for

    return recorder_for(request)


def default_run(
    request: RunRequest, observer: RunObserver | None, stop: threading.Event | None
) -> Path:
    from link.run import execute_run  # loaded on the first run, not before the first screen

    return execute_run(request, observer, stop)


class XilbenchApp(App[None]):
    CSS_PATH = Path(__file__).with_name("console.tcss")  # absolute: subclasses live elsewhere
    TITLE = "xilbench"
    SUB_TITLE = "distributed XiL console"
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("s", "start", "Start"),
        Binding("t", "stop", "Stop"),
        Binding("a", "abort", "Abort"),
        Binding("m", "marker", "Marker"),
        Binding("b", "baseline", "Baseline"),
        Binding("c", "compare", "Compare"),
        Binding("e", "export", "Export", show=False),
        Binding("r", "reload", "Reload", show=False),
        Binding("1", "tab('setup')", "Setup", show=False),
        Binding("2", "tab('live')", "Live", show=False),
        Binding("3", "tab('runs')", "Runs", show=False),
        Binding("escape", "leave_field", "Leave field", show=False),
        Binding("question_mark", "help", "Help"),
        Binding("q", "quit", "Quit"),
    ]

    def __init__(
        self,
        *,
        runs_dir: Path = Path("runs"),
        config_file: Path | None = None,
        run_fn: RunFn = default_run,
        recorder_factory: RecorderFactory = default_recorder,
        update_interval_s: float = 0.25,
        plot_interval_s: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        super().__init__()
        self.runs_dir = Path(runs_dir)
        self.configs = load_configurations(config_file)
        self.run_fn = run_fn
        self.recorder_factory = recorder_factory
        self.update_interval_s = update_interval_s
        self.plot_interval_s = plot_interval_s
        self.clock = clock
        self.model = LiveModel(clock=clock)
        self.observer: TuiObserver | None = None
        self.recorder: RunObserver | None = None
        self.stop_event: StopRequest | None = None
        self.viewer_server: ViewerServer | None = None
        self.last_run: str | None = None
        """Run id of the run that finished last (the default for Compare)."""
        self.display_lags: list[float] = []
        """Seconds from a batch reaching the observer to the screen showing it (benchmark)."""
        self._last_plot = -float("inf")
        self._markers = 0

    def compose(self) -> ComposeResult:
        yield Header()
        with TabbedContent(initial="setup"):
            with TabPane("1 Setup", id="setup"):
                yield SetupPane(self.configs, self.runs_dir, id="setup-pane")
            with TabPane("2 Live", id="live"):
                yield LivePane(id="live-pane")
            with TabPane("3 Runs", id="runs"):
                yield RunsPane(self.runs_dir, id="runs-pane")
        yield Footer()

    def on_mount(self) -> None:
        self.query_one("#configs").focus()

    @property
    def setup_pane(self) -> SetupPane:
        return self.query_one(SetupPane)

    @property
    def live_pane(self) -> LivePane:
        return self.query_one(LivePane)

    @property
    def runs_pane(self) -> RunsPane:
        return self.query_one(RunsPane)

    FOCUS_IN_TAB: ClassVar[dict[str, str]] = {
        "setup": "#configs",
        "live": "#log",
        "runs": "#runs-table",
    }

    def action_tab(self, name: str) -> None:
        # Move focus with the tab: a focused widget left behind on a hidden pane would pull
        # the tabs back to its own pane.
        self.query_one(TabbedContent).active = name
        self.query_one(self.FOCUS_IN_TAB[name]).focus()

    def action_leave_field(self) -> None:
        """Escape (or Enter in a field) hands the keys back to the tab's table."""
        self.query_one(self.FOCUS_IN_TAB[self.query_one(TabbedContent).active]).focus()

    def on_input_submitted(self) -> None:
        self.action_leave_field()

    def action_help(self) -> None:
        self.push_screen(HelpScreen())

    # -- run control ----------------------------------------------------------------------
    def action_start(self) -> None:
        if self.model.active:
            self.notify("a run is already going: stop it first (t)", severity="warning")
            return
        try:
            request = self.setup_pane.request()
            if request.viewer == SERVE:
                request = replace(request, viewer=self._served_viewer().grpc_url)
            recorder = self.recorder_factory(request)
        except XilbenchError as err:
            self.notify(str(err), title="Cannot start", severity="error")
            return
        cfg = self.configs[request.config]
        nodes = {"I+II": "in-process"} if cfg.coupling == "direct" else {}
        self.model.begin(request.config, request.mode, nodes, networked=cfg.coupling != "direct")
        self.live_pane.clear()
        self.observer = TuiObserver(self.post_message, self.update_interval_s, self.clock)
        self.recorder = recorder
        from link.run import StopRequest

        self.stop_event = StopRequest()
        self._last_plot = -float("inf")
        self.action_tab("live")
        lines = [LogLine("info", f"starting {request.config}", 0.0)]
        if self.viewer_server is not None and request.viewer == self.viewer_server.grpc_url:
            lines.append(LogLine("info", f"Rerun web viewer: {self.viewer_server.web_url}", 0.0))
        elif request.viewer:
            lines.append(LogLine("info", f"streaming to Rerun viewer {request.viewer}", 0.0))
        self.live_pane.show(self.model, lines)
        observers = [self.observer] if recorder is None else [self.observer, recorder]
        from link.run import FanOut

        self._run(request, FanOut(*observers), self.stop_event)

    def _served_viewer(self) -> ViewerServer:
        """The loopback web viewer, started on first use and stopped when the console exits."""
        if self.viewer_server is None:
            from console.viewer import ViewerServer

            self.viewer_server = ViewerServer().start()
        return self.viewer_server

    def on_unmount(self) -> None:
        if self.viewer_server is not None:
            self.viewer_server.stop()
            self.viewer_server = None

    @work(thread=True, exit_on_error=False, group="run")
    def _run(self, request: RunRequest, observer: RunObserver, stop: threading.Event) -> None:
        """The worker thread: one ``execute_run``; every outcome becomes a ``RunFinished``."""
        try:
            path = self.run_fn(request, observer, stop)
        except RunAbortedError as err:
            if err.run_dir is None:
                self.post_message(RunFinished("failed", str(err), error=str(err)))
                return
            path = Path(str(err.run_dir))
        except XilbenchError as err:
            self.post_message(RunFinished("failed", str(err), error=str(err)))
            return
        except Exception as err:  # a bug, but the operator gets a message, not a dead console
            text = f"{type(err).__name__}: {err}"
            self.post_message(RunFinished("failed", text, error=text))
            return
        try:
            from store import load_run

            meta = load_run(path).meta
            status, reason = str(meta.get("status", "?")), meta.get("reason")
        except XilbenchError as err:
            meta, status, reason = {}, "failed", str(err)
        self.post_message(RunFinished(status, reason, path=path, meta=meta))

    def action_stop(self) -> None:
        if not self.model.active or self.stop_event is None:
            self.notify("no run is going", severity="warning")
            return
        self.model.state = "stopping"
        self._operator_event("info", "stop requested by operator")
        self.stop_event.request("stopped by operator")

    def action_abort(self) -> None:
        if not self.model.active:
            self.notify("no run is going", severity="warning")
            return

        def answered(yes: bool | None) -> None:
            if yes and self.stop_event is not None and self.model.active:
                self.model.state = "stopping"
                self._operator_event("error", "run aborted by operator")
                self.stop_event.request("aborted by operator")

        self.push_screen(ConfirmScreen("Abort the run now? Its data so far is kept."), answered)

    def action_marker(self) -> None:
        if not self.model.active:
            self.notify("markers go into a running run's recording", severity="warning")
            return
        self._markers += 1
        self._operator_event("info", f"operator marker {self._markers}")

    def _operator_event(self, level: str, text: str) -> None:
        """Into the log pane and, at the current sim time, into the Rerun recording."""
        t = self.model.sim_time_s
        mark = getattr(self.recorder, "mark", None)
        if mark is not None:
            mark(level, text, t)
        self.live_pane.show(self.model, [LogLine(level, text, t)], plots=False)

    # -- messages from the run thread -----------------------------------------------------
    def on_run_started(self, message: RunStarted) -> None:
        self.model.started(message.run_id, message.run_dir, message.duration_s)
        self._refresh_live([LogLine("info", f"run {message.run_id} started", 0.0)])

    def on_run_updated(self, _message: RunUpdated) -> None:
        self._refresh_live([])

    def _refresh_live(self, extra: list[LogLine]) -> None:
        if self.observer is None:
            return
        drained = self.observer.drain()
        lines = extra + self.model.ingest(drained.batches, drained.events)  # type: ignore[arg-type]
        lines += self.model.ingest_link(drained.link)
        now = self.clock()
        # Plots cost the most to draw: twice a second in real time, once when accelerated
        # (where every redraw takes the interpreter from the run thread).
        every = self.plot_interval_s or (0.5 if self.model.mode == "realtime" else 1.0)
        plots = now - self._last_plot >= every or not self.model.active
        if plots:
            self._last_plot = now
        self.live_pane.show(self.model, lines, plots=plots)
        if drained.newest_arrival is not None:
            self.display_lags.append(self.clock() - drained.newest_arrival)

    def on_run_finished(self, message: RunFinished) -> None:
        self._refresh_live([])
        self.model.finished(message.status, message.reason)
        self.model.link_summary(message.meta.get("link"))
        self.model.health_summary(message.meta.get("health"))
        lines = []  # the run itself logs how it ended
        if message.error:
            lines = [LogLine("error", message.error, self.model.sim_time_s)]
            self.notify(message.error, title="Run failed", severity="error", timeout=10)
        else:
            self.last_run = self.model.run_id
            sev: SeverityLevel = "information" if message.status == "complete" else "warning"
            self.notify(f"run {self.model.run_id} {message.status}", title="Run", severity=sev)
        self._last_plot = -float("inf")
        self.live_pane.show(self.model, lines)
        self.runs_pane.reload(select=self.last_run)

    # -- runs and baselines ---------------------------------------------------------------
    def action_reload(self) -> None:
        self.runs_pane.reload()

    def action_baseline(self) -> None:
        run = self.runs_pane.selected
        if run is None:
            self.notify("no run selected (Runs tab, 3)", severity="warning")
            return
        if run.status != "complete":
            self.notify(
                f"{run.run_id} is {run.status}: a baseline must be complete", severity="warning"
            )
            return
        try:
            set_baseline(self.runs_dir, run.group, run.run_id)
        except XilbenchError as err:
            self.notify(str(err), severity="error")
            return
        self.runs_pane.reload(select=run.run_id)
        self.notify(f"{run.run_id} is now the baseline of group {run.group}", title="Baseline")

    def action_compare(self) -> None:
        pane = self.runs_pane
        on_runs_tab = self.query_one(TabbedContent).active == "runs"
        run = (
            pane.selected
            if on_runs_tab or self.last_run is None
            else next((r for r in pane.runs if r.run_id == self.last_run), None)
        )
        if run is None:
            self.notify("no run to compare: finish a run or select one (3)", severity="warning")
            return
        base = pane.baseline_for(run)
        if base is None:
            self.notify(
                f"no baseline for group {run.group}: select a run in Runs (3) and press b",
                severity="warning",
            )
            return
        if base.run_id == run.run_id:
            self.notify(f"{run.run_id} is the baseline itself", severity="warning")
            return
        from console.tui.compare_screen import CompareScreen

        self.push_screen(CompareScreen(run.run_id, base.run_id, self.runs_dir))

    def action_export(self) -> None:
        run = self.runs_pane.selected
        if run is None:
            self.notify("no run selected (Runs tab, 3)", severity="warning")
            return
        self._export(run.run_id, self.runs_dir / "exports" / f"{run.run_id}.rrd")

    @work(thread=True, exit_on_error=False, group="export")
    def _export(self, run_id: str, path: Path) -> None:
        try:
            from console.recording import export_run
            from store import load_run

            export_run(load_run(run_id, self.runs_dir), path)
        except XilbenchError as err:
            self.call_from_thread(self.notify, str(err), title="Export", severity="error")
        else:
            self.call_from_thread(self.notify, f"recording written to {path}", title="Export")
