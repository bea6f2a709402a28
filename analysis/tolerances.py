"""Per-signal engineering tolerances (``analysis/tolerances.toml``) and the rule's settings."""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

from sim.errors import AnalysisError, ConfigError


@dataclass(frozen=True)
class Tolerances:
    """Tolerance bands in each signal's unit, and the decision rule's two knobs."""

    values: Mapping[str, float] = field(default_factory=dict)
    """Signal name → half-width of the acceptable band (signal unit)."""
    middle_factor: float = 2.0
    """"middle" accepts an RMSE up to this many tolerances."""
    max_lag_s: float = 5.0
    """Largest shift searched when aligning a run with the baseline (s)."""
    source: str = "analysis/tolerances.toml"

    def of(self, signal: str) -> float:
        if signal not in self.values:
            raise AnalysisError(
                f"no tolerance for signal {signal!r} in {self.source}; "
                f"give one with --tolerance {signal}=VALUE"
            )
        return self.values[signal]


def _parse(source: str, table: dict[str, Any], base: Tolerances | None) -> Tolerances:
    values = dict(base.values) if base else {}
    middle = base.middle_factor if base else 2.0
    max_lag = base.max_lag_s if base else 5.0
    unknown = sorted(set(table) - {"tolerances", "rule"})
    if unknown:
        raise ConfigError(f"{source}: unknown table [{unknown[0]}]")
    for name, v in table.get("tolerances", {}).items():
        if not isinstance(v, int | float) or isinstance(v, bool) or v <= 0:
            raise ConfigError(f"{source}: tolerances.{name} must be a positive number")
        values[name] = float(v)
    rule = table.get("rule", {})
    for key in rule:
        if key not in ("middle_factor", "max_lag_s"):
            raise ConfigError(f"{source}: unknown key rule.{key}")
    if "middle_factor" in rule:
        middle = float(rule["middle_factor"])
        if middle < 1:
            raise ConfigError(f"{source}: rule.middle_factor must be ≥ 1")
    if "max_lag_s" in rule:
        max_lag = float(rule["max_lag_s"])
        if max_lag < 0:
            raise ConfigError(f"{source}: rule.max_lag_s must be ≥ 0")
    return Tolerances(MappingProxyType(values), middle, max_lag, source)


def load_tolerances(
    path: Path | None = None, overrides: Mapping[str, float] | None = None
) -> Tolerances:
    """Shipped defaults, then a user's file, then ``NAME=VALUE`` overrides."""
    shipped = resources.files("analysis").joinpath("tolerances.toml").read_text()
    tol = _parse("analysis/tolerances.toml", tomllib.loads(shipped), None)
    if path is not None:
        try:
            table = tomllib.loads(Path(path).read_text())
        except FileNotFoundError as err:
            raise ConfigError(f"{path}: no such tolerances file") from err
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"{path}: {err}") from err
        tol = _parse(str(path), table, tol)
    if overrides:
        for name, v in overrides.items():
            if v <= 0:
                raise ConfigError(f"--tolerance {name}={v}: must be positive")
        merged = dict(tol.values) | dict(overrides)
        tol = Tolerances(MappingProxyType(merged), tol.middle_factor, tol.max_lag_s, tol.source)
    return tol


def parse_override(text: str) -> tuple[str, float]:
    """``NAME=VALUE`` from the command line."""
    name, sep, value = text.partition("=")
    try:
        if not sep or not name:
            raise ValueError
        return name.strip(), float(value)
    except ValueError as err:
        raise ConfigError(f"--tolerance {text!r}: expected NAME=VALUE") from err
