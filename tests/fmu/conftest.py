"""The test FMUs, built once per test session (compiled with cc into a session folder)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from sim.cycles import load_cycle
from sim.presets import load_preset
from tests.fmu import models
from tests.fmu.module_i_c import MODULE_I_MAPPING, module_i_fmu


@dataclass(frozen=True)
class BuiltFmus:
    folder: Path
    module_ii: Path
    module_ii_mapping: Path
    drivetrain: Path
    drivetrain_mapping: Path
    simple: Path
    simple_mapping: Path
    no_instance: Path
    """Module II whose fmi2Instantiate fails."""
    module_i_mapping: Path
    """The project's Module I (on the WLTC class 3b cycle) as a C FMU."""
    simple3_mapping: Path
    """The simple vehicle as an FMI 3.0 FMU."""

    def mapping(
        self, name: str, template: str, fmu: Path, extra: str = "", budget: str = ""
    ) -> Path:
        """Another mapping file beside the FMUs (e.g. with fault parameters); ``budget``: a
        top-level line such as ``step_budget_s = 0.03``."""
        path = models.write_mapping(self.folder / name, template, fmu, extra)
        path.write_text(budget + path.read_text(encoding="utf-8"), encoding="utf-8")
        return path


@pytest.fixture(scope="session")
def fmus(tmp_path_factory: pytest.TempPathFactory) -> BuiltFmus:
    d = tmp_path_factory.mktemp("fmus")
    preset = load_preset("default")
    m2 = models.module_ii_fmu(d, preset)
    dt = models.drivetrain_fmu(d, preset)
    simple = models.simple_vehicle_fmu(d)
    return BuiltFmus(
        folder=d,
        module_ii=m2,
        module_ii_mapping=models.write_mapping(d / "module_ii.toml", models.MODULE_II_MAPPING, m2),
        drivetrain=dt,
        drivetrain_mapping=models.write_mapping(
            d / "drivetrain.toml", models.DRIVETRAIN_MAPPING, dt
        ),
        simple=simple,
        simple_mapping=models.write_mapping(d / "simple.toml", models.SIMPLE_MAPPING, simple),
        no_instance=models.module_ii_fmu(
            d, preset, fail_instantiate=True, name="XilModuleII-noinstance"
        ),
        module_i_mapping=models.write_mapping(
            d / "module_i.toml",
            MODULE_I_MAPPING,
            module_i_fmu(d, preset, load_cycle("wltc-class3b")),
        ),
        simple3_mapping=models.write_mapping(
            d / "simple3.toml",
            models.SIMPLE_MAPPING,
            models.simple_vehicle_fmu(d, fmi3=True, name="SimpleVehicle3"),
        ),
    )
