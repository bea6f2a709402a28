"""run.json as typed data: what every run folder says about itself.

``RunMeta.to_json`` is what the writer stores; ``RunMeta.from_json`` is how every reader sees a
stored file, checked once here so that analysis and console never parse raw dictionaries. Keys
this schema does not know (added by a newer writer, or by an observer) are kept in ``extra``
and written back unchanged.
"""

from __future__ import annotations

import math
import types
import typing
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from typing import Any

from sim.errors import RunStoreError

Json = dict[str, Any]


@dataclass(frozen=True)
class CycleInfo:
    name: str
    source: str = "?"
    duration_s: float = math.nan
    distance_m: float = math.nan
    speed_sum_kmh: float = math.nan
    checksum: str | None = None
    """sha256 of the cycle's samples (``sim.cycles.DriveCycle.checksum``); None in older runs."""


@dataclass(frozen=True)
class LinkSummary:
    """Table 9's columns over the packets that came back, plus loss, lateness, bad messages."""

    packets: int = 0
    received: int = 0
    lost: int = 0
    late: int = 0
    min_s: float | None = None
    max_s: float | None = None
    mean_s: float | None = None
    std_s: float | None = None
    p50_s: float | None = None
    p99_s: float | None = None
    model: str | None = None
    """The emulated link spec, or ``real network``; None for a direct run."""
    bad_messages: int = 0


def _typed(cls: type, obj: object, where: str, key: str) -> Any:
    """``obj`` as the dataclass ``cls`` (run.json's ``key``), every field type-checked."""
    if not isinstance(obj, dict):
        raise RunStoreError(f"{where}: {key!r} must be an object")
    known = {f.name for f in fields(cls)}
    values = {k: v for k, v in obj.items() if k in known}
    check_types(cls, values, where, f"{key}.")
    try:
        return cls(**values)
    except TypeError as err:
        raise RunStoreError(f"{where}: {key!r}: {err}") from err


def _matches(value: object, hint: Any) -> bool:
    """Is ``value`` (parsed JSON) of the annotated type ``hint``?"""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_matches(value, h) for h in typing.get_args(hint))
    if hint is Any:
        return True
    if hint is type(None):
        return value is None
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:  # JSON has one number type: 3 is a float too
        return isinstance(value, int | float) and not isinstance(value, bool)
    if hint is str:
        return isinstance(value, str)
    if origin is dict:
        return isinstance(value, dict)
    if origin is list:
        (item,) = typing.get_args(hint)
        return isinstance(value, list) and all(_matches(v, item) for v in value)
    if isinstance(hint, type) and is_dataclass(hint):
        return isinstance(value, hint)
    raise TypeError(f"no JSON check for {hint!r}")  # a new field type: extend this function


def _kind(hint: Any) -> str:
    """The type ``hint`` in the words of an error line."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_kind(h) for h in typing.get_args(hint))
    if origin is list:
        item = _kind(typing.get_args(hint)[0]).removeprefix("an ").removeprefix("a ")
        return f"a list of {item}s"
    words = {type(None): "null", bool: "true or false", int: "an integer", float: "a number",
             str: "a string", dict: "an object"}  # fmt: skip
    return words.get(origin or hint, "an object")


def check_types(cls: type, values: Json, where: str, prefix: str = "") -> None:
    """Each of ``values`` of the type its field in ``cls`` declares; the first that is not
    is named (``run.json: 'suspect' must be an object or null``)."""
    hints = typing.get_type_hints(cls)
    for key, value in values.items():
        if key in hints and not _matches(value, hints[key]):
            raise RunStoreError(f"{where}: {prefix + key!r} must be {_kind(hints[key])}")


def _check_suspect(suspect: Json | None, where: str) -> None:
    """The one nested value readers take apart: the reasons a run is suspect."""
    if not suspect:
        return
    reasons = suspect.get("reasons", [])
    if not isinstance(reasons, list) or not all(isinstance(r, str) for r in reasons):
        raise RunStoreError(f"{where}: 'suspect.reasons' must be a list of strings")
    if not isinstance(suspect.get("counts", {}), dict):
        raise RunStoreError(f"{where}: 'suspect.counts' must be an object")


@dataclass
class RunMeta:
    """The content of run.json. The first block is known before the first sample."""

    run_id: str
    config: Json
    """The configuration's definition (``TestConfiguration.as_dict``)."""
    cycle: CycleInfo
    preset: Json
    """The preset's name, source and every value (``Preset.as_dict``)."""
    mode: str
    seed: int
    duration_s: float
    started_at: str
    software: Json = field(default_factory=dict)
    status: str = "running"
    """``running`` (only while a run is written), ``complete`` or ``aborted``."""
    reason: str | None = None
    plan: Json | None = None
    """What the resolved run plan held (``link.plan.runplan.RunPlan.summary``): exchanges, link,
    emulation, model, drivetrain, CAN bus, the preset's and cycle's checksums."""
    ended_at: str | None = None
    samples: int | None = None
    simulated_s: float | None = None
    wall_time_s: float | None = None
    realtime_factor: float | None = None
    wltp: Json | None = None
    link: LinkSummary | None = None
    data_age: Json | None = None
    """How old the peer's data each module used was (``link.record.summary.data_age_summary``)."""
    health: Json | None = None
    energy: Json | None = None
    hydrogen: Json | None = None
    """Hydrogen per 100 km, raw and SOC-corrected, and the inputs of the correction
    (``sim.consumption.hydrogen_per_100km``); None for runs without the fuel cell model."""
    sites: list[Json] = field(default_factory=list)
    bench: Json | None = None
    bad_input: Json | None = None
    """Networked runs: messages refused by the controller and the nodes, by category
    (``forged``, ``replayed``, ``malformed``, ``unexpected``, ``out_of_range``,
    ``callback_errors``)."""
    suspect: Json | None = None
    """None, or why the run's data cannot be trusted: ``{"reasons": [...], "counts": {...}}``
    (a forged or replayed message, or bad traffic above the threshold)."""
    extra: Json = field(default_factory=dict)

    # ------------------------------------------------------------ what readers ask

    @property
    def config_name(self) -> str:
        return str(self.config.get("name", "?"))

    @property
    def criterion(self) -> str:
        return str(self.config.get("criterion") or "?")

    @property
    def preset_name(self) -> str:
        return str(self.preset.get("name", "?"))

    @property
    def is_suspect(self) -> bool:
        return bool(self.suspect)

    @property
    def over_budget(self) -> list[str]:
        """Nodes whose p99 loop lateness exceeded the run's budget (real time)."""
        return sorted(
            str(k)
            for k, v in (self.health or {}).items()
            if isinstance(v, dict) and v.get("over_budget") is True
        )

    @property
    def overruns(self) -> int | None:
        """Real-time loop overruns over all nodes, or None if the run has no loop health."""
        per_node = [v.get("overruns") for v in (self.health or {}).values() if isinstance(v, dict)]
        counts = [v for v in per_node if isinstance(v, int)]
        return sum(counts) if counts else None

    # ------------------------------------------------------------ JSON

    def to_json(self) -> Json:
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "extra"}
        out["cycle"] = asdict(self.cycle)
        out["link"] = asdict(self.link) if self.link is not None else None
        if self.link is not None and self.link.model is None:
            out["link"].pop("model")
        return {**out, **self.extra}

    @classmethod
    def from_json(cls, obj: object, where: str = "run.json") -> RunMeta:
        if not isinstance(obj, dict):
            raise RunStoreError(f"{where} is not an object")
        known = {f.name for f in fields(cls)} - {"extra"}
        required = ("run_id", "config", "cycle")
        missing = [k for k in required if k not in obj]
        if missing:
            raise RunStoreError(f"{where}: missing key {missing[0]!r}")
        values = {k: v for k, v in obj.items() if k in known}
        # Hand-made and older run folders may lack these; a reader then shows "?".
        values.setdefault("preset", {})
        values.setdefault("mode", "?")
        for key in ("config", "preset"):
            if not isinstance(values[key], dict):
                raise RunStoreError(f"{where}: {key!r} must be an object")
        if not isinstance(values["run_id"], str) or not isinstance(values.get("status", ""), str):
            raise RunStoreError(f"{where}: run_id and status must be strings")
        cycle = values["cycle"]
        if not isinstance(cycle, str | dict):
            raise RunStoreError(f"{where}: 'cycle' must be an object or a name")
        values["cycle"] = (
            CycleInfo(name=cycle)
            if isinstance(cycle, str)
            else _typed(CycleInfo, cycle, where, "cycle")
        )
        if values.get("link") is not None:
            values["link"] = _typed(LinkSummary, values["link"], where, "link")
        values.setdefault("seed", 0)
        values.setdefault("duration_s", math.nan)
        values.setdefault("started_at", "?")
        check_types(cls, values, where)
        _check_suspect(values.get("suspect"), where)
        try:
            return cls(**values, extra={k: v for k, v in obj.items() if k not in known})
        except TypeError as err:
            raise RunStoreError(f"{where}: {err}") from err
