"""FMI 2.0 co-simulation FMUs written in C and compiled here with the system's C compiler
(``cc``) against the FMI headers FMPy ships: a model is its variables and its C step."""

from __future__ import annotations

import re
import subprocess
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import fmpy

SHELL = Path(__file__).with_name("fmi2_shell.c")
SHELL3 = Path(__file__).with_name("fmi3_shell.c")
IMPLEMENTED3 = {"GetVersion", "SetDebugLogging", "InstantiateCoSimulation", "FreeInstance",
                "EnterInitializationMode", "ExitInitializationMode", "Terminate", "GetFloat64",
                "SetFloat64", "DoStep"}  # fmt: skip
HEADERS = Path(fmpy.__file__).parent / "c-code"


@dataclass(frozen=True)
class Var:
    name: str
    causality: str  # input, output, parameter, local
    unit: str | None = None
    start: float = 0.0


FAULT_VARS = (Var("fault_mode", "parameter"), Var("fault_t", "parameter"))


def c_name(name: str) -> str:
    return name.replace(".", "_")


def stubs3() -> str:
    """Every other FMI 3.0 function as a stub returning fmi3Error (never called here)."""
    header = (HEADERS / "fmi3Functions.h").read_text()
    names = re.findall(r"FMI3_Export fmi3\w+TYPE\s+fmi3(\w+);", header)
    return "".join(f"int fmi3{n}(void) {{ return 3; }}\n" for n in names if n not in IMPLEMENTED3)


def model_description3(identifier: str, token: str, variables: list[Var]) -> str:
    rows = []
    for i, v in enumerate(variables):
        unit = f" unit={quoteattr(v.unit)}" if v.unit else ""
        extra = ""
        if v.causality == "parameter":
            extra = f' variability="fixed" start="{v.start!r}"'
        elif v.causality == "input":
            extra = f' start="{v.start!r}"'
        rows.append(
            f'  <Float64 name={quoteattr(v.name)} valueReference="{i}" '
            f'causality="{v.causality}"{extra}{unit}/>'
        )
    outputs = "".join(
        f'<Output valueReference="{i}"/>'
        for i, v in enumerate(variables)
        if v.causality == "output"
    )
    units = "".join(
        f"<Unit name={quoteattr(u)}/>" for u in sorted({v.unit for v in variables if v.unit})
    )
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        f'<fmiModelDescription fmiVersion="3.0" modelName="{identifier}" '
        f'instantiationToken="{token}">\n'
        f'<CoSimulation modelIdentifier="{identifier}" '
        'canHandleVariableCommunicationStepSize="true"/>\n'
        f"<UnitDefinitions>{units}</UnitDefinitions>\n<ModelVariables>\n"
        + "\n".join(rows)
        + f"\n</ModelVariables>\n<ModelStructure>{outputs}</ModelStructure>\n"
        "</fmiModelDescription>\n"
    )


def model_description(identifier: str, guid: str, variables: list[Var]) -> str:
    units = sorted({v.unit for v in variables if v.unit})
    rows = []
    for i, v in enumerate(variables):
        unit = f" unit={quoteattr(v.unit)}" if v.unit else ""
        if v.causality == "parameter":
            attrs, real = (
                'variability="fixed" initial="exact"',
                f'<Real{unit} start="{v.start!r}"/>',
            )
        elif v.causality == "input":
            attrs, real = 'variability="continuous"', f'<Real{unit} start="{v.start!r}"/>'
        else:
            attrs, real = 'variability="continuous" initial="calculated"', f"<Real{unit}/>"
        rows.append(
            f'  <ScalarVariable name={quoteattr(v.name)} valueReference="{i}" '
            f'causality="{v.causality}" {attrs}>{real}</ScalarVariable>'
        )
    outputs = "".join(
        f'<Unknown index="{i + 1}"/>' for i, v in enumerate(variables) if v.causality == "output"
    )
    unit_xml = "".join(f"<Unit name={quoteattr(u)}/>" for u in units)
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        f'<fmiModelDescription fmiVersion="2.0" modelName="{identifier}" guid="{guid}" '
        'variableNamingConvention="structured" numberOfEventIndicators="0">\n'
        f'<CoSimulation modelIdentifier="{identifier}" '
        'canHandleVariableCommunicationStepSize="true"/>\n'
        f"<UnitDefinitions>{unit_xml}</UnitDefinitions>\n<ModelVariables>\n"
        + "\n".join(rows)
        + f"\n</ModelVariables>\n<ModelStructure><Outputs>{outputs}</Outputs>"
        f"<InitialUnknowns>{outputs}</InitialUnknowns></ModelStructure>\n"
        "</fmiModelDescription>\n"
    )


def build(
    dest: Path,
    identifier: str,
    variables: list[Var],
    body: str,
    *,
    fail_instantiate: bool = False,
    name: str | None = None,
    resources: dict[str, bytes] | None = None,
    fmi3: bool = False,
) -> Path:
    """Compile ``body`` (defines ``model_init(Inst*)`` and ``model_step(Inst*, t, h)``) into
    ``dest/<name or identifier>.fmu``."""
    variables = [*variables, *FAULT_VARS]
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, identifier + body)) + "}"
    work = dest / f"{name or identifier}.src"
    work.mkdir(parents=True, exist_ok=True)
    defines = "".join(f"#define V_{c_name(v.name)} {i}\n" for i, v in enumerate(variables))
    start = ", ".join(repr(v.start) for v in variables)
    (work / "defs.h").write_text(
        f'#define NV {len(variables)}\n#define GUID "{guid}"\n#define START {{{start}}}\n{defines}'
    )
    (work / "model.h").write_text(body + "\n")
    (work / "stubs.h").write_text(stubs3() if fmi3 else "")
    so = work / f"{identifier}.so"
    cmd = ["cc", "-O2", "-shared", "-fPIC", f"-I{HEADERS}", f"-I{work}"]
    cmd += ["-DFAIL_INSTANTIATE"] if fail_instantiate else []
    shell = SHELL3 if fmi3 else SHELL
    subprocess.run([*cmd, "-o", str(so), str(shell), "-lm"], check=True, capture_output=True)
    fmu = dest / f"{name or identifier}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        describe = model_description3 if fmi3 else model_description
        zf.writestr("modelDescription.xml", describe(identifier, guid, variables))
        zf.write(so, f"binaries/{'x86_64-linux' if fmi3 else 'linux64'}/{identifier}.so")
        for file, data in (resources or {}).items():
            zf.writestr(f"resources/{file}", data)
    return fmu
