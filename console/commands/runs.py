"""`xilbench runs [list | show RUN | export RUN [--rrd P] [--mf4 P] [--csv P] | recover RUN|--all]`:
the stored runs, and the partial folders crashed runs leave."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from console.baselines import load_baselines
from console.run_summary import list_runs, summarize
from sim.errors import ConfigError
from store import TABLES, RunMeta, iter_partials, load_run

if TYPE_CHECKING:
    from link.record.observer import RunObserver


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("runs", help="list, show and export stored runs")
    p.add_argument("--runs-dir", type=Path, default=Path("runs"), help="default: ./runs")
    actions = p.add_subparsers(dest="action", metavar="ACTION")
    actions.add_parser("list", help="the stored runs, newest first (the default)")
    show = actions.add_parser("show", help="one run's metadata and tables")
    show.add_argument("run", help="run id, unique id prefix, or run folder")
    export = actions.add_parser(
        "export", help="write a stored run as a Rerun recording, ASAM MDF 4 and/or CSV"
    )
    export.add_argument("run", help="run id, unique id prefix, or run folder")
    export.add_argument("--rrd", type=Path, help="a Rerun recording (.rrd) to write")
    export.add_argument("--mf4", type=Path, help="an ASAM MDF 4 file (.mf4) to write")
    export.add_argument("--csv", type=Path, help="a CSV file of the signals to write")
    recover = actions.add_parser(
        "recover", help="turn a crashed run's partial folder into an aborted run"
    )
    which = recover.add_mutually_exclusive_group(required=True)
    which.add_argument("run", nargs="?", help="run id, unique id prefix, or .partial folder")
    which.add_argument("--all", action="store_true", help="every partial nobody is writing")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    action = args.action or "list"
    if action == "list":
        return _list(args.runs_dir)
    if action == "recover":
        return _recover(args.runs_dir, args.run)
    if action == "export" and not (args.rrd or args.mf4 or args.csv):
        raise ConfigError("runs export: give at least one of --rrd, --mf4, --csv")
    run = load_run(args.run, args.runs_dir)
    if action == "show":
        return _show(run, args.runs_dir)
    if args.rrd:
        from console.rerun.export import export_run

        print(export_run(run, args.rrd))
    if args.mf4:
        from console.exports import export_mf4

        print(export_mf4(run, args.mf4))
    if args.csv:
        from console.exports import export_csv

        print(export_csv(run, args.csv))
    return 0


def _recover(runs_dir: Path, ref: str | None) -> int:
    from link.runs.recover import recover_run
    from store import find_partial

    if ref is not None:
        print(recover_run(find_partial(ref, runs_dir), _rebuilt_recording))
        return 0
    left = [p for p in iter_partials(runs_dir) if not p.writing]
    if not left:
        print(f"no partial runs to recover in {runs_dir}")
    for partial in left:
        print(recover_run(partial.path, _rebuilt_recording))
    return 0


def _rebuilt_recording(meta: RunMeta) -> RunObserver:
    """A recovered run's recording.rrd, rebuilt from its recovered rows and verified before the
    folder is committed (a crash's own has no footer)."""
    from console.rerun.recorder import RerunRecorder

    return RerunRecorder(config=meta.config, verify=True)


def _list(runs_dir: Path) -> int:
    runs = list_runs(runs_dir, partials=True)  # partials first: the newest runs
    if not runs:
        print(f"no runs in {runs_dir}")
        return 0
    head = ("run", "config", "cycle", "status", "mode", "duration", "date (UTC)", "baseline")
    rows = [
        (r.run_id, r.config, r.cycle, r.status_text, r.mode, r.duration_text, r.date,
         f"* {r.group}" if r.baseline else "")
        for r in runs
    ]  # fmt: skip
    widths = [max(len(row[i]) for row in [head, *rows]) for i in range(len(head))]
    for row in [head, *rows]:
        print("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip())
    return 0


def _show(run: object, runs_dir: Path) -> int:
    from store import StoredRun

    assert isinstance(run, StoredRun)
    s = summarize(run, load_baselines(runs_dir))
    print(f"run       {s.run_id}{'  (baseline of ' + s.group + ')' if s.baseline else ''}")
    print(f"folder    {s.path}")
    print(f"config    {s.config} (group {s.group})")
    print(f"cycle     {s.cycle}")
    print(f"status    {s.status}" + (f" ({run.meta['reason']})" if run.meta.get("reason") else ""))
    print(f"date      {s.date}")
    for name, file in TABLES.items():
        if run.has(name):
            frame = run.table(name)
            print(f"{file:<16}  {len(frame)} rows, {len(frame.columns)} columns")
        else:
            print(f"{file:<16}  (none)")
    skip = {"run_id", "config", "cycle", "status", "reason"}
    rest = {k: v for k, v in run.meta.items() if k not in skip}
    if rest:
        print(json.dumps(rest, indent=2, default=str))
    return 0
