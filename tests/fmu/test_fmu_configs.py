"""A user's configurations file names FMUs per configuration: ``xilbench configs`` shows them,
a run of that configuration runs them, ``--fmu`` overrides them; a forged entry is one line."""

from __future__ import annotations

from pathlib import Path

import pytest

from console.cli import main as cli
from link.plan.request import RunRequest
from link.plan.runplan import resolve
from sim.errors import ConfigError
from tests.fmu.conftest import BuiltFmus

ROW = """[{name}]
location = "same"
delay = "0.4 s"
environment = "Simulation environment, a supplier's vehicle"
coupling = "network"
link = "fixed:0.2"
drivetrain = "model"
criterion = "A1"
fmus = {fmus}
"""


def configs(tmp: Path, fmus: str, name: str = "A2-vehicle") -> Path:
    path = tmp / "configs.toml"
    path.write_text(ROW.format(name=name, fmus=fmus), encoding="utf-8")
    return path


def test_a_configuration_names_its_fmu(
    tmp_path: Path, fmus: BuiltFmus, capsys: pytest.CaptureFixture[str]
) -> None:
    file = configs(tmp_path, f'{{ II = "{fmus.simple_mapping}" }}')
    assert cli(["configs", "--file", str(file)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split()[-1] == "FMUs" and out[-1].split()[-1] == "II=simple.toml"
    plan = resolve(RunRequest(config="A2-vehicle", duration_s=1.0, config_file=file), str).plan
    assert plan.fmus["II"]["name"] == "SimpleVehicle"
    override = RunRequest(
        config="A2-vehicle",
        duration_s=1.0,
        config_file=file,
        fmus={"II": fmus.module_ii_mapping},
    )
    assert resolve(override, str).plan.fmus["II"]["name"] == "XilModuleII"


def test_a_relative_mapping_is_found_beside_the_configurations_file(
    tmp_path: Path, fmus: BuiltFmus
) -> None:
    file = configs(fmus.folder, '{ II = "simple.toml" }', name="A2-rel")
    plan = resolve(RunRequest(config="A2-rel", duration_s=1.0, config_file=file), str).plan
    assert plan.fmu_mappings["II"] == str(fmus.simple_mapping.resolve())


@pytest.mark.parametrize(
    ("value", "words"),
    [('"II=x.toml"', "must be a table"), ('{ III = "x.toml" }', "'III' is not I, II or"),
     ("{ II = 5 }", r"\.II must name a mapping file"), ('{ II = "" }', "must name a mapping")],
)  # fmt: skip
def test_forged_fmus_in_a_configurations_file_are_one_line(
    tmp_path: Path, value: str, words: str
) -> None:
    file = configs(tmp_path, value)
    with pytest.raises(ConfigError, match=r"configs.toml: \[A2-vehicle\]\.fmus.*" + words):
        resolve(RunRequest(config="A2-vehicle", config_file=file), str)
