"""The console's Setup tab picks an FMU mapping for a module: it shows what
``xilbench fmu inspect`` says of it (name, FMI version, variables bound and unbound), marks a
mapping that does not bind as it is typed, and runs the FMU as ``--fmu ROLE=MAPPING.toml``."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import pytest
from textual.widgets import Input, Select, TabbedContent

from console.tui.app import XilbenchApp
from console.tui.setup_checks import FmuFacts, fmu_check
from store import load_run
from tests.console.console_helpers import screen_text
from tests.fmu import models
from tests.fmu.conftest import BuiltFmus

SIZES = ((80, 24), (120, 36))


def never_run(*_args: Any) -> Path:
    raise AssertionError("a run was started on an FMU mapping the form had not accepted")


def no_recorder(_request: Any) -> None:
    return None  # no recording.rrd: the run itself is what is under test


def subtitle(app: XilbenchApp) -> str:
    return str(app.query_one("#config-details").border_subtitle)


async def pick(app: XilbenchApp, pilot: Any, role: str, mapping: str) -> None:
    app.query_one("#fmu-role", Select).value = role
    app.query_one("#fmu", Input).value = mapping  # pasted: a path is not typed key by key
    await pilot.pause()


@pytest.mark.parametrize("size", SIZES)
async def test_a_valid_mapping_shows_the_fmus_name_version_and_bindings(
    tmp_path: Path, fmus: BuiltFmus, size: tuple[int, int]
) -> None:
    app = XilbenchApp(runs_dir=tmp_path / "runs", run_fn=never_run)
    async with app.run_test(size=size) as pilot:
        await pick(app, pilot, "drivetrain", str(fmus.drivetrain_mapping))
        facts = fmu_check(str(fmus.drivetrain_mapping), "drivetrain")
        assert isinstance(facts, FmuFacts)
        # The drivetrain FMU: 5 inputs/outputs bound; its 9 parameters and the shell's
        # fault switches keep their start values.
        assert (facts.name, facts.fmi_version, facts.bound) == ("XilDrivetrain", "2.0", 5)
        assert facts.unbound > 9
        summary = f"FMU 5 bound, {facts.unbound} unbound"
        assert subtitle(app) == summary
        shown = screen_text(app)
        assert summary in shown and "fmu          XilDrivetrain, FMI 2.0" in shown
        assert "runs here    yes" in shown  # all on screen at 80 columns
        assert not app.query("Input.-bad")
        assert "B3" in screen_text(app) and "FMU drive" in screen_text(app)  # nothing pushed off
        request = app.setup_pane.request()
        assert request.fmus == {"drivetrain": fmus.drivetrain_mapping}
        # The same mapping as Module II does not bind: the role is part of the check.
        app.query_one("#fmu-role", Select).value = "II"
        await pilot.pause()
        assert app.query_one("#fmu", Input).has_class("-bad")
        assert "fmu: does not bind" in screen_text(app)
        # B1 runs the bench as Module II's drivetrain: only an FMU as Module I applies there.
        await pick(app, pilot, "II", str(fmus.module_ii_mapping))
        assert not app.query("Input.-bad")
        assert "fmu          XilModuleII, FMI 2.0" in screen_text(app)
        app.setup_pane.select("B1")
        await pilot.pause()
        assert app.query_one("#fmu", Input).has_class("-bad")
        assert "fmu: the bench is Module II here" in screen_text(app)


def bad_mappings(fmus: BuiltFmus, tmp: Path) -> list[tuple[str, str, str]]:
    corrupt = tmp / "corrupt.fmu"
    corrupt.write_bytes(b"PK\x03\x04" + b"\xff" * 300)  # a zip header, then nothing of a zip
    gone = models.DRIVETRAIN_MAPPING.replace('"n_rpm"', '"n_gone"')
    return [
        (str(tmp / "nosuch.toml"), "fmu: no such file", "nosuch.toml' not found"),
        (str(tmp / "x.fmu"), "fmu: a mapping .toml file", "is not a mapping file"),
        ("a" * 5000 + ".toml", "fmu: a mapping .toml file", "is not a mapping file"),
        (
            str(models.write_mapping(tmp / "corrupt.toml", models.DRIVETRAIN_MAPPING, corrupt)),
            "fmu: the FMU does not load",
            "not a valid FMU (zip archive)",
        ),
        (
            str(fmus.mapping("tui-gone.toml", gone, fmus.drivetrain)),
            "fmu: does not bind",
            "has no variable 'n_gone'",
        ),
        (str(tmp / "forged.toml"), "fmu: does not bind", "not UTF-8 text"),
        (str(tmp / "cut.toml"), "fmu: does not bind", "not valid TOML"),
        (str(tmp / "huge.toml"), "fmu: does not bind", "more than the 262,144 accepted"),
    ]


@pytest.mark.parametrize("size", SIZES)
async def test_a_bad_mapping_is_marked_with_its_reason_and_s_starts_nothing(
    tmp_path: Path, fmus: BuiltFmus, size: tuple[int, int]
) -> None:
    (tmp_path / "forged.toml").write_bytes(b'fmu = "\x00\xff\n[[[')
    (tmp_path / "cut.toml").write_text('fmu = "XilDrivetrain.fmu"\n[inputs]\nwheel_torque_nm = "T_')
    (tmp_path / "huge.toml").write_text("#" * 300_000)
    app = XilbenchApp(runs_dir=tmp_path / "runs", run_fn=never_run)
    async with app.run_test(size=size) as pilot:
        for text, short, words in bad_mappings(fmus, tmp_path):
            await pick(app, pilot, "drivetrain", text)
            field = app.query_one("#fmu", Input)
            assert field.has_class("-bad"), text[:80]
            assert short in screen_text(app)  # the options box's lower border
            assert words in subtitle(app) and words in str(field.tooltip)  # the reason
            app.query_one("#configs").focus()
            await pilot.press("s")
            await pilot.pause()
            assert words in [str(n.message) for n in app._notifications][-1]
            assert app.query_one(TabbedContent).active == "setup"
            assert app.model.state == "idle" and not (tmp_path / "runs").exists()
        await pick(app, pilot, "drivetrain", "")  # no FMU: the built-in models, no mark
        assert not app.query("Input.-bad") and subtitle(app) == ""


async def test_a_drivetrain_fmu_run_from_the_console_records_the_fmu(
    tmp_path: Path, fmus: BuiltFmus
) -> None:
    app = XilbenchApp(runs_dir=tmp_path / "runs", recorder_factory=no_recorder)
    async with app.run_test(size=(80, 24)) as pilot:
        app.query_one("#duration", Input).value = "5"
        await pick(app, pilot, "drivetrain", str(fmus.drivetrain_mapping))
        app.query_one("#configs").focus()
        await pilot.press("s")
        for _ in range(600):  # the worker thread starts after the Live tab has been drawn
            await pilot.pause()
            if app.model.state not in ("idle", "starting", "running"):
                break
            await asyncio.sleep(0.05)
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert app.model.state == "complete", app.model.reason
        (run_dir,) = (tmp_path / "runs").iterdir()
        meta = load_run(run_dir).meta
    entry = meta["plan"]["fmus"]["drivetrain"]
    assert entry["name"] == "XilDrivetrain" and entry["fmi_version"] == "2.0"
    assert len(entry["sha256"]) == 64 and len(entry["mapping_sha256"]) == 64
    assert meta["mode"] == "accelerated" and meta["status"] == "complete"


async def test_a_configuration_files_fmus_are_named_and_the_field_overrides_them(
    tmp_path: Path, fmus: BuiltFmus
) -> None:
    from tests.fmu.test_fmu_configs import configs

    file = configs(tmp_path, f'{{ II = "{fmus.simple_mapping}" }}')
    app = XilbenchApp(runs_dir=tmp_path / "runs", config_file=file, run_fn=never_run)
    async with app.run_test(size=(80, 24)) as pilot:
        app.setup_pane.select("A2-vehicle")
        await pilot.pause()
        assert "fmu          II simple.toml (config)" in screen_text(app)
        assert app.setup_pane.request().fmus == {}  # the plan takes them from the file
        await pick(app, pilot, "II", str(fmus.module_ii_mapping))
        assert app.setup_pane.request().fmus == {"II": fmus.module_ii_mapping}
        assert "fmu          XilModuleII, FMI 2.0" in screen_text(app)
