"""Checks of the Setup pane's typed run options, run as they are typed (pure, no Textual).

Each check returns ``None`` or a ``Problem``: a short form for the options box (it must fit
38 columns at 80×24) and the sentence the notice and ``request()`` give. The same checks run
when ``s`` is pressed, so a run never starts on a value the form has not accepted, and the
operator never meets a CLI flag's wording on the Live tab.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

from sim.errors import XilbenchError

MAX_SEED = 2**63 - 1
"""Seeds are stored in run.json as integers; larger ones would not survive a round trip."""
MAX_FIELD = 200
"""Characters a typed number may have: anything longer is not a value anyone meant."""


@dataclass(frozen=True)
class Problem:
    field: str
    """The id of the Input (``duration``, ``seed``, ``preset``)."""
    short: str
    """For the options box's lower border (fits at 80 columns)."""
    words: str
    """The whole sentence (notice, ``ConfigError``)."""
    reason: str = ""
    """The reason alone, without the file it is about (where that file is already shown)."""


@lru_cache(maxsize=16)
def cycle_length_s(cycle: str) -> float | None:
    """The cycle's length in s, or ``None`` if it does not load (the run then says why)."""
    from sim.cycles import load_cycle

    try:
        return float(load_cycle(cycle).duration_s)
    except XilbenchError:
        return None


def duration_problem(text: str, cycle: str) -> Problem | None:
    text = text.strip()
    if not text:
        return None  # the whole cycle
    try:
        value = float(text) if len(text) <= MAX_FIELD else math.nan
    except ValueError:
        return Problem(
            "duration",
            "duration: not a number",
            f"run options: duration {text[:40]!r} is not a number of seconds",
        )
    if not math.isfinite(value):
        return Problem(
            "duration",
            "duration: a finite number of s",
            f"run options: duration {text[:40]!r} is not a finite number of seconds",
        )
    if value <= 0:
        return Problem(
            "duration",
            "duration: more than 0 s",
            f"run options: duration must be positive, got {text}",
        )
    length = cycle_length_s(cycle)
    if length is not None and value > length:
        return Problem(
            "duration",
            f"duration: at most {length:g} s",
            f"run options: duration {value:g} s is longer than {cycle} ({length:g} s); "
            "leave it empty for the whole cycle",
        )
    return None


def seed_problem(text: str) -> Problem | None:
    text = text.strip()
    ok = text.isascii() and text.isdigit() and len(text) <= 19 and int(text) <= MAX_SEED
    if ok:
        return None
    shown = repr(text[:40]) if text else "empty"
    return Problem(
        "seed",
        "seed: a whole number ≥ 0",
        f"run options: seed {shown} is not a whole number from 0 to {MAX_SEED}",
    )


def shipped_presets() -> tuple[str, ...]:
    return tuple(
        sorted(
            p.name.removesuffix(".toml")
            for p in resources.files("sim.presets").iterdir()
            if p.name.endswith(".toml")
        )
    )


def preset_problem(text: str, load: bool = False) -> Problem | None:
    """A light check as it is typed (a shipped name, or a .toml file that exists); with
    ``load`` the preset is read and checked in full (``s``: the models' modules load then)."""
    ref = text.strip() or "default"
    shipped = shipped_presets()
    if ref not in shipped:
        path = Path(ref)
        if path.suffix.lower() != ".toml" or len(ref) > 4096:
            return Problem(
                "preset",
                "preset: unknown name",
                f"run options: unknown preset {ref[:60]!r}; shipped: "
                f"{', '.join(shipped)}, or a .toml file",
            )
        if not path.is_file():
            return Problem(
                "preset", "preset: no such file", f"run options: preset file {ref!r} not found"
            )
    if load:
        from sim.presets import load_preset

        try:
            load_preset(ref)
        except XilbenchError as err:
            return Problem("preset", "preset: does not load", f"run options: preset: {err}")
    return None


@dataclass(frozen=True)
class FmuFacts:
    """A mapping file bound to its FMU, as the Setup tab shows it (``xilbench fmu inspect``'s
    facts: the FMU's name, its FMI version, how many variables are bound and unbound)."""

    name: str
    fmi_version: str
    bound: int
    unbound: int


def fmu_check(text: str, role: str, load: bool = False) -> FmuFacts | Problem | None:
    """The ``FMU`` field: ``None`` (no FMU: the built-in models), the bound FMU's facts, or why
    the mapping file does not bind for ``role``. The file is read and bound as it is typed
    (an FMU is checked without loading any code of it); ``load`` reads it again whatever the
    cache holds (``s``: the file may have changed since)."""
    ref = text.strip()
    if not ref:
        return None
    path = Path(ref)
    if len(ref) > 4096 or "\0" in ref or path.suffix.lower() != ".toml":
        return Problem("fmu", "fmu: a mapping .toml file", f"run options: FMU mapping {ref[:60]!r}"
                       " is not a mapping file (MAPPING.toml, as for --fmu)")  # fmt: skip
    try:
        stat = path.stat()
    except OSError:
        stat = None
    if stat is None or not path.is_file():
        return Problem(
            "fmu", "fmu: no such file", f"run options: FMU mapping file {ref!r} not found"
        )
    if load:
        _bound.cache_clear()
    return _bound(str(path.resolve()), role, stat.st_mtime_ns, stat.st_size)


@lru_cache(maxsize=32)
def _bound(path: str, role: str, _mtime_ns: int, _size: int) -> FmuFacts | Problem:
    """Bind once per file version and role (a keystroke elsewhere does not read it again)."""
    from fmu.model import FmuInfo, bound_variables, unbound_variables
    from link.plan.fmus import bind_role
    from sim.errors import FmuError

    try:
        binding = bind_role(role, Path(path))
    except XilbenchError as err:
        short = "fmu: the FMU does not load" if isinstance(err, FmuError) else "fmu: does not bind"
        folder = str(Path(path).parent) + "/"
        reason = str(err).replace(f"{path}: ", "", 1).replace(folder, "")
        return Problem("fmu", short, f"run options: FMU {role}: {err}", reason)
    except Exception as err:  # a bug in a check run on every keystroke must not end the console
        words = f"run options: FMU {role}: {path}: {err!r}"
        return Problem("fmu", "fmu: cannot be read", words, repr(err))
    info: FmuInfo = binding.info
    return FmuFacts(
        info.model_name,
        info.fmi_version,
        len(bound_variables(binding)),
        len(unbound_variables(binding)),
    )
