"""FMI 2.0 co-simulation FMUs written in C and compiled here with the system's C compiler
(``cc``) against the FMI headers FMPy ships: a model is its variables and its C step."""

from __future__ import annotations

import subprocess
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import fmpy

SHELL = Path(__file__).with_name("fmi2_shell.c")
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
    so = work / f"{identifier}.so"
    cmd = ["cc", "-O2", "-shared", "-fPIC", f"-I{HEADERS}", f"-I{work}"]
    cmd += ["-DFAIL_INSTANTIATE"] if fail_instantiate else []
    subprocess.run([*cmd, "-o", str(so), str(SHELL), "-lm"], check=True, capture_output=True)
    fmu = dest / f"{name or identifier}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("modelDescription.xml", model_description(identifier, guid, variables))
        zf.write(so, f"binaries/linux64/{identifier}.so")
        for file, data in (resources or {}).items():
            zf.writestr(f"resources/{file}", data)
    return fmu
