"""`xilbench fmu inspect FILE`: what an FMU is (name, FMI version, GUID, checksum) and its
variables; with a mapping file (``--mapping``, or a mapping file as FILE), which variables it
binds to which coupling signal or column and which it leaves unbound."""

from __future__ import annotations

import argparse
from pathlib import Path

from sim.errors import ConfigError


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("fmu", help="inspect an FMU (and a mapping file binding it)")
    actions = p.add_subparsers(dest="fmu_command", metavar="ACTION", required=True)
    i = actions.add_parser("inspect", help="name, FMI version, variables bound and unbound")
    i.add_argument("file", type=Path, help="an FMU, or a mapping file (TOML) naming one")
    i.add_argument("--mapping", type=Path, help="a mapping file to check against the FMU")
    i.add_argument("--role", choices=("I", "II", "drivetrain"), help="the role the mapping is for")
    i.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from fmu.mapping import load_mapping
    from fmu.model import LISTED, bound_variables, read_fmu

    mapping_path = args.mapping
    if args.file.suffix.lower() == ".toml":
        if mapping_path is not None:
            raise ConfigError("xilbench fmu inspect: give a mapping file as FILE or --mapping")
        mapping_path = args.file
    mapping = load_mapping(mapping_path) if mapping_path is not None else None
    info = read_fmu(mapping.fmu_path if mapping is not None and args.file == mapping_path
                    else args.file)  # fmt: skip
    print(f"FMU          {info.path}")
    print(f"name         {info.model_name} (model identifier {info.model_identifier})")
    print(f"FMI version  {info.fmi_version}, co-simulation")
    print(f"GUID         {info.guid}")
    print(f"sha256       {info.sha256}")
    bound: dict[str, str] = {}
    if mapping is not None:
        role = args.role or _guess_role(mapping)
        from link.plan.fmus import bind_role

        binding = bind_role(role, mapping.path)
        print(f"mapping      {mapping.path} (role {role}, sha256 {mapping.checksum[:16]})")
        bound = bound_variables(binding)
    print("variables")
    for v in info.variables.values():
        if v.causality not in LISTED:
            continue
        where = bound.get(v.name, "unbound" if mapping is not None else "")
        unit = v.unit or "-"
        print(f"  {v.causality:<9} {v.name:<28} [{unit}] {where}".rstrip())
    return 0


def _guess_role(mapping: object) -> str:
    """The role a mapping's inputs say: wheel speed -> drivetrain, speed -> I, else II."""
    inputs = getattr(mapping, "inputs", {})
    if "wheel_speed_radps" in inputs:
        return "drivetrain"
    if "vehicle_speed_mps" in inputs:
        return "I"
    return "II"
