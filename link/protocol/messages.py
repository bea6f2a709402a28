"""The wire protocol's message types: kinds, senders, the records and batches a message
carries, a decoded message, and the errors of decoding. ``link.protocol.wire`` packs and
unpacks them (and names them all again, so ``wire.Kind`` is the same ``Kind``).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Any, TypeVar

import numpy as np

from sim.errors import LinkError


class Kind(IntEnum):
    """Message kinds (the header's ``kind``)."""

    DEMAND = 1
    """I → II: torque demand records."""
    FEEDBACK = 2
    """II → I: vehicle feedback records."""
    ECHO = 3
    """Echo of coupling records (seq + original send time) for the per-packet roundtrip."""
    HELLO = 10
    """Controller → node: the run plan (``link.plan.runplan.RunPlan``, JSON object)."""
    READY = 11
    """Node → controller: built its module, sees its peer, ready to start (JSON info)."""
    START = 12
    """Controller → nodes: common start time [wall ns since the epoch]."""
    STOP = 13
    """Controller → nodes: clean stop (text reason)."""
    ABORT = 14
    """Anyone → everyone: the run is aborted (text reason)."""
    DONE = 15
    """Node → controller: finished its last exchange and flushed its data (JSON summary)."""
    TABLE = 20
    """Node → anyone: a batch of table rows (float64 columns), under ``xil/<run_id>/**``."""


class Role(IntEnum):
    I = 1  # noqa: E741 - the paper's "Module I"
    II = 2


class Sender(IntEnum):
    """Who sent a message (the header's ``sender``): the controller or a module's node."""

    CTL = 0
    I = 1  # noqa: E741
    II = 2

    @property
    def who(self) -> str:
        """The name in the key space (``ctl``, ``I``, ``II``)."""
        return "ctl" if self is Sender.CTL else self.name


class Table(IntEnum):
    SIGNALS = 1
    LINK = 2
    HEALTH = 3


FLAG_LATE = 1
"""Echo flag: the packet reached the receiver after a newer one (superseded, not used)."""
FLAG_DUPLICATE = 2


class DecodeError(LinkError):
    """A message that is not a valid message of this protocol and run (dropped and counted)."""


class BadMacError(DecodeError):
    """A message whose tag is not the run key's: forged, or of another run."""


@dataclass(frozen=True, slots=True)
class Header:
    kind: Kind
    sender: Sender
    run_id: str
    seq: int
    step: int
    sent_ns: int


@dataclass(frozen=True, slots=True)
class CouplingRecord:
    """One exchange's coupling signal: ``values`` are (torque N·m, brake N) for a demand and
    (speed m/s, motor power W) for a feedback."""

    seq: int
    step: int
    sent_ns: int
    a: float
    b: float


@dataclass(frozen=True, slots=True)
class EchoRecord:
    seq: int
    orig_sent_ns: int
    echo_sent_ns: int
    flags: int


R = TypeVar("R", CouplingRecord, EchoRecord)
"""A record with a sequence number (coupling or echo)."""


@dataclass(frozen=True, slots=True)
class TableBatch:
    """Consecutive rows of one node's table: ``columns`` share the same length."""

    table: Table
    role: Role
    first_step: int
    columns: dict[str, np.ndarray]


@dataclass(frozen=True, slots=True)
class Message:
    header: Header
    body: Any
    """``list[CouplingRecord]``, ``list[EchoRecord]``, ``dict`` (HELLO/READY/DONE), ``int``
    (START), ``str`` (STOP/ABORT) or ``TableBatch``."""
