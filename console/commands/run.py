"""`xilbench run CONFIG`: one headless run; the last stdout line is the run folder."""

from __future__ import annotations

import argparse
import gc
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from console.commands.run_options import (
    COMPENSATION_HELP,
    add_transport_option,
    parse_options,
    with_transport,
)
from sim.errors import ConfigError, RunAbortedError

if TYPE_CHECKING:  # the run's own modules load in main(): `xilbench --help` stays fast
    from link.run import SampleBatch, StopRequest


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("run", help="run one test configuration headless")
    p.add_argument("config", help="configuration name, e.g. A1 (see 'xilbench configs')")
    p.add_argument("--cycle", default="wltc-class3b", help="cycle name or a time_s,speed_kmh CSV")
    p.add_argument("--duration", type=float, help="simulated seconds (default: the whole cycle)")
    p.add_argument(
        "--mode",
        choices=("accelerated", "realtime"),
        help="default: accelerated; real time for configurations with the MiniHiL bench (B1-B3)",
    )
    p.add_argument("--preset", default="default", help="preset name (default, paper) or a TOML")
    p.add_argument("--runs-dir", type=Path, default=Path("runs"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--compensation", default="none", metavar="KIND", help=COMPENSATION_HELP)
    p.add_argument("--rrd", type=Path, help="also write the recording to this file")
    p.add_argument("--viewer", default="none", help="Rerun viewer URL to stream to, or 'none'")
    p.add_argument("--configs-file", type=Path, help="a TOML file with more configurations")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_transport_option(p)
    p.add_argument(
        "--fmu",
        action="append",
        default=[],
        metavar="ROLE=MAPPING.toml",
        help="run an FMU as ROLE (I, II or drivetrain), bound by a mapping file (repeatable)",
    )
    p.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="configuration option, e.g. endpoint=tls/siteb:7447 (a remote node), "
        "tls_root_ca=ca.pem, remote=II, appear_timeout_s=120",
    )
    from link.node.args import add_can_options

    add_can_options(p, "the MiniHiL bench of B1-B3 (maps to --option can_interface=... etc.)")
    p.set_defaults(func=main)


class ProgressBar:
    """A one-line progress bar on stderr (only on a terminal); warnings are printed above it."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.duration = 0.0
        self.t0 = time.monotonic()

    def on_start(self, run_id: str, run_dir: Path, duration_s: float) -> None:
        self.duration = duration_s
        self.t0 = time.monotonic()

    def on_link(self, batch: SampleBatch) -> None:
        pass  # the bar follows the signals' time

    def on_samples(self, batch: SampleBatch) -> None:
        if not self.enabled or self.duration <= 0:
            return
        t = float(batch.time_s[-1])
        frac = t / self.duration
        wall = time.monotonic() - self.t0
        bar = "#" * int(frac * 30)
        rtf = t / wall if wall > 0 else 0.0
        sys.stderr.write(f"\r[{bar:<30}] {frac:6.1%}  {t:7.1f} s  {rtf:6.0f}x real time")
        sys.stderr.flush()

    def on_event(self, level: Literal["info", "warning", "error"], text: str) -> None:
        if level != "info" and self.enabled:
            sys.stderr.write(f"\r\033[K{level}: {text}\n")

    def on_finish(self, status: str, reason: str | None) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def main(args: argparse.Namespace) -> int:
    # The run's modules (numba, pandas, pyarrow, rerun: some 1,500) stay until exit; the
    # cycle collector walking them again and again while they load, and on every full
    # collection afterwards, cost about half a second of a run. They are frozen instead.
    gc.disable()
    try:
        from console.rerun.recorder import recorder_for
        from link.run import FanOut, RunRequest, StopRequest, execute_run
    finally:
        gc.enable()
    gc.freeze()

    from link.plan.fmus import parse_fmu_options

    if args.duration is not None and args.duration <= 0:
        raise ConfigError(f"--duration must be positive, got {args.duration:g}")
    viewer = None if args.viewer in ("", "none") else args.viewer
    options = with_transport(parse_options(args.option), args.transport)
    mode = args.mode
    if mode is None:
        from link.plan.configs import get_configuration
        from link.plan.runnable import default_mode

        mode = default_mode(get_configuration(args.config, args.configs_file))
    request = RunRequest(
        config=args.config,
        cycle=args.cycle,
        duration_s=args.duration,
        mode=mode,
        preset=args.preset,
        runs_dir=args.runs_dir,
        seed=args.seed,
        rrd=args.rrd,
        viewer=viewer,
        config_file=args.configs_file,
        options=options,
        can_interface=args.can_interface,
        can_channel=args.can_channel,
        can_bitrate=args.can_bitrate,
        compensation=args.compensation,
        fmus=parse_fmu_options(args.fmu, "xilbench run"),
    )
    progress = ProgressBar(enabled=sys.stderr.isatty() and not args.quiet)
    # recording.rrd (and a viewer), with the group's baseline beside the run if one is marked
    observer = FanOut(recorder_for(request), progress)
    stop = StopRequest()
    restore = _stop_on_ctrl_c(stop)
    try:
        path = execute_run(request, observer, stop)
    except RunAbortedError as err:
        if err.run_dir is not None:
            print(err.run_dir)
        raise
    finally:
        restore()
    print(path)
    return 0


def _stop_on_ctrl_c(stop: StopRequest) -> Callable[[], None]:
    """First Ctrl-C: an orderly stop (the run is kept as aborted; a bench goes to zero torque);
    a second one (a second later) interrupts at once. Returns what puts the old handler back."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    old = signal.getsignal(signal.SIGINT)

    first: list[float] = []

    def on_sigint(signum: int, frame: object) -> None:
        # `uv run` passes the terminal's SIGINT on to its child, which then gets it twice
        # within milliseconds: a second Ctrl-C counts from a second after the first.
        if first and time.monotonic() - first[0] > 1.0:
            raise KeyboardInterrupt
        if first:
            return
        first.append(time.monotonic())
        print("\nxilbench: stopping the run (Ctrl-C again to interrupt)", file=sys.stderr)
        stop.request("interrupted by Ctrl-C")

    def restore() -> None:
        signal.signal(signal.SIGINT, old)

    signal.signal(signal.SIGINT, on_sigint)
    return restore
