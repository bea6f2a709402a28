"""A link model as the values a run plan carries: never a file name, never a name to look up.

The controller reads what a configuration's ``link`` names (a shipped profile, a profile's
``.toml``, a run's ``link.parquet`` to replay) once, in ``spec_values``; the plan carries the
result and its sha256 (``values_checksum``), and both nodes build their delay model from those
values with the same code (``model_from_values``), checked as the file would be checked. A
node never opens a path a plan names.

The forms (JSON):

* ``{"kind": "none"}``; ``{"kind": "fixed", "forward_s": s, "backward_s": s}``;
* ``{"kind": "profile", "name", "scale", "tables": {"profile": {...}, "stream": {...}}}`` and
  ``{"kind": "independent", "name", "tables": {"profile": {...}, "independent": {...}}}``:
  the profile file's tables themselves;
* ``{"kind": "replay", "name", "roundtrips": n, "rtt_ns": base64, "lost": base64}``: the
  recorded roundtrips (int64 ns, little-endian) and their losses (one bit each), at most
  ``MAX_REPLAY_ROUNDTRIPS`` of them — only as many as the run draws (a replay repeats from the
  start), so a recorded full cycle is 180,002 roundtrips, about 1.9 MB of base64.

``name`` is a label for the log (a file's name without its folder), never opened.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from link.emulation.delay import DelayModel, FixedDelay, NoDelay
from link.emulation.delay_spec import (
    independent_model,
    load_replay,
    parse_link_spec,
    read_profile,
    replay_model,
    split_scale,
    stream_model,
)
from sim.errors import ConfigError

MAX_REPLAY_ROUNDTRIPS = 360_001
"""Roundtrips a plan may carry: one hour of exchanges at 100 Hz, twice the longest shipped
cycle (a longer run repeats the series from its start, as a replay always does)."""
MAX_LABEL = 200
"""Characters of a label (a name, a profile's description or source) in the values."""
_TABLES = {"profile": ("profile", "stream"), "independent": ("profile", "independent")}


def spec_values(spec: str, n_draw: int | None = None, where: str = "link") -> dict[str, Any]:
    """The values of the model ``spec`` names (reads its file: the controller's side only);
    ``n_draw``: the exchanges the run draws (a replay keeps only those roundtrips)."""
    kind, _, arg = spec.partition(":")
    kind = kind.strip()
    if kind in _TABLES and arg:
        name, scale = split_scale(arg) if kind == "profile" else (arg, 1.0)
        source, data = read_profile(name)
        label = _label(name) + (arg[len(name) :] if kind == "profile" else "")
        tables = {t: data[t] for t in _TABLES[kind] if t in data}
        values: dict[str, Any] = {"kind": kind, "name": label, "tables": tables}
        if kind == "profile":
            values["scale"] = scale
        model_from_values(values, source)  # checked as the file, naming the file
        return values
    if kind == "replay" and arg:
        model = load_replay(arg)
        keep = len(model.rtt_ns) if n_draw is None else min(len(model.rtt_ns), n_draw)
        if keep > MAX_REPLAY_ROUNDTRIPS:
            raise ConfigError(
                f"{model.source}: a run of {keep} exchanges replays {keep} roundtrips; a plan "
                f"carries at most {MAX_REPLAY_ROUNDTRIPS} (one hour)"
            )
        return {
            "kind": "replay",
            "name": _label(model.source),
            "roundtrips": keep,
            "rtt_ns": _b64(model.rtt_ns[:keep].astype("<i8").tobytes()),
            "lost": _b64(np.packbits(model.lost[:keep]).tobytes()),
        }
    other = parse_link_spec(spec, where)  # none and fixed: no file
    if isinstance(other, FixedDelay):
        return {"kind": "fixed", "forward_s": other.forward_s, "backward_s": other.backward_s}
    return {"kind": "none"}


def values_checksum(values: dict[str, Any]) -> str:
    """sha256 of the values (canonical JSON): equal on both sides for the same model."""
    text = json.dumps(values, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def values_label(values: dict[str, Any]) -> str:
    """A spec-like label of the values for the log (``profile:campus-ethernet``)."""
    kind = values.get("kind")
    if kind == "fixed":
        fwd, back = values["forward_s"], values["backward_s"]
        return f"fixed:{fwd:g}" if fwd == back else f"fixed:{fwd:g},{back:g}"
    if kind in ("profile", "independent", "replay"):
        return f"{kind}:{values['name']}"
    return "none"


def model_from_values(obj: object, source: str = "run plan: link") -> DelayModel:
    """The delay model of ``obj`` (``spec_values``' form), every value checked; a
    ``ConfigError`` names ``source`` and the key."""
    if not isinstance(obj, dict):
        raise ConfigError(
            f"{source}: expected the link model's values (an object), got {str(obj)[:80]!r}: "
            "a plan carries values, never a file or a name to look up"
        )
    kind = obj.get("kind")
    keys = {
        "none": {"kind"},
        "fixed": {"kind", "forward_s", "backward_s"},
        "profile": {"kind", "name", "scale", "tables"},
        "independent": {"kind", "name", "tables"},
        "replay": {"kind", "name", "roundtrips", "rtt_ns", "lost"},
    }.get(str(kind))
    if keys is None:
        raise ConfigError(f"{source}: unknown kind {str(kind)[:40]!r}")
    for odd in sorted(set(obj) - keys):
        raise ConfigError(f"{source}: {kind} has an unknown key {odd[:40]!r}")
    for odd in sorted(keys - set(obj)):
        raise ConfigError(f"{source}: {kind} has no {odd!r}")
    if kind == "none":
        return NoDelay()
    if kind == "fixed":
        fwd, back = (_seconds(obj, k, source) for k in ("forward_s", "backward_s"))
        return FixedDelay(fwd, back, spec=values_label(obj))
    name = obj["name"]
    if not isinstance(name, str) or not 0 < len(name) <= MAX_LABEL:
        raise ConfigError(f"{source}: name must be a string of 1..{MAX_LABEL} characters")
    if kind == "replay":
        return _replay(obj, name, source)
    tables = _tables(obj["tables"], _TABLES[str(kind)], source)
    if kind == "independent":
        return independent_model(name, source, tables)
    return stream_model(name, _seconds(obj, "scale", source, positive=True), source, tables)


def _replay(obj: dict[str, Any], name: str, source: str) -> DelayModel:
    n = obj["roundtrips"]
    if isinstance(n, bool) or not isinstance(n, int) or not 0 < n <= MAX_REPLAY_ROUNDTRIPS:
        raise ConfigError(f"{source}: roundtrips must be 1..{MAX_REPLAY_ROUNDTRIPS}")
    rtt = np.frombuffer(_unb64(obj, "rtt_ns", 8 * n, source), dtype="<i8").astype(np.int64)
    bits = np.frombuffer(_unb64(obj, "lost", (n + 7) // 8, source), dtype=np.uint8)
    lost = np.unpackbits(bits)[:n].astype(bool)
    return replay_model(f"replay {name}", rtt, lost, f"{source} rtt_ns")


def _tables(obj: object, wanted: tuple[str, ...], source: str) -> dict[str, Any]:
    """The profile's tables, only those the model reads; strings bounded (the file's own
    checks, ``link.emulation.delay_spec``, then check every key and number)."""
    if not isinstance(obj, dict) or not set(obj) <= set(wanted):
        raise ConfigError(f"{source}: tables must be an object with {', '.join(wanted)}")
    for table in obj.values():
        if not isinstance(table, dict):
            raise ConfigError(f"{source}: each table must be an object")
        for key, value in table.items():
            if isinstance(value, str) and len(value) > MAX_LABEL * 10:
                raise ConfigError(f"{source}: {key} is longer than {MAX_LABEL * 10} characters")
    return obj


def _seconds(obj: dict[str, Any], key: str, source: str, positive: bool = False) -> float:
    v = obj[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
        raise ConfigError(f"{source}: {key} must be a finite number ≥ 0")
    if positive and v <= 0:
        raise ConfigError(f"{source}: {key} must be > 0")
    return float(v)


def _unb64(obj: dict[str, Any], key: str, size: int, source: str) -> bytes:
    text = obj[key]
    # Checked before decoding: what travels is bounded by the count it claims.
    if not isinstance(text, str) or len(text) != 4 * ((size + 2) // 3):
        raise ConfigError(f"{source}: {key} must be base64 of {size} bytes")
    try:
        data = base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError) as err:
        raise ConfigError(f"{source}: {key} is not base64") from err
    if len(data) != size:
        raise ConfigError(f"{source}: {key} must be base64 of {size} bytes")
    return data


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def _label(source: str) -> str:
    """A file's name without its folder (a run folder's name for its link.parquet)."""
    path = Path(source)
    if path.name == "link.parquet" and path.parent.name:
        return path.parent.name[:MAX_LABEL]
    return (path.name or source)[:MAX_LABEL]
