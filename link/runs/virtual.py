"""Both modules of a networked configuration in this process, in virtual time on the emulated
link: the coupling of two node processes (``link.node.loops._AcceleratedLoop``) without them.

In virtual time the link is a schedule known before the run starts (``link.emulation.schedule``,
from the run's seeded draw): which record each module uses at each exchange. Two nodes follow
it by waiting for each other's records; here the schedule is followed directly — Module I steps
as far as the feedback it has allows, then Module II as far as the demands allow, and so on —
and each module gets the same values at the same exchanges as in its node, so the signals and
their data-age columns are the same to the last bit. The link table is built from the same draw
as the nodes' echoes build it (``echo_rows``).

With both modules on their models (no bench, no ``model`` compensation, which predicts exchange
by exchange) the whole run is stepped in compiled calls of ``CHUNK`` exchanges
(``sim.scheduled``); otherwise through the steppers, in blocks as long as the schedule allows.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from link.coupling.stepping import (
    AGE_COLUMN,
    COUPLING_COLUMNS,
    FLOORS,
    INITIAL_INCOMING,
    Stepper,
    from_values,
    to_values,
)
from link.emulation.compensation import Compensation, SmithPredictor, predict_block
from link.emulation.delay import LinkDraw
from link.emulation.schedule import Schedule, data_age_s
from link.protocol.wire import Role
from sim.units import EXCHANGE_DT, EXCHANGE_NS

CHUNK = 2000
"""Exchanges per step of the loop: between two, the caller streams rows and may stop."""


@dataclass(frozen=True)
class LinkSchedules:
    """The run's draw and each receiver's schedule, as each node builds them."""

    draw: LinkDraw
    to_i: Schedule
    """Feedback records 0 … n (record 0: Module II's state at t = 0) as Module I uses them."""
    to_ii: Schedule
    """Demand records 0 … n − 1 as Module II uses them."""

    @classmethod
    def build(cls, draw: LinkDraw, n: int) -> LinkSchedules:
        # As link.node.inbox.AcceleratedInbox: each receiver's direction of the same draw.
        to_i = Schedule.build(draw.backward_ns[: n + 1], draw.lost_backward[: n + 1], n)
        to_ii = Schedule.build(draw.forward_ns[:n], draw.lost_forward[:n], n)
        return cls(draw, to_i, to_ii)

    def echo_rows(self, start: int, stop: int) -> dict[str, np.ndarray]:
        """Module I's link rows for demands start … stop − 1, as its echo log records them: the
        demand's virtual arrival at Module II (sent + forward delay) plus the echo's delay, for
        every demand the link delivers and whose echo it delivers too."""
        d = self.draw
        s = np.arange(start, stop, dtype=np.int64)
        keep = ~d.lost_forward[start:stop] & ~d.lost_backward[start:stop]
        s = s[keep]
        sent = s * EXCHANGE_NS
        arrival = sent + d.forward_ns[s].astype(np.int64) + d.echo_back_ns[s].astype(np.int64)
        return {
            "seq": s.astype(np.float64),
            "sent_s": sent / 1e9,
            "received_s": arrival / 1e9,
            "rtt_s": (arrival - sent) / 1e9,
            "late": self.to_ii.late[s].astype(np.float64),
        }


class Side:
    """One module's half of the coupling: its stepper, what it received, what it recorded."""

    def __init__(
        self,
        role: Role,
        stepper: Stepper,
        schedule: Schedule,
        lost_in: np.ndarray,
        n: int,
        comp: Compensation,
        smith: SmithPredictor | None,
    ) -> None:
        self.role, self.stepper, self.schedule = role, stepper, schedule
        self.needed = schedule.needed
        self.comp, self.smith = comp, smith
        n_in = len(schedule.usable)
        self.lost_in = np.asarray(lost_in[:n_in], dtype=bool)
        self.recv_a, self.recv_b = np.zeros(n_in), np.zeros(n_in)
        """The peer's records as received (a dropped one stays 0, as in a node's inbox)."""
        self.names = ["time_s", *stepper.columns, AGE_COLUMN[role], *COUPLING_COLUMNS[role]]
        self.table = np.empty((n, len(self.names)), order="F")
        """The signals rows (``names``), filled up to ``done``; column-major, so that each
        column is a contiguous array for the tables (no copy)."""
        self.table[:, 0] = np.arange(n, dtype=np.int64) * EXCHANGE_DT  # as the direct run
        self.table[:, -3] = data_age_s(self.needed)
        self.out_shift = 1 if role == Role.II else 0
        self.done = 0

    def columns(self) -> dict[str, np.ndarray]:
        """The rows recorded, column by column (``names``)."""
        t = self.table[: self.done]
        return {name: t[:, i] for i, name in enumerate(self.names)}

    def receive(self, seqs: np.ndarray, a: np.ndarray, b: np.ndarray) -> None:
        keep = ~self.lost_in[seqs]
        self.recv_a[seqs[keep]], self.recv_b[seqs[keep]] = a[keep], b[keep]

    def step_to(self, stop: int, peer: Side) -> None:
        """Exchanges ``done`` … stop − 1, whose records are all here; outputs to ``peer``."""
        k0 = self.done
        if self.smith is not None:
            for k in range(k0, stop):
                self._step_smith(k, peer)
            return
        ks = np.arange(k0, stop, dtype=np.int64)
        need = self.needed[k0:stop]
        a0, b0 = to_values(INITIAL_INCOMING[self.role])
        idx = np.maximum(need, 0)
        a = np.where(need >= 0, self.recv_a[idx], a0)
        b = np.where(need >= 0, self.recv_b[idx], b0)
        a_in, b_in = self._predicted(ks, need, a, b)
        a_out, b_out, rows = self.stepper.step_block(a_in, b_in)
        peer.receive(ks + self.out_shift, a_out, b_out)
        t = self.table
        t[k0:stop, 1:-3] = rows
        t[k0:stop, -2], t[k0:stop, -1] = a, a_in
        self.done = stop

    def _predicted(
        self, ks: np.ndarray, need: np.ndarray, a: np.ndarray, b: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``link.node.inbox.AcceleratedInbox.predicted``: every record before the newest is
        here (a node waits for the newest, and records come in order)."""
        if self.comp.kind != "predictor":
            return a, b
        got = np.ones(len(self.recv_a), dtype=bool)
        usable = self.schedule.usable
        fa, fb = FLOORS[self.role]
        pa = predict_block(self.comp, ks, need, self.recv_a, usable, got, floor=fa)
        pb = predict_block(self.comp, ks, need, self.recv_b, usable, got, floor=fb)
        first = need >= 0
        return np.where(first, pa, a), np.where(first, pb, b)

    def _step_smith(self, k: int, peer: Side) -> None:
        """``link.node.loops._AcceleratedLoop._step_one`` with Module I's Smith predictor."""
        assert self.smith is not None
        s = int(self.needed[k])
        if s < 0:
            v, p = to_values(INITIAL_INCOMING[self.role])
        else:
            v, p = float(self.recv_a[s]), float(self.recv_b[s])
        received = v
        if s >= 0 and k > s:
            v = self.smith.speed(k, s, v)
        a, b = to_values(self.stepper.step(from_values(self.role, v, p)))
        self.smith.sent(k, a, b)
        peer.receive(np.array([k + self.out_shift]), np.array([a]), np.array([b]))
        row = self.stepper.signals()
        self.table[k, 1:-3] = [row[c] for c in self.stepper.columns]
        self.table[k, -2], self.table[k, -1] = received, v
        self.done = k + 1


def couple(one: Side, two: Side, n: int, on_step: Callable[[], bool], chunk: int = CHUNK) -> None:
    """Step both sides to exchange n as the schedules allow; ``on_step`` after each round
    (False: stop there). A ``RunAbortedError`` of a stepper (a bench fault) is the caller's."""
    first = two.stepper.initial_output()
    if first is not None:  # Module II's feedback at t = 0 is record 0
        fa, fb = to_values(first)
        one.receive(np.array([0]), np.array([fa]), np.array([fb]))
    while min(one.done, two.done) < n:
        # Module I's exchange k uses feedback record needed[k] = Module II's exchange
        # needed[k] − 1; Module II's uses demand record needed[k] = Module I's exchange.
        stop = int(np.searchsorted(one.needed, two.done, side="right"))
        stop = min(n, stop, one.done + chunk)
        if stop > one.done:
            one.step_to(stop, two)
        stop = int(np.searchsorted(two.needed, one.done - 1, side="right"))
        stop = min(n, stop, two.done + chunk)
        if stop > two.done:
            two.step_to(stop, one)
        if not on_step():
            return


def compiled(one: Side, two: Side) -> bool:
    """Both sides on their models with a compensation the compiled loop has (none, predictor)."""
    from link.coupling.steppers import ModuleIIStepper, ModuleIStepper

    return (
        type(one.stepper) is ModuleIStepper
        and type(two.stepper) is ModuleIIStepper
        and two.stepper.module.has_model_drivetrain
        and two.stepper.columns == type(two.stepper.module).SIGNALS
        and one.smith is None
        and one.comp.kind in ("none", "predictor")
    )


def couple_compiled(
    one: Side, two: Side, n: int, on_step: Callable[[], bool], chunk: int = CHUNK
) -> None:
    """``couple`` for two models (``compiled``): Module I's exchange k, then Module II's, in
    compiled calls of ``chunk`` exchanges (``sim.scheduled``)."""
    from sim.scheduled import exchange_scheduled

    m1, m2 = one.stepper.module, two.stepper.module  # type: ignore[attr-defined]
    fa, fb = to_values(m2.feedback())
    one.receive(np.array([0]), np.array([fa]), np.array([fb]))
    link = (
        one.needed,
        two.needed,
        one.schedule.usable,
        two.schedule.usable,
        one.recv_a,
        one.recv_b,
        two.recv_a,
        two.recv_b,
        one.lost_in,
        two.lost_in,
    )
    t1, t2 = one.table, two.table
    out = (t1[:, 1:-3], t2[:, 1:-3], t1[:, -2], t1[:, -1], t2[:, -2], t2[:, -1])
    window = one.comp.window if one.comp.kind == "predictor" else 0
    while one.done < n:
        stop = min(n, one.done + chunk)
        exchange_scheduled(m1, m2, link, out, window, one.done, stop)
        one.done = two.done = stop
        if not on_step():
            return


def signals_frame(one: Side, two: Side) -> pd.DataFrame:
    """Both sides' rows as the controller merges the nodes' tables (``merge_signals``): on
    ``time_s``; when both did the same exchanges that is the columns side by side."""
    from link.record.collector import merge_signals

    a, b = one.columns(), two.columns()
    if one.done != two.done:  # a stop or a fault between the two modules' steps
        return merge_signals(pd.DataFrame(a), pd.DataFrame(b))
    b.pop("time_s")
    # copy=False: the columns stay the arrays they are (no consolidation into one block)
    return pd.DataFrame({**a, **{k: v for k, v in b.items() if k not in a}}, copy=False)
