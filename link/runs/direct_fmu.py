"""Configuration A1 with an FMU as Module I, Module II or the drivetrain: both modules' steppers
(``link.coupling.steppers.build_stepper``) in this process, exchange after exchange, exactly
as over a link with zero delay (``m2.advance(m1.advance(feedback))``, as ``link.runs.direct``).

The columns are ``link.runs.direct.SIGNALS`` (a module column an FMU cannot provide is NaN)
and then each FMU's ``[record]`` columns. An FMU fault ends the run with its one line; the
exchanges before it are kept, and both modules are closed in every case.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pandas as pd

from link.coupling.fmu_steppers import fmu_stepper
from link.coupling.steppers import ModuleIIStepper, build_stepper
from link.coupling.stepping import Stepper
from link.plan.runplan import RunPlan
from link.protocol.wire import Role
from link.record.observer import BATCH_SAMPLES, RunObserver
from link.runs.direct import SIGNALS
from link.runs.direct_run import direct_tables, publish_rows
from link.runs.finish import RunOutcome
from sim.errors import XilbenchError
from sim.modules import ModuleI, ModuleII
from sim.units import EXCHANGE_DT, KMH_PER_MPS
from sim.wltp import LiveTraceCheck
from store.journal import Journal


def run_direct_fmu(
    plan: RunPlan, observer: RunObserver, stop: threading.Event, journal: Journal | None = None
) -> RunOutcome:
    m1 = _stepper(Role.I, plan)
    try:
        m2 = _stepper(Role.II, plan)
    except BaseException:
        m1.close()
        raise
    n1, n2 = len(ModuleI.SIGNALS), len(ModuleII.SIGNALS)
    columns = (*SIGNALS, *m1.columns[n1:], *m2.columns[n2:])
    n = plan.n_exchanges
    data = np.zeros((n, len(columns)))
    data[:, 0] = np.arange(n) * EXCHANGE_DT
    live_check = LiveTraceCheck(data[:, 0], plan.cycle.speed_at(data[:, 0]) * KMH_PER_MPS)
    done, fault = 0, None
    wall0 = time.monotonic()
    try:
        feedback = m2.initial_output()
        while done < n and fault is None and not stop.is_set():
            start = done
            try:
                for k in range(start, min(start + BATCH_SAMPLES, n)):
                    demand = m1.step(feedback)
                    row1 = m1.signals()
                    feedback = m2.step(demand)
                    data[k, 1:] = _row(row1, m2.signals(), m1.columns, m2.columns, n1, n2)
                    done = k + 1
            except XilbenchError as err:
                fault = str(err)
            if done > start:
                publish_rows(data[start:done], start, columns, journal, observer, live_check)
    finally:
        m1.close()
        m2.close()
    signals, link = direct_tables(pd.DataFrame(data[:done], columns=list(columns)))
    complete = done == n
    return RunOutcome(
        status="complete" if complete else "aborted",
        reason=None if complete else (fault or getattr(stop, "reason", "stopped by operator")),
        signals=signals,
        link=link,
        wall_s=time.monotonic() - wall0,
        meta={"energy": _energy(m1, m2)},
    )


def _stepper(role: Role, plan: RunPlan) -> Stepper:
    """The module of ``role``: its FMU (no watchdog: this process holds the run folder; a
    call that never returns is the operator's to end), or the built-in model."""
    return fmu_stepper(role, plan, ModuleIIStepper, watchdog=False) or build_stepper(role, plan)


def _row(
    row1: dict[str, float],
    row2: dict[str, float],
    c1: tuple[str, ...],
    c2: tuple[str, ...],
    n1: int,
    n2: int,
) -> list[float]:
    """One exchange's values after ``time_s``: Module I's, Module II's, rtt 0, the records."""
    own = [row1[c] for c in c1[:n1]] + [row2[c] for c in c2[:n2]]
    return [*own, 0.0, *(row1[c] for c in c1[n1:]), *(row2[c] for c in c2[n2:])]


def _energy(*steppers: object) -> dict[str, float]:
    """The energy integrals of the built-in modules among ``steppers`` (an FMU has none)."""
    out: dict[str, float] = {}
    for stepper in steppers:
        inner = getattr(stepper, "inner", stepper)
        module = getattr(inner, "module", None)
        if module is not None and hasattr(module, "energy"):
            out.update(module.energy())
    return out
