"""`xilbench study [CONFIG...] [--repeat N]`: the paper's whole study, tables and verdicts.

Runs every configuration N times (accelerated), then writes ``<out>/report/`` with
``study.md`` (Tables 9–21, Figure 18), ``study.csv``, ``study.json`` and the box plots as PNG.
The report folder appears whole or not at all; the last stdout line is ``study.md``'s path.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path
from typing import Literal

from console.commands.run_options import add_run_options
from sim.errors import ConfigError, RunAbortedError, XilbenchError


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "study",
        help="run the paper's whole study and write its tables (9–21) and verdicts",
        description="Run configurations (default: all, A1–B3) N times each in accelerated mode "
        "and write the transparency study: Markdown with the paper's Tables 9–21 and the "
        "Figure 18 summary, CSV, JSON and box plot pictures. Configurations that cannot run "
        "in this build are listed as skipped with the reason.",
    )
    p.add_argument("configs", nargs="*", metavar="CONFIG", help="configurations (default: all)")
    p.add_argument("--repeat", type=int, default=3, metavar="N", help="runs per configuration")
    add_run_options(
        p,
        "delay compensation at the coupling point for the configurations with a link delay: "
        "none, hold, predictor[:WINDOW_S], model; several, comma-separated, run each and "
        "add their deviation SD and level side by side (the tables are of the first)",
    )
    p.add_argument("--out", type=Path, default=Path("study"), metavar="DIR")
    p.add_argument("--runs-dir", type=Path, metavar="DIR", help="run folders (default DIR/runs)")
    p.add_argument("--configs-file", type=Path, help="a TOML file with more configurations")
    p.add_argument("--signals", nargs="+", metavar="SIGNAL")
    p.add_argument("--alpha", type=float, default=0.05)
    p.add_argument("--tolerance", action="append", default=[], metavar="NAME=VALUE")
    p.add_argument("--tolerances", type=Path, metavar="FILE")
    p.add_argument("--no-recording", action="store_true", help="no recording.rrd per run")
    p.set_defaults(func=main)


class _Progress:
    """One line per run on stderr; warnings of the run are passed through."""

    def __init__(self, label: str) -> None:
        self.label = label

    def on_start(self, run_id: str, run_dir: Path, duration_s: float) -> None:
        print(f"study: {self.label}: {run_id} ({duration_s:g} s)", file=sys.stderr)

    def on_link(self, batch: object) -> None:
        pass

    def on_samples(self, batch: object) -> None:
        pass

    def on_event(self, level: Literal["info", "warning", "error"], text: str) -> None:
        if level != "info":
            print(f"study: {self.label}: {level}: {text}", file=sys.stderr)

    def on_finish(self, status: str, reason: str | None) -> None:
        pass


def main(args: argparse.Namespace) -> int:
    from analysis.study import Skipped, StudyReport, build_study, with_compensations
    from analysis.tolerances import load_tolerances, parse_override, project_tolerances
    from link.compensation import parse_compensation
    from link.configs import load_configurations
    from link.run import FanOut, RunObserver, RunRequest, execute_run
    from link.runnable import runnable_reason
    from store import StoredRun, load_run

    if args.repeat < 1:
        raise ConfigError(f"--repeat must be at least 1, got {args.repeat}")
    if args.duration is not None and args.duration <= 0:
        raise ConfigError(f"--duration must be positive, got {args.duration:g}")
    if not 0 < args.alpha < 0.5:
        raise ConfigError(f"--alpha {args.alpha}: must be between 0 and 0.5")
    kinds = list(dict.fromkeys(parse_compensation(c).spec for c in args.compensation.split(",")))
    runs_dir = args.runs_dir or args.out / "runs"
    tol = load_tolerances(
        project_tolerances(runs_dir, args.tolerances),
        dict(parse_override(t) for t in args.tolerance),
    )
    known = load_configurations(args.configs_file)
    asked = list(args.configs) or list(known)
    for name in asked:
        if name not in known:
            raise ConfigError(f"unknown configuration {name!r}; known: {', '.join(known)}")
    # A configuration is judged against its criterion: run that too.
    names: list[str] = []
    for name in asked:
        crit = known[name].criterion
        if crit not in names and crit not in asked:
            print(f"study: adding {crit}, the criterion of {name}", file=sys.stderr)
            names.append(crit)
        if name not in names:
            names.append(name)

    def delayed(name: str) -> bool:
        """Has a link delay to compensate (a configuration without one runs once, plain)."""
        return known[name].coupling == "network" and known[name].link != "none"

    skipped: list[Skipped] = []
    runs: dict[tuple[str, str], list[StoredRun]] = {}
    """(configuration, compensation) → its runs."""
    for name in names:
        # Every configuration runs accelerated, B1-B3 with the software bench in lock step.
        reason = runnable_reason(known[name])
        if reason is not None:
            skipped.append(Skipped(name, reason))
            print(f"study: skipping {name}: {reason}", file=sys.stderr)
            continue
        for kind in kinds if delayed(name) else ["none"]:
            label = name if kinds == ["none"] else f"{name} ({kind})"
            for k in range(args.repeat):
                request = RunRequest(
                    config=name,
                    cycle=args.cycle,
                    duration_s=args.duration,
                    preset=args.preset,
                    runs_dir=runs_dir,
                    seed=args.seed + k,
                    config_file=args.configs_file,
                    compensation=kind,
                )
                observers: list[RunObserver] = [_Progress(f"{label} test {k + 1}/{args.repeat}")]
                if not args.no_recording:
                    from console.recording import RerunRecorder

                    observers.append(RerunRecorder(viewer_url=None, extra_rrd=None))
                try:
                    path = execute_run(request, FanOut(*observers))
                except RunAbortedError as err:
                    # Aborted runs are kept: the report names them as a weakness.
                    print(f"study: {err}", file=sys.stderr)
                    if err.run_dir is None:
                        continue
                    path = Path(str(err.run_dir))
                except XilbenchError as err:
                    skipped.append(Skipped(label, str(err)))
                    print(f"study: skipping {label}: {err}", file=sys.stderr)
                    break
                runs.setdefault((name, kind), []).append(load_run(path))

    def study_of(kind: str) -> StudyReport:
        return build_study(
            {n: runs.get((n, kind if delayed(n) else "none"), []) for n in names},
            {n: known[n].criterion for n in names},
            configs=names,
            skipped=skipped,
            repeat=args.repeat,
            cycle=args.cycle,
            duration_s=args.duration,
            signals=[x for s in args.signals for x in s.split(",") if x] if args.signals else None,
            alpha=args.alpha,
            tolerances=tol,
        )

    study = with_compensations({k: study_of(k) for k in kinds}, [n for n in names if delayed(n)])
    report = write_study(study, args.out)
    print(report)
    return 0


def write_study(study: object, out: Path) -> Path:
    """Write ``out/report/`` whole: staged in a hidden folder, then renamed."""
    from analysis.inputs import unit_of
    from analysis.study import StudyReport
    from analysis.study_report import render_study_csv, render_study_json, render_study_markdown
    from console.boxplots import draw_boxplots
    from store.files import publish_dir, write_text_atomic

    assert isinstance(study, StudyReport)
    staging = out / ".report.partial"
    shutil.rmtree(staging, ignore_errors=True)
    try:
        staging.mkdir(parents=True)
        images: dict[str, str] = {}
        for s in study.signals():
            panels = [(crit, r.boxes) for crit, r in study.signal_results(s)]
            name = f"boxplot_{s}.png"
            draw_boxplots(panels, s, unit_of(s), staging / name)
            images[s] = name
        write_text_atomic(staging / "study.md", render_study_markdown(study, images))
        write_text_atomic(staging / "study.csv", render_study_csv(study))
        write_text_atomic(staging / "study.json", render_study_json(study))
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    final = publish_dir(staging, out / "report")
    return final / "study.md"
