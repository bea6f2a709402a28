"""Run control in the console: start, stop, abort, markers, and quitting while a run goes.

Runs happen only in a worker thread through ``link.run.execute_run``; their data comes back as
``RunUpdated`` messages that the handler drains from the ``TuiObserver`` (a few per second), so
the UI never blocks and never touches Zenoh or CAN itself. Leaving the console never leaves a
run behind: ``q`` or Ctrl-C during a run asks, then stops it in order — the nodes close the
bench (zero torque, enable off), the run is committed as stopped — and quits when it has.
"""

from __future__ import annotations

import gc
import threading
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from textual import work
from textual.notifications import SeverityLevel

from console.tui.live_link import LogLine
from console.tui.live_pane import Plot
from console.tui.messages import RunFinished, RunStarted, RunUpdated
from console.tui.observer import TuiObserver
from console.tui.run_stop import RunStopping
from console.tui.setup_pane import refusal
from sim.errors import RunAbortedError, XilbenchError

if TYPE_CHECKING:
    from console.overlay import Baseline
    from console.viewer import ViewerServer
    from link.run import RunObserver, RunRequest, StopRequest

RunFn = Callable[["RunRequest", "RunObserver | None", "threading.Event | None"], Path]
RecorderFactory = Callable[["RunRequest"], "RunObserver | None"]

SERVE = "serve"
"""The viewer option that serves a web viewer on 127.0.0.1 for the console's lifetime."""
ACCELERATED_UPDATE_S = 0.5
"""Accelerated runs: readouts at most twice a second (in real time ``update_interval_s``)."""
ACCELERATED_PLOT_SHARE = 0.05
"""An accelerated run's plots are redrawn no more often than keeps their drawing to this share
of the wall time: a redraw of six plots takes ~0.1 s of the interpreter the run needs."""
FIRST_PLOT_COST_S = 0.1
"""What a redraw of the plots is taken to cost until one has been measured: the console's
first accelerated run (often over in about a second) then redraws no sooner than 2 s in."""


def default_recorder(request: RunRequest) -> RunObserver | None:
    """The Rerun recorder: the run's ``recording.rrd`` and, if asked, a live viewer."""
    from console.rerun.recorder import recorder_for

    return recorder_for(request)


def default_run(
    request: RunRequest, observer: RunObserver | None, stop: threading.Event | None
) -> Path:
    from link.run import execute_run  # loaded on the first run, not before the first screen

    return execute_run(request, observer, stop)


def plain_error(err: BaseException) -> str:
    """An unexpected exception in words an operator can act on (never a bare traceback line)."""
    text = str(err).strip() or "no details"
    return f"an internal error stopped it ({text}); the run folder keeps what was recorded"


def _motors(preset: str) -> int:
    """The preset's in-wheel motors (the torque plot shows one motor's share of the demand);
    1 for a preset that does not load: the run itself then fails, saying why."""
    from sim.presets import load_preset

    try:
        return load_preset(preset).motor.n_motors
    except XilbenchError:
        return 1


class RunControl(RunStopping):
    """The run-control part of the console (a base of ``XilbenchApp``)."""

    run_fn: RunFn
    recorder_factory: RecorderFactory
    update_interval_s: float
    plot_interval_s: float | None

    def init_run_control(self) -> None:
        self.observer: TuiObserver | None = None
        self.recorder: RunObserver | None = None
        self.stop_event: StopRequest | None = None
        self.viewer_server: ViewerServer | None = None
        self.last_run: str | None = None
        """Run id of the run that finished last (the default for Compare)."""
        self.display_lags: list[float] = []
        """Seconds from a batch reaching the observer to the screen showing it (benchmark)."""
        self.quit_after_run = False
        self._run_thread: threading.Thread | None = None
        self._last_plot = -float("inf")
        self._plot_mark = Plot.build_s
        self._plot_cost = FIRST_PLOT_COST_S
        """CPU seconds the last redraw of the plots took (``Plot.build_s``)."""
        self._held_lines: list[LogLine] = []
        self._markers = 0

    # -- start ----------------------------------------------------------------------------
    def action_start(self) -> None:
        """Check the form at once; if it holds, show the Live tab "starting" before the
        slow part (the models' modules, the preset, the recorder: seconds on a first run),
        so that `s` answers within a frame."""
        if self.model.active:
            self.notify("a run is already going: stop it first (t)", severity="warning")
            return
        pane = self.setup_pane
        cfg = pane.selected
        if cfg is None or pane.problems() or refusal(cfg, pane.mode) is not None:
            self._prepare_request()  # it says why (a notice), and nothing starts
            return
        direct = cfg.coupling == "direct"
        nodes = {"I+II": "in-process"} if direct else {}
        self.model.begin(cfg.name, pane.mode, nodes, networked=not direct)
        self.model.stage = "checking the options, loading the models"
        self.live_pane.clear()
        self.action_tab("live")
        self.live_pane.show(self.model, [])
        self._start_ticks()
        self.call_after_refresh(self._start_prepared)

    def _start_prepared(self) -> None:
        prepared = self._prepare_request()
        if prepared is None:  # (a preset file that does not load): back to Setup, as it was
            self.model.state = "idle"
            self.action_tab("setup")
            self.refresh_bindings()
            return
        request, recorder = prepared
        cfg = self.configs[request.config]
        nodes = {"I+II": "in-process"} if cfg.coupling == "direct" else {}
        from console.overlay import load_baseline

        baseline, baseline_note = load_baseline(
            self.runs_dir, cfg, request.cycle, request.duration_s
        )
        since = self.model.started_at
        self.model.begin(
            request.config,
            request.mode,
            nodes,
            networked=cfg.coupling != "direct",
            bench=cfg.drivetrain == "bench",
            baseline=baseline,
            compensation=request.compensation,
            motors=_motors(request.preset),
        )
        self.model.started_at = since  # the wall time counts from `s`
        self.model.stage = "nodes starting" if cfg.coupling != "direct" else "compiling models"
        # In real time the screen follows within a quarter second; an accelerated run's
        # numbers change faster than anyone reads them, and each update costs the run.
        interval = self.update_interval_s
        if not self.paced(request.mode):
            interval = max(interval, ACCELERATED_UPDATE_S)
        self.observer = TuiObserver(self.post_message, interval, self.clock)
        self.recorder = recorder
        from link.run import FanOut, StopRequest

        self.stop_event = StopRequest()
        self._last_plot = self.clock()  # (again when the run has started: on_run_started)
        self._held_lines = []
        self._markers = 0
        self.live_pane.show(self.model, self._start_lines(request, baseline, baseline_note))
        self.refresh_bindings()
        observers = [self.observer] if recorder is None else [self.observer, recorder]
        # Start the run once the Live tab is on screen: its first layout and paint then do
        # not compete with the run's first seconds.
        self.call_after_refresh(self._run, request, FanOut(*observers), self.stop_event)

    def _prepare_request(self) -> tuple[RunRequest, RunObserver | None] | None:
        """The Setup pane's request and its recorder, or None after telling the operator why
        not (nothing is written then)."""
        try:
            request = self.setup_pane.request()
            if request.viewer == SERVE:
                request = replace(request, viewer=self._served_viewer().grpc_url)
            return request, self.recorder_factory(request)
        except XilbenchError as err:
            self.notify(str(err), title="Cannot start", severity="error", timeout=10)
        except Exception as err:  # a bug; the operator still gets words, and nothing is written
            self.notify(
                f"the run was not started: {str(err).strip() or type(err).__name__}",
                title="Cannot start",
                severity="error",
                timeout=10,
            )
        return None

    def _start_lines(
        self, request: RunRequest, baseline: Baseline | None, baseline_note: str
    ) -> list[LogLine]:
        """The event log's first lines: what starts, its baseline, where it streams."""
        odd_length = baseline is not None and bool(baseline.span_note)
        lines = [
            LogLine("info", f"starting {request.config} ({request.mode})", 0.0),
            LogLine("warning" if odd_length else "info", baseline_note, 0.0),
        ]
        if self.viewer_server is not None and request.viewer == self.viewer_server.grpc_url:
            lines.append(LogLine("info", f"Rerun web viewer: {self.viewer_server.web_url}", 0.0))
        elif request.viewer:
            lines.append(LogLine("info", f"streaming to Rerun viewer {request.viewer}", 0.0))
        return lines

    def _served_viewer(self) -> ViewerServer:
        """The loopback web viewer, started on first use and stopped when the console exits."""
        if self.viewer_server is None:
            from console.viewer import ViewerServer

            self.viewer_server = ViewerServer().start()
        return self.viewer_server

    @work(thread=True, exit_on_error=False, group="run")
    def _run(self, request: RunRequest, observer: RunObserver, stop: threading.Event) -> None:
        """The worker thread: one ``execute_run``; every outcome becomes a ``RunFinished``."""
        self._run_thread = threading.current_thread()
        # The console's objects (Textual's, and numba's, pandas', rerun's modules) stay while
        # the run goes; a full collection walking them took 0.1-0.2 s of the interpreter the
        # run needs. They are frozen for the run and handed back to the collector after it.
        gc.freeze()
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
            text = plain_error(err)
            self.post_message(RunFinished("failed", text, error=text))
            return
        finally:
            gc.unfreeze()
        try:
            from store import load_run

            meta = load_run(path).meta
            status, reason = str(meta.get("status", "?")), meta.get("reason")
        except XilbenchError as err:
            meta, status, reason = {}, "failed", str(err)
        self.post_message(RunFinished(status, reason, path=path, meta=meta))

    def paced(self, mode: str) -> bool:
        """Whether a run in ``mode`` goes at the wall clock's pace (its screen then follows
        within ``update_interval_s``), or as fast as it can (accelerated)."""
        return mode == "realtime"

    # -- messages from the run thread -----------------------------------------------------
    def on_run_started(self, message: RunStarted) -> None:
        self.model.started(message.run_id, message.run_dir, message.duration_s)
        # No plot before the first interval of the run itself (its set-up, a first compile,
        # may take seconds): drawing six plots takes the interpreter from a run that may last
        # a second, and at its start there is nothing to draw yet.
        self._last_plot = self.clock()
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
        # Plots cost the most to draw: twice a second in real time; when accelerated (where
        # every redraw takes the interpreter from the run) at most once a second, and no more
        # often than keeps their drawing to ACCELERATED_PLOT_SHARE of the time.
        paced = self.paced(self.model.mode)
        every = self.plot_interval_s or (0.5 if paced else 1.0)
        if not paced and self.plot_interval_s is None:
            every = max(every, self._plot_cost / ACCELERATED_PLOT_SHARE)
        plots = now - self._last_plot >= every or not self.model.active
        if plots:
            self._last_plot = now
            self._plot_cost, self._plot_mark = Plot.build_s - self._plot_mark, Plot.build_s
        # A new log line lays the whole screen out again (~25 ms): an accelerated run's info
        # lines wait for the next redraw of the plots, which lays it out anyway.
        lines, self._held_lines = self._held_lines + lines, []
        if not plots and not paced and all(ln.level == "info" for ln in lines):
            lines, self._held_lines = [], lines
        self.live_pane.show(self.model, lines, plots=plots)
        if drained.newest_arrival is not None:
            self.display_lags.append(self.clock() - drained.newest_arrival)

    def _start_ticks(self) -> None:
        """While a run starts nothing arrives for seconds: its clock and stage go on."""

        def tick() -> None:
            if self.model.state != "starting" and (self.model.samples or not self.model.active):
                timer.stop()
                return
            self.live_pane.show(self.model, [], plots=False)

        timer = self.set_interval(0.5, tick)

    def on_run_finished(self, message: RunFinished) -> None:
        self._refresh_live([])
        self.model.finished(message.status, message.reason)
        self.model.link_summary(message.meta.get("link"))
        self.model.health_summary(message.meta.get("health"))
        lines, self._held_lines = self._held_lines, []  # the run itself logs how it ended
        if message.error:
            lines.append(LogLine("error", message.error, self.model.sim_time_s))
            self.notify(message.error, title="Run failed", severity="error", timeout=10)
        else:
            self.last_run = self.model.run_id
            sev: SeverityLevel = "information" if self.model.state == "complete" else "warning"
            self.notify(f"run {self.model.run_id} {self.model.state}", title="Run", severity=sev)
        self._last_plot = -float("inf")
        self.live_pane.show(self.model, lines)
        self.runs_pane.reload(select=self.last_run)
        self.refresh_bindings()
        if self.quit_after_run:
            self.exit()
