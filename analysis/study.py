"""The paper's whole study from stored runs: Table 9, one comparison per criterion group, Figure 18.

Pure data, like ``analysis.results``: making the runs is the console's job (``xilbench study``),
rendering is ``analysis.study_report``'s.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

from analysis.decision import Level
from analysis.results import ComparisonResult, SignalResult
from analysis.roundtrip import RoundtripRow, roundtrip_row
from analysis.tolerances import Tolerance, Tolerances
from analysis.transparency import compare_runs
from sim.errors import XilbenchError
from store import StoredRun


@dataclass(frozen=True)
class Skipped:
    """A configuration the study could not run or compare, and why."""

    config: str
    reason: str


@dataclass(frozen=True)
class Identical:
    """A configuration whose tests are one run: nothing in it depends on the seed, so every
    repeat would be the same run to the last bit (the study runs it once and uses it for each
    of its ``tests``)."""

    config: str
    run_id: str
    tests: int
    reason: str

    def text(self) -> str:
        return (
            f"{self.config}: its {self.tests} tests are identical, one run ({self.run_id}): "
            f"{self.reason}"
        )


@dataclass(frozen=True)
class GroupStudy:
    """The configurations judged against one criterion (A1 or B1 in the paper)."""

    criterion: str
    configs: tuple[str, ...]
    report: ComparisonResult | None
    note: str = ""
    """Why there is no comparison (criterion not run, nothing to compare with)."""


@dataclass(frozen=True)
class CompensationCell:
    """One configuration against its criterion for one signal, run with one compensation."""

    config: str
    criterion: str
    signal: str
    compensation: str
    deviation_sd: float
    """Mean over the repeats of the deviation SD (Tables 10–13)."""
    level: Level
    run_ids: tuple[str, ...]


@dataclass(frozen=True)
class StudyReport:
    configs: tuple[str, ...]
    """Configurations asked for, in order."""
    repeat: int
    cycle: str
    duration_s: float | None
    alpha: float
    runs: dict[str, tuple[str, ...]]
    """Configuration → its run ids (Test 1, 2, ...)."""
    skipped: tuple[Skipped, ...]
    roundtrip: tuple[RoundtripRow, ...]
    groups: tuple[GroupStudy, ...]
    compensations: tuple[str, ...] = ("none",)
    """The delay compensations asked for (``--compensation``, specs); the tables above are of
    the first."""
    compensation: tuple[CompensationCell, ...] = ()
    """With more than one compensation: every delayed configuration's deviation under each."""
    identical: tuple[Identical, ...] = ()
    """Configurations whose repeats cannot differ, run once (``Identical``)."""

    def levels(self) -> dict[str, dict[str, Level]]:
        """Figure 18: signal → configuration → level, over all groups."""
        out: dict[str, dict[str, Level]] = {}
        for g in self.groups:
            if g.report is None:
                continue
            for s, row in g.report.levels().items():
                out.setdefault(s, {}).update(row)
        return out

    def tolerances(self) -> dict[str, Tolerance]:
        """signal → τ beside its levels (the first group's; groups share a preset unless the
        weaknesses say otherwise)."""
        out: dict[str, Tolerance] = {}
        for g in self.groups:
            if g.report is not None:
                for s, tol in g.report.tolerances.items():
                    out.setdefault(s, tol)
        return out

    def signals(self) -> list[str]:
        """Signals compared in any group, in first-seen order."""
        seen: dict[str, None] = {}
        for g in self.groups:
            if g.report is not None:
                seen |= dict.fromkeys(g.report.signals)
        return list(seen)

    def signal_results(self, signal: str) -> list[tuple[str, SignalResult]]:
        """(criterion, result) of every group that compared ``signal``, in group order."""
        return [
            (g.criterion, g.report.results[signal])
            for g in self.groups
            if g.report is not None and signal in g.report.results
        ]

    def scalars(self) -> dict[str, float]:
        """Flat ``group/signal/config/metric`` → number (for a Rerun recording)."""
        out: dict[str, float] = {}
        for g in self.groups:
            if g.report is not None:
                out |= {f"{g.criterion}/{k}": v for k, v in g.report.scalars().items()}
        for row in self.roundtrip:
            if row.mean_s is not None:
                out[f"rtt/{row.config}/mean_s"] = row.mean_s
                out[f"rtt/{row.config}/max_s"] = float(row.max_s or 0.0)
        return out

    def summary_text(self) -> str:
        lines = [f"Transparency study: {', '.join(self.configs)} × {self.repeat} on {self.cycle}."]
        for g in self.groups:
            lines.append(g.report.summary_text() if g.report else f"group {g.criterion}: {g.note}")
        lines.extend(f"skipped {s.config}: {s.reason}" for s in self.skipped)
        lines.extend(i.text() for i in self.identical)
        return "\n".join(lines)


def build_study(
    runs_by_config: Mapping[str, Sequence[StoredRun]],
    criteria: Mapping[str, str],
    *,
    configs: Sequence[str],
    skipped: Sequence[Skipped] = (),
    repeat: int = 1,
    cycle: str = "?",
    duration_s: float | None = None,
    signals: Sequence[str] | None = None,
    alpha: float = 0.05,
    tolerances: Tolerances | None = None,
    identical: Sequence[Identical] = (),
) -> StudyReport:
    """Group the configurations by criterion and compare each group with its criterion's Test 1.

    ``criteria`` maps every configuration to its criterion (Table 8: A1 for A1–A4, B1 for B1–B3).
    """
    skipped_list = list(skipped)
    groups: dict[str, list[str]] = {}
    for c in configs:
        groups.setdefault(criteria[c], []).append(c)
    results = []
    for crit, members in groups.items():
        ran = [c for c in members if runs_by_config.get(c)]
        if crit not in ran:
            note = f"criterion {crit} has no run: nothing can be compared with it"
            results.append(GroupStudy(crit, tuple(ran), None, note))
            continue
        if len(ran) < 2:
            note = f"only {crit} ran in this group: nothing to compare"
            results.append(GroupStudy(crit, tuple(ran), None, note))
            continue
        # The criterion first, then its group in the order asked for.
        order = [crit, *[c for c in ran if c != crit]]
        runs = [r for c in order for r in runs_by_config[c]]
        baseline = runs_by_config[crit][0]
        try:
            report = compare_runs(
                runs, baseline, signals=signals, alpha=alpha, tolerances=tolerances
            )
        except XilbenchError as err:
            # One group's refusal (e.g. an aborted, shorter run) must not sink the others.
            results.append(GroupStudy(crit, tuple(order), None, f"not compared: {err}"))
            continue
        results.append(GroupStudy(crit, tuple(order), report))
    rt = tuple(roundtrip_row(c, runs_by_config[c]) for c in configs if runs_by_config.get(c))
    return StudyReport(
        configs=tuple(configs),
        repeat=repeat,
        cycle=cycle,
        duration_s=duration_s,
        alpha=alpha,
        runs={c: tuple(r.run_id for r in runs_by_config.get(c, ())) for c in configs},
        skipped=tuple(skipped_list),
        roundtrip=rt,
        groups=tuple(results),
        identical=tuple(identical),
    )


def with_compensations(
    studies: Mapping[str, StudyReport], compensated: Sequence[str]
) -> StudyReport:
    """The first study (its compensation's tables), with the deviation SD and level of every
    ``compensated`` configuration under each compensation side by side (``studies``: one per
    compensation, in the order asked for, on the same criterion runs)."""
    cells = [
        CompensationCell(
            config, g.criterion, signal, kind, d.mean_repeat_sd, d.level, study.runs.get(config, ())
        )
        for config in compensated
        for kind, study in studies.items()
        for g in study.groups
        if g.report is not None and config in g.configs
        for signal, r in g.report.results.items()
        for d in r.deviations
        if d.config == config
    ]
    first = next(iter(studies.values()))
    return replace(first, compensations=tuple(studies), compensation=tuple(cells))
