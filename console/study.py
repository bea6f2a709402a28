"""The paper's whole study as one call: every configuration run N times, then the report.

``run_study(StudyRequest(...))`` runs the configurations asked for (and each one's criterion,
which it is judged against) in accelerated mode, B1–B3 with the software bench in lock step,
and returns the ``StudyReport``; ``write_study`` writes ``<out>/report/`` whole or not at all.
The CLI (``xilbench study``) and any other front end call these two.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from sim.errors import ConfigError, RunAbortedError, XilbenchError

if TYPE_CHECKING:
    from analysis.study import Skipped, StudyReport
    from link.run import RunObserver
    from store import StoredRun

Say = Callable[[str], None]
"""Where the study's progress lines go (the CLI: standard error)."""


@dataclass(frozen=True)
class StudyRequest:
    """What a study runs and how it judges."""

    configs: Sequence[str]
    """Configurations asked for (empty: all known ones)."""
    repeat: int = 3
    runs_dir: Path = Path("study/runs")
    compensations: Sequence[str] = ("none",)
    """Compensation specs, each run for the configurations with a link delay."""
    cycle: str = "wltc-class3b"
    duration_s: float | None = None
    preset: str = "default"
    seed: int = 0
    configs_file: Path | None = None
    signals: Sequence[str] | None = None
    alpha: float = 0.05
    tolerances: Any = None
    """``analysis.tolerances`` values (None: the defaults)."""
    recording: bool = True
    """A ``recording.rrd`` per run."""


class _Progress:
    """One line per run; warnings and errors of the run are passed through."""

    def __init__(self, label: str, say: Say) -> None:
        self.label = label
        self.say = say

    def on_start(self, run_id: str, run_dir: Path, duration_s: float) -> None:
        self.say(f"{self.label}: {run_id} ({duration_s:g} s)")

    def on_link(self, batch: object) -> None:
        pass

    def on_samples(self, batch: object) -> None:
        pass

    def on_event(self, level: Literal["info", "warning", "error"], text: str) -> None:
        if level != "info":
            self.say(f"{self.label}: {level}: {text}")

    def on_finish(self, status: str, reason: str | None) -> None:
        pass


def check_request(req: StudyRequest) -> None:
    """The request's numbers, each refused with one line naming its option."""
    if req.repeat < 1:
        raise ConfigError(f"--repeat must be at least 1, got {req.repeat}")
    if req.duration_s is not None and req.duration_s <= 0:
        raise ConfigError(f"--duration must be positive, got {req.duration_s:g}")
    if not 0 < req.alpha < 0.5:
        raise ConfigError(f"--alpha {req.alpha}: must be between 0 and 0.5")


def study_configurations(asked: Sequence[str], known: dict[str, Any], say: Say) -> list[str]:
    """The configurations to run: those asked for (all if none), each one's criterion first."""
    asked = list(asked) or list(known)
    for name in asked:
        if name not in known:
            raise ConfigError(f"unknown configuration {name!r}; known: {', '.join(known)}")
    names: list[str] = []
    for name in asked:
        crit = known[name].criterion
        if crit not in names and crit not in asked:
            say(f"adding {crit}, the criterion of {name}")
            names.append(crit)
        if name not in names:
            names.append(name)
    return names


def run_study(req: StudyRequest, say: Say) -> StudyReport:
    """Run the study's configurations and build its report (not written: ``write_study``)."""
    from analysis.study import build_study, with_compensations
    from link.plan.configs import load_configurations
    from link.plan.runnable import runnable_reason

    check_request(req)
    known = load_configurations(req.configs_file)
    names = study_configurations(req.configs, known, say)
    kinds = list(dict.fromkeys(req.compensations)) or ["none"]

    def delayed(name: str) -> bool:
        """Has a link delay to compensate (a configuration without one runs once, plain)."""
        return known[name].coupling == "network" and known[name].link != "none"

    skipped: list[Skipped] = []
    runs: dict[tuple[str, str], list[StoredRun]] = {}
    for name in names:
        reason = runnable_reason(known[name])
        if reason is not None:
            from analysis.study import Skipped

            skipped.append(Skipped(name, reason))
            say(f"skipping {name}: {reason}")
            continue
        for kind in kinds if delayed(name) else ["none"]:
            label = name if kinds == ["none"] else f"{name} ({kind})"
            runs[(name, kind)] = _repeats(req, name, kind, label, skipped, say)

    def study_of(kind: str) -> StudyReport:
        return build_study(
            {n: runs.get((n, kind if delayed(n) else "none"), []) for n in names},
            {n: known[n].criterion for n in names},
            configs=names,
            skipped=skipped,
            repeat=req.repeat,
            cycle=req.cycle,
            duration_s=req.duration_s,
            signals=list(req.signals) if req.signals else None,
            alpha=req.alpha,
            tolerances=req.tolerances,
        )

    return with_compensations({k: study_of(k) for k in kinds}, [n for n in names if delayed(n)])


def _repeats(
    req: StudyRequest, name: str, kind: str, label: str, skipped: list[Skipped], say: Say
) -> list[StoredRun]:
    """The ``repeat`` runs of one configuration and compensation; aborted ones are kept (the
    report names them as a weakness), one that cannot start ends the configuration's runs."""
    from analysis.study import Skipped
    from link.run import FanOut, RunRequest, execute_run
    from store import load_run

    out: list[StoredRun] = []
    for k in range(req.repeat):
        request = RunRequest(
            config=name,
            cycle=req.cycle,
            duration_s=req.duration_s,
            preset=req.preset,
            runs_dir=req.runs_dir,
            seed=req.seed + k,
            config_file=req.configs_file,
            compensation=kind,
        )
        observers: list[RunObserver] = [_Progress(f"{label} test {k + 1}/{req.repeat}", say)]
        if req.recording:
            from console.rerun.recorder import RerunRecorder

            observers.append(RerunRecorder(viewer_url=None, extra_rrd=None))
        try:
            path = execute_run(request, FanOut(*observers))
        except RunAbortedError as err:
            say(str(err))
            if err.run_dir is None:
                continue
            path = Path(str(err.run_dir))
        except XilbenchError as err:
            skipped.append(Skipped(label, str(err)))
            say(f"skipping {label}: {err}")
            break
        out.append(load_run(path))
    return out


def write_study(study: StudyReport, out: Path) -> Path:
    """Write ``out/report/`` whole: staged in a hidden folder, then renamed."""
    from analysis.inputs import unit_of
    from analysis.study_report import render_study_csv, render_study_json, render_study_markdown
    from console.boxplots import draw_boxplots
    from store.files import publish_dir, write_text_atomic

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
