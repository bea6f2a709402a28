"""The run contract: a request resolved once into a plan; the plan's wire form is checked, and
a node refuses a plan whose preset or cycle does not match its checksum (forged or corrupted).
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import zenoh

from link.controller.local_nodes import LocalNodes
from link.plan.options import NodePlacement
from link.plan.request import RunRequest
from link.plan.runplan import RunPlan, resolve
from link.protocol import keys
from link.protocol import wire as w
from link.protocol.secrets import RunSecret
from link.protocol.sessions import SessionOptions, free_port, open_session
from sim.errors import ConfigError
from sim.units import EXCHANGE_DT


def _resolve(**kw: Any) -> RunPlan:
    return resolve(RunRequest(**kw), lambda name: f"20261216-000000-{name}-abcd").plan


def test_duration_becomes_one_integer_and_names_become_values() -> None:
    plan = _resolve(config="A2", cycle="wltc-class1", duration_s=5.0, seed=3)
    assert plan.n_exchanges == 501 and plan.duration_s == pytest.approx(5.0)
    assert plan.run_id == "20261216-000000-A2-abcd"
    assert plan.preset.name == "default" and plan.cycle.name == "wltc-class1"
    assert plan.link.startswith("fixed:")  # A2: a fixed delay, from configs.toml
    whole = _resolve(config="A1")
    assert whole.n_exchanges == round(whole.cycle.duration_s / EXCHANGE_DT) + 1 == 180_001


def test_round_trip_through_json_keeps_every_value() -> None:
    plan = _resolve(config="A4", duration_s=12.0, seed=7)
    text = json.dumps(plan.to_json())  # what HELLO carries
    back = RunPlan.from_json(json.loads(text))
    assert back.preset == plan.preset and back.preset.checksum() == plan.preset.checksum()
    assert back.cycle.checksum() == plan.cycle.checksum()
    assert (back.n_exchanges, back.seed, back.link, back.mode) == (1201, 7, plan.link, plan.mode)


def test_the_can_bus_stays_with_the_controller_and_its_local_node() -> None:
    plan = _resolve(
        config="B1", mode="realtime", duration_s=2.0, can_interface="virtual", can_channel="x"
    )
    assert plan.can is not None and (plan.can.interface, plan.can.bitrate) == ("virtual", 500000)
    assert plan.summary()["can"]["channel"] == "x"  # run.json still says which bus
    body = plan.to_json()
    assert "can" not in body  # the HELLO carries no bus ...
    back = RunPlan.from_json(json.loads(json.dumps(body)))
    assert back.can is None
    # ... and the local node II gets it on its command line, as a remote site types it
    nodes = LocalNodes(NodePlacement(), Path("."), print, secret=RunSecret.fresh(), bus=plan.can)
    cmd = nodes.command(w.Role.II, "tcp/127.0.0.1:1", [], 3)
    at = cmd.index("--can-interface")
    assert cmd[at : at + 6] == [
        "--can-interface", "virtual", "--can-channel", "x", "--can-bitrate", "500000",
    ]  # fmt: skip
    assert "--can-interface" not in nodes.command(w.Role.I, "tcp/127.0.0.1:2", [], 3)
    # --option can_bitrate is parsed once, as the flag would be
    with pytest.raises(ConfigError, match="can-bitrate 'fast'"):
        _resolve(
            config="B1",
            mode="realtime",
            options={"can_interface": "virtual", "can_channel": "x", "can_bitrate": "fast"},
        )


@pytest.mark.parametrize(
    ("where", "value", "match"),
    [
        (("preset", "vehicle", "mass_kg"), 2000.0, "preset 'default' checksum mismatch"),
        (("cycle", "speed_mps", 100), None, "cycle 'wltc-class3b' checksum mismatch"),
        (("preset_checksum",), "0" * 64, "checksum mismatch"),
    ],
)
def test_a_value_changed_after_the_checksum_is_refused(
    where: tuple[Any, ...], value: object, match: str
) -> None:
    obj = _resolve(config="A2", duration_s=5.0).to_json()
    target = obj
    for key in where[:-1]:
        target = target[key]
    # None: nudge the value (a plausible trace, only its checksum tells)
    target[where[-1]] = target[where[-1]] + 0.01 if value is None else value
    with pytest.raises(ConfigError, match=match):
        RunPlan.from_json(obj)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"n_exchanges": True}, "n_exchanges"),
        ({"n_exchanges": 10**9}, "past the end of cycle"),
        ({"mode": "warp"}, "mode 'warp'"),
        (
            {"drivetrain": "bench", "can": {"interface": "pcan", "channel": "PCAN_USBBUS1"}},
            "a CAN bus is never taken from the wire",
        ),
        ({"surprise": 1}, "unknown key 'surprise'"),
        ({"peer_timeout_s": -1}, "peer_timeout_s"),
        ({"can": {"interface": "remote", "channel": "ws://127.0.0.1:1/"}}, "node II's own"),
        ({"link": "replay:/etc/shadow"}, "never a file or a name"),
        ({"link": "profile:/tmp/x.toml"}, "never a file or a name"),
        ({"link": "fixed:0.2"}, "never a file or a name"),  # values only, even without a file
        ({"link": {"kind": "replay", "path": "/etc/shadow"}}, "unknown key 'path'"),
        ({"link": {"kind": "profile", "name": "campus-ethernet"}}, "has no 'scale'"),
        ({"link": {"kind": "fixed", "forward_s": 0.3, "backward_s": 0.2}}, "checksum mismatch"),
        ({"link_checksum": "0" * 64}, "link 'fixed' checksum mismatch"),
        ({"scheduling": "max"}, "scheduling 'max'"),
    ],
)
def test_a_forged_plan_is_refused_with_the_key(change: dict[str, Any], match: str) -> None:
    obj = {**_resolve(config="A2", duration_s=5.0).to_json(), **change}
    with pytest.raises(ConfigError, match=match):
        RunPlan.from_json(obj)


def test_missing_keys_and_non_objects_are_refused() -> None:
    obj = _resolve(config="A2", duration_s=5.0).to_json()
    del obj["cycle"]
    with pytest.raises(ConfigError, match="missing key 'cycle'"):
        RunPlan.from_json(obj)
    with pytest.raises(ConfigError, match="not an object"):
        RunPlan.from_json([1, 2])


def test_options_that_do_not_apply_are_errors_before_any_folder(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="option 'endpoint' does not apply"):
        _resolve(config="A1", options={"endpoint": "tcp/127.0.0.1:1"}, runs_dir=tmp_path)
    with pytest.raises(ConfigError, match="has no bench"):
        _resolve(config="A2", can_interface="virtual", can_channel="x")
    with pytest.raises(ConfigError, match="scheduling='fast': expected realtime or normal"):
        _resolve(config="A2", options={"scheduling": "fast"}, runs_dir=tmp_path)
    assert _resolve(config="A2", options={"scheduling": "normal"}).scheduling == "normal"
    assert not any(tmp_path.iterdir())


@pytest.mark.slow
def test_a_waiting_node_refuses_a_mismatching_plan_in_one_line(tmp_path: Path) -> None:
    """A HELLO whose preset was changed after its checksum: the node logs one line, says ABORT
    on the run's control key, and never runs it."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    log = tmp_path / "node.log"
    with open(log, "wb") as out:
        node = subprocess.Popen(
            [sys.executable, "-m", "link.node", "II", "--listen", ep, "--wait", "8", "--insecure"],
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    try:
        plan = _resolve(config="A2", duration_s=5.0)
        body = plan.to_json()
        body["preset"]["vehicle"]["mass_kg"] = 9999.0
        key = w.WireKey.fresh()  # a node at another site takes the run's key from the HELLO
        body["wire_key"] = key.hex()
        hello = key.seal(
            w.encode_json(w.Kind.HELLO, plan.run_id, 0, time.time_ns(), body), w.Sender.CTL, 1
        )
        said: list[str] = []
        got = threading.Event()

        def on_ctl(sample: zenoh.Sample) -> None:
            msg = key.open(sample.payload.to_bytes(), plan.run_id)  # sealed with the run's key
            if msg.header.kind == w.Kind.ABORT:
                said.append(str(msg.body))
                got.set()

        session = open_session(SessionOptions(connect=(ep,)))
        try:
            sub = session.declare_subscriber(keys.run_ctl(plan.run_id, "II"), on_ctl)
            deadline = time.monotonic() + 20
            while not got.is_set() and time.monotonic() < deadline:
                session.put(keys.hello("II"), hello)
                got.wait(0.5)
            sub.undeclare()
        finally:
            session.close()
        assert said and "preset 'default' checksum mismatch" in said[0]
        # It keeps waiting for a valid run and gives up after --wait, never having run this one.
        assert node.wait(30) == 2
    finally:
        if node.poll() is None:
            node.kill()
    text = log.read_text()
    refusals = [line for line in text.splitlines() if "refused run" in line]
    assert len(refusals) == 1, text  # once, however often the HELLO was repeated
    assert "building the module" not in text
