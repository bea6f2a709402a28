"""The mapping file: which FMU variable is which coupling signal, parameter or recorded column.

```toml
fmu = "vehicle.fmu"            # relative to this file
[inputs]                       # coupling signal = FMU input variable
wheel_torque_nm = "drive.T_wheel"
[outputs]                      # coupling signal = FMU output variable
vehicle_speed_mps = "body.v"
[signals]                      # signals.parquet column of the module = FMU variable
motor_torque_nm = "edrive.T"
[parameters]                   # FMU variable = value
"body.m" = 1650.0
[record]                       # FMU variable = extra signals.parquet column
"body.a" = "fmu_accel_mps2"
```

Every value is read once, bounded and typed here; the FMU itself is checked against it in
``fmu.model.bind``.
"""

from __future__ import annotations

import hashlib
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from sim.errors import ConfigError
from sim.textfile import decode_text, read_limited

Role = Literal["I", "II", "drivetrain"]
ROLES: tuple[Role, ...] = ("I", "II", "drivetrain")

MAX_MAPPING_BYTES = 256 * 1024
MAX_ENTRIES = 1000
"""Entries per table: a mapping binds a handful of variables; more is a forged file."""

COUPLING: dict[str, tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]] = {
    # role: (required inputs, optional inputs, required outputs)
    "I": (("vehicle_speed_mps", "motor_power_w"), (), ("wheel_torque_nm", "brake_force_n")),
    "II": (("wheel_torque_nm", "brake_force_n"), (), ("vehicle_speed_mps", "motor_power_w")),
    "drivetrain": (
        ("wheel_torque_nm", "wheel_speed_radps"),
        ("road_load_nm",),
        ("wheel_torque_nm", "electrical_power_w", "motor_speed_rpm"),
    ),
}
"""The coupling signals of each role (``sim.coupling``)."""

_SUFFIX_UNITS = {
    "_mps": "m/s", "_nm": "N.m", "_n": "N", "_w": "W", "_radps": "rad/s", "_rpm": "rpm",
    "_m": "m", "_a": "A", "_v": "V", "_g": "g", "_c": "degC", "_pct": "%", "_mps2": "m/s2",
    "_s": "s", "_j": "J",
}  # fmt: skip
"""A signal's unit from its name's suffix (the project's naming rule)."""

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")


def signal_unit(name: str) -> str | None:
    """The unit a signal or column name says (``motor_power_w`` -> W), or None."""
    best = max((s for s in _SUFFIX_UNITS if name.endswith(s)), key=len, default=None)
    return _SUFFIX_UNITS[best] if best else None


def same_unit(a: str, b: str) -> bool:
    """Units written two ways are one unit: ``N.m``, ``N·m``, ``N*m``, ``Nm``; ``rpm``,
    ``1/min``, ``r/min``; ``m/s2``, ``m/s^2``."""
    return normal_unit(a) == normal_unit(b)


def normal_unit(unit: str) -> str:
    u = unit.strip().replace("·", ".").replace("*", ".").replace(" ", ".").replace("⋅", ".")
    u = u.replace("^", "").replace("²", "2")
    aliases = {"Nm": "N.m", "1/min": "rpm", "r/min": "rpm", "min-1": "rpm", "rev/min": "rpm",
               "m.s-1": "m/s", "m.s-2": "m/s2", "°C": "degC", "percent": "%"}  # fmt: skip
    return aliases.get(u, u)


@dataclass(frozen=True)
class Mapping:
    """A mapping file, read and checked (not yet against an FMU)."""

    path: Path
    fmu_path: Path
    """The FMU, resolved against the mapping file's folder."""
    checksum: str
    """sha256 of the mapping file's bytes (the run plan carries it)."""
    inputs: dict[str, str]
    outputs: dict[str, str]
    signals: dict[str, str]
    parameters: dict[str, float]
    record: dict[str, str]
    step_budget_s: float | None = None
    """Real time: longest a doStep may take [s] (None: the exchange period)."""


def load_mapping(path: Path) -> Mapping:
    """Read ``path``; raises ``ConfigError`` naming the file and the key."""
    data = read_limited(path, MAX_MAPPING_BYTES, "FMU mapping")
    src = str(path)
    try:
        raw = tomllib.loads(decode_text(src, data))
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{src}: not valid TOML: {err}") from err
    known = {"fmu", "inputs", "outputs", "signals", "parameters", "record", "step_budget_s"}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ConfigError(f"{src}: unknown key {unknown[0]!r} (known: {', '.join(sorted(known))})")
    fmu = raw.get("fmu")
    if not isinstance(fmu, str) or not 0 < len(fmu) <= 4096 or "\0" in fmu:
        raise ConfigError(f"{src}: 'fmu' must name the FMU file (a path relative to this file)")
    budget = raw.get("step_budget_s")
    if budget is not None and (
        isinstance(budget, bool) or not isinstance(budget, int | float) or not 0 < budget <= 60
    ):
        raise ConfigError(f"{src}: 'step_budget_s' must be a number of seconds in (0, 60]")
    return Mapping(
        path=path,
        fmu_path=(path.parent / fmu),
        checksum=hashlib.sha256(data).hexdigest(),
        inputs=_names(raw, "inputs", src, keys_are="signal"),
        outputs=_names(raw, "outputs", src, keys_are="signal"),
        signals=_names(raw, "signals", src, keys_are="signal"),
        parameters=_parameters(raw, src),
        record=_names(raw, "record", src, keys_are="variable"),
        step_budget_s=None if budget is None else float(budget),
    )


def _table(raw: dict[str, object], key: str, src: str) -> dict[str, object]:
    table = raw.get(key, {})
    if not isinstance(table, dict):
        raise ConfigError(f"{src}: [{key}] must be a table")
    if len(table) > MAX_ENTRIES:
        raise ConfigError(f"{src}: [{key}] has {len(table)} entries, more than {MAX_ENTRIES}")
    return table


def _names(raw: dict[str, object], key: str, src: str, *, keys_are: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for name, value in _table(raw, key, src).items():
        column = name if keys_are == "signal" else value
        if not isinstance(value, str) or not 0 < len(value) <= 1024 or "\0" in value:
            raise ConfigError(f"{src}: [{key}] {name!r} must be a variable or column name")
        if not isinstance(column, str) or not _NAME.fullmatch(column):
            raise ConfigError(
                f"{src}: [{key}] {column!r} is not a signal name (letters, digits, _)"
            )
        if not 0 < len(name) <= 1024:
            raise ConfigError(f"{src}: [{key}] has an empty or overlong name")
        out[name] = value
    return out


def _parameters(raw: dict[str, object], src: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for name, value in _table(raw, "parameters", src).items():
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        if not ok or not math.isfinite(float(value)):  # type: ignore[arg-type]
            raise ConfigError(f"{src}: [parameters] {name!r} must be a finite number")
        out[name] = float(value)  # type: ignore[arg-type]
    return out


def check_role(mapping: Mapping, role: Role) -> None:
    """The coupling signals ``role`` needs are all bound, and nothing else is an input."""
    required_in, optional_in, required_out = COUPLING[role]
    src = str(mapping.path)
    for signal in required_in:
        if signal not in mapping.inputs:
            raise ConfigError(f"{src}: [inputs] has no {signal!r} (role {role} needs it)")
    for signal in mapping.inputs:
        if signal not in (*required_in, *optional_in):
            raise ConfigError(
                f"{src}: [inputs] {signal!r} is not an input of role {role} "
                f"(expected {', '.join((*required_in, *optional_in))})"
            )
    for signal in required_out:
        if signal not in mapping.outputs:
            raise ConfigError(f"{src}: [outputs] has no {signal!r} (role {role} needs it)")
    for signal in mapping.outputs:
        if signal not in required_out:
            raise ConfigError(
                f"{src}: [outputs] {signal!r} is not an output of role {role} "
                f"(expected {', '.join(required_out)}; module columns go in [signals])"
            )
