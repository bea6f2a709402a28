"""A node's module as an FMU (``fmu.roles``): Module I, Module II, or Module II on an FMU
drivetrain. The mapping file is this site's own (``RunPlan.fmu_mappings``, from its
``--fmu``), read again here and held to the identity the plan carries: the file must not
have changed since the node was started."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from link.coupling.stepping import Coupling, Stepper
from link.protocol.wire import Role
from sim.errors import RunAbortedError, XilbenchError
from sim.units import EXCHANGE_DT

if TYPE_CHECKING:
    from link.plan.runplan import RunPlan


class Aborting:
    """A stepper whose FMU fault (``FmuError``) ends the run (``RunAbortedError``), its
    data kept, in the one line that names the FMU and the call."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.columns: tuple[str, ...] = inner.columns

    def initial_output(self) -> Coupling | None:
        return self._guard(self.inner.initial_output)

    def step(self, incoming: Any) -> Coupling:
        return self._guard(lambda: self.inner.step(incoming))

    def step_block(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._guard(lambda: self.inner.step_block(a, b))

    def signals(self) -> dict[str, float]:
        return self.inner.signals()

    def health(self) -> dict[str, Any] | None:
        return self.inner.health()

    def close(self) -> None:
        self.inner.close()

    def _guard(self, fn: Callable[[], Any]) -> Any:
        try:
            return fn()
        except RunAbortedError:
            raise
        except XilbenchError as err:
            raise RunAbortedError(str(err)) from err


def fmu_binding(plan: RunPlan, role: str) -> Any:
    """This site's FMU of ``role``, bound and checked against the plan's identity."""
    from pathlib import Path

    from link.plan.fmus import bind_role, site_mismatch

    binding = bind_role(role, Path(plan.fmu_mappings[role]))
    node = "I" if role == "I" else "II"
    sent = {role: plan.fmus[role]} if role in plan.fmus else {}
    why = site_mismatch(sent, {role: binding}, node)
    if why is not None:
        raise RunAbortedError(why)
    return binding


def budget(plan: RunPlan, binding: Any) -> float | None:
    """Real time: a doStep longer than this ends the run; virtual time: unchecked."""
    if plan.mode != "realtime":
        return None
    return binding.mapping.step_budget_s or EXCHANGE_DT


def hang_limit(plan: RunPlan, binding: Any) -> float:
    """How long one FMU call may take before the node calls it hung and ends: ten real-time
    budgets (at least 1 s), or in virtual time the plan's peer timeout."""
    step = budget(plan, binding)
    return max(1.0, 10 * step) if step is not None else plan.peer_timeout_s


def fmu_stepper(
    role: Role, plan: RunPlan, module_ii: Callable[..., Stepper], *, watchdog: bool = True
) -> Stepper | None:
    """The FMU stepper of ``role`` if this site runs one, else None; ``module_ii(plan,
    drivetrain)`` builds Module II on the FMU drivetrain. ``watchdog``: a node's FMU ends its
    process when a call hangs (``fmu.slave.FmuSlave``); not in A1's one process, which holds
    the run folder."""
    from fmu.roles import FmuDrivetrain, FmuModule

    fmu_role = {Role.I: ("I",), Role.II: ("II", "drivetrain")}[role]
    chosen = next((r for r in fmu_role if r in plan.fmu_mappings), None)
    if chosen is None:
        return None
    b = fmu_binding(plan, chosen)
    limits = {"budget_s": budget(plan, b), "hang_s": hang_limit(plan, b) if watchdog else None}
    if chosen == "drivetrain":
        return Aborting(module_ii(plan, FmuDrivetrain(b, **limits)))
    return Aborting(FmuModule(b, **limits))
