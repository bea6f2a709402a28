"""An FMU in the run plan: its identity travels, the FMU and its mapping file never do; a node
whose own FMU differs (or that has none) refuses the run in one line."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from link.node.process import Node, node_fmus
from link.plan.fmus import bind_role
from link.plan.request import RunRequest
from link.plan.runplan import RunPlan, resolve
from link.protocol import wire as w
from link.protocol.sessions import SessionOptions
from sim.errors import ConfigError
from tests.fmu.conftest import BuiltFmus

RID = "20261222-000000-A2-f22f"


def plan_for(fmus: dict[str, Path]) -> RunPlan:
    req = RunRequest(config="A2", duration_s=1.0, fmus=fmus)
    return resolve(req, lambda _: RID).plan


def hello(key: w.WireKey, body: dict[str, Any], seq: int) -> bytes:
    return key.seal(w.encode_json(w.Kind.HELLO, RID, 0, 0, body), w.Sender.CTL, seq)


def test_the_plan_carries_the_identity_and_never_the_mapping(fmus: BuiltFmus) -> None:
    plan = plan_for({"II": fmus.module_ii_mapping})
    body = plan.to_json()
    assert "fmu_mappings" not in body and set(body["fmus"]) == {"II"}
    entry = body["fmus"]["II"]
    assert entry["name"] == "XilModuleII" and entry["guid"].startswith("{")
    again = RunPlan.from_json(body)
    assert again.fmus == plan.fmus and again.fmu_mappings == {}
    with pytest.raises(ConfigError, match=r"run plan: unknown key 'fmu_mappings'"):
        RunPlan.from_json({**body, "fmu_mappings": {"II": "/tmp/outsider.toml"}})
    forged: list[object] = [
        {"III": entry},
        {"II": {**entry, "sha256": 5}},
        {"II": {**entry, "guid": "g" * 10_000}},
        ["II"],
        {"I": entry, "II": entry, "drivetrain": entry, "x": entry},
    ]
    for fmus_value in forged:
        with pytest.raises(ConfigError, match=r"run plan: fmus"):
            RunPlan.from_json({**body, "fmus": fmus_value})


def test_a_node_refuses_a_plan_whose_fmu_is_not_its_own(fmus: BuiltFmus) -> None:
    plan = plan_for({"II": fmus.module_ii_mapping})
    key = w.WireKey.fresh()
    lines: list[str] = []
    other = {"II": bind_role("II", fmus.simple_mapping)}
    node = Node(w.Role.II, SessionOptions(), key=key, log=lines.append, fmus=other)
    node.take_hello(hello(key, plan.to_json(), 1))
    assert node._plan is None
    assert "FMU II name mismatch" in lines[-1] and "do not run the same FMU" in lines[-1]
    # The same FMU bound by another mapping file is another run too.
    edited = fmus.folder / "edited.toml"
    edited.write_text(fmus.module_ii_mapping.read_text() + "# edited\n")
    changed = Node(w.Role.II, SessionOptions(), key=key, log=lines.append,
                   fmus={"II": bind_role("II", edited)})  # fmt: skip
    changed.take_hello(hello(key, plan.to_json(), 5))
    assert changed._plan is None and "FMU II mapping_sha256 mismatch" in lines[-1]
    bare = Node(w.Role.II, SessionOptions(), key=key, log=lines.append)
    bare.take_hello(hello(key, plan.to_json(), 2))
    assert bare._plan is None and "not started with --fmu II=MAPPING.toml" in lines[-1]
    own = {"II": bind_role("II", fmus.module_ii_mapping)}
    good = Node(w.Role.II, SessionOptions(), key=key, log=lines.append, fmus=own)
    good.take_hello(hello(key, plan.to_json(), 3))
    assert good._plan is not None
    assert good._plan.fmu_mappings == {"II": str(fmus.module_ii_mapping)}
    # A node with an FMU refuses a plan without one: it would run other physics.
    builtin = plan_for({})
    mine = Node(w.Role.II, SessionOptions(), key=key, log=lines.append, fmus=own)
    mine.take_hello(hello(key, builtin.to_json(), 4))
    assert mine._plan is None and "runs an FMU as II" in lines[-1]


def test_fmu_options_are_checked_before_a_node_comes_up(fmus: BuiltFmus) -> None:
    with pytest.raises(ConfigError, match=r"node I: --fmu II belongs to another node"):
        node_fmus("I", [f"II={fmus.module_ii_mapping}"])
    with pytest.raises(ConfigError, match=r"--fmu 'II': expected ROLE=MAPPING.toml"):
        node_fmus("II", ["II"])
    with pytest.raises(ConfigError, match=r"give II or drivetrain"):
        node_fmus("II", [f"II={fmus.module_ii_mapping}", f"drivetrain={fmus.drivetrain_mapping}"])
    with pytest.raises(ConfigError, match=r"--fmu II given twice"):
        node_fmus("II", [f"II={fmus.module_ii_mapping}"] * 2)
    with pytest.raises(ConfigError, match=r"configuration B1 runs the bench.*only --fmu I"):
        plan_for_config("B1", {"II": fmus.module_ii_mapping})


def plan_for_config(config: str, fmus: dict[str, Path]) -> RunPlan:
    return resolve(RunRequest(config=config, duration_s=1.0, fmus=fmus), lambda _: RID).plan
