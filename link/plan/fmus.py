"""FMUs in a run plan: which site runs which FMU, and the identity both sides compare.

An FMU is native code, so it is never taken from the wire: the controlling site names each
FMU on its command line (``xilbench run --fmu ROLE=MAPPING.toml``) and the plan carries only
its identity (sha256, FMI version, GUID or instantiation token, the mapping's checksum); the
site that runs it names the same FMU on its own command line (``xilbench node --fmu ...``),
and refuses a plan whose identity differs from its own with one line.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from sim.errors import ConfigError

if TYPE_CHECKING:
    from fmu.model import Binding

ROLES = ("I", "II", "drivetrain")
IDENTITY = ("name", "sha256", "fmi_version", "guid", "mapping_sha256")
NODE_ROLES = {"I": ("I",), "II": ("II", "drivetrain")}
"""The FMU roles each node runs."""


def parse_fmu_options(values: list[str], where: str) -> dict[str, Path]:
    """``--fmu ROLE=MAPPING.toml`` (repeatable) -> role -> mapping file."""
    out: dict[str, Path] = {}
    for value in values:
        role, sep, path = value.partition("=")
        if not sep or role not in ROLES or not path:
            raise ConfigError(
                f"{where}: --fmu {value!r}: expected ROLE=MAPPING.toml (ROLE: I, II, drivetrain)"
            )
        if role in out:
            raise ConfigError(f"{where}: --fmu {role} given twice")
        out[role] = Path(path)
    if "II" in out and "drivetrain" in out:
        raise ConfigError(f"{where}: --fmu II already holds the drivetrain; give II or drivetrain")
    return out


def bind_role(role: str, mapping: Path) -> Binding:
    """The mapping file read, its FMU checked, bound for ``role``."""
    from fmu.model import load_bound
    from fmu.roles import module_columns

    return load_bound(mapping, role, module_columns(role) if role != "drivetrain" else ())  # type: ignore[arg-type]


def plan_entry(binding: Binding) -> dict[str, Any]:
    """What the plan (and run.json) holds of one FMU."""
    from fmu.roles import missing_columns

    entry: dict[str, Any] = dict(binding.identity())
    if binding.role != "drivetrain":
        entry["missing_columns"] = missing_columns(binding)
    entry["record"] = dict(binding.record_units)
    return entry


def resolve_fmus(
    fmus: dict[str, Path], drivetrain: str, model: str, config: str
) -> tuple[dict[str, dict[str, Any]], dict[str, str]]:
    """The plan's FMU entries and this site's mapping files, checked once."""
    if not fmus:
        return {}, {}
    if model != "fcev":
        raise ConfigError(f"configuration {config}: --fmu runs with the fcev model only")
    if drivetrain == "bench" and ("II" in fmus or "drivetrain" in fmus):
        raise ConfigError(
            f"configuration {config} runs the bench as Module II's drivetrain: only --fmu I applies"
        )
    entries, mappings = {}, {}
    for role, path in sorted(fmus.items()):
        entries[role] = plan_entry(bind_role(role, path))
        mappings[role] = str(path.resolve())
    return entries, mappings


def check_entries(fmus: object) -> None:
    """A plan's FMU entries, as another site may send them (forged ones refused)."""
    if not isinstance(fmus, dict) or len(fmus) > len(ROLES):
        raise ConfigError("run plan: fmus must be an object by role")
    for role, entry in fmus.items():
        if role not in ROLES or not isinstance(entry, dict):
            raise ConfigError(f"run plan: fmus {str(role)[:20]!r} is not a role")
        for key in IDENTITY:
            value = entry.get(key)
            if not isinstance(value, str) or len(value) > 256:
                raise ConfigError(f"run plan: fmus {role}: {key!r} must be a string")


def site_mismatch(plan_fmus: dict[str, Any], own: dict[str, Binding], node_role: str) -> str | None:
    """Why this node (its own ``--fmu`` FMUs) cannot run the plan's FMUs, or None."""
    for role in NODE_ROLES[node_role]:
        sent, mine = plan_fmus.get(role), own.get(role)
        if sent is None and mine is None:
            continue
        if sent is None:
            return f"this node runs an FMU as {role} (--fmu) but the run plan has none"
        if mine is None:
            return (
                f"the run plan has FMU {sent.get('name')!r} as {role}, but this node was not "
                f"started with --fmu {role}=MAPPING.toml (an FMU is never taken from the wire)"
            )
        theirs = {k: sent.get(k) for k in IDENTITY}
        ours = mine.identity()
        for key in IDENTITY:
            if theirs[key] != ours[key]:
                return (
                    f"FMU {role} {key} mismatch (plan {str(theirs[key])[:16]}, this node's "
                    f"{mine.mapping.path}: {ours[key][:16]}): the sites do not run the same FMU"
                )
    return None
