"""The setup of one networked run, sent by the controller to each node in HELLO (JSON)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any, Literal

from sim.errors import ConfigError

EXCHANGE_NS = 10_000_000
"""Exchange period [ns] (100 Hz): exchange k covers [k·10 ms, (k+1)·10 ms)."""


@dataclass(frozen=True)
class RunSetup:
    run_id: str
    mode: Literal["accelerated", "realtime"]
    n_exchanges: int
    """Exchanges to run (k = 0 .. n-1)."""
    link: str = "none"
    """Link model spec (``link.delay.parse_link_spec``)."""
    emulate: bool = True
    """Apply ``link`` between the nodes (False with a real remote node: the network is the link)."""
    seed: int = 0
    model: Literal["fcev", "toy"] = "fcev"
    """``fcev``: the paper's Module I / II (``sim.modules``); ``toy``: ``link.toy``."""
    preset: str = "default"
    cycle: str = "wltc-class3b"
    batch_rows: int = 0
    """Rows per published TABLE batch (0: 500 accelerated, 10 real time)."""
    peer_timeout_s: float = 10.0
    """Give up when the peer shows no sign of life for this long (its lease is 1 s)."""
    drivetrain: Literal["model", "bench"] = "model"
    """Module II's drivetrain: the in-wheel motor model or the MiniHiL bench (B1–B3)."""
    can_interface: str | None = None
    """The bench's CAN adapter (python-can interface); None: the embedded software bench.
    A node started with its own ``--can-interface`` uses that instead."""
    can_channel: str | None = None
    can_bitrate: int | None = None
    can_log: str | None = None
    """Where a local Module II node writes the bench's CAN traffic (``can.blf`` in the run
    folder); None for a remote node, whose file system the controller does not know."""

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> RunSetup:
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(obj) - set(known))
        if unknown:
            raise ConfigError(f"run setup: unknown key {unknown[0]!r}")
        try:
            setup = cls(**obj)
        except TypeError as err:
            raise ConfigError(f"run setup: {err}") from err
        if setup.mode not in ("accelerated", "realtime"):
            raise ConfigError(f"run setup: mode {setup.mode!r}")
        if setup.drivetrain not in ("model", "bench"):
            raise ConfigError(f"run setup: drivetrain {setup.drivetrain!r}")
        if setup.drivetrain == "bench" and setup.mode != "realtime":
            raise ConfigError("run setup: the bench runs in real time only")
        if setup.model not in ("fcev", "toy"):
            raise ConfigError(f"run setup: model {setup.model!r}")
        if not isinstance(setup.n_exchanges, int) or setup.n_exchanges < 1:
            raise ConfigError("run setup: n_exchanges must be a positive integer")
        return setup

    @property
    def rows_per_batch(self) -> int:
        if self.batch_rows > 0:
            return self.batch_rows
        return 500 if self.mode == "accelerated" else 10
