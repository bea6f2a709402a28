"""A plan never names a file or a bus: the link model travels as its values (a profile's
tables, a replay's roundtrips) with their checksum, and a node builds the very model the
controller's file gives; a sealed HELLO that names a link file or a CAN bus is refused in one
line and counted, and the node keeps serving."""

from __future__ import annotations

import base64
import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import zenoh

from link.emulation.delay_spec import parse_link_spec
from link.emulation.delay_values import (
    MAX_REPLAY_ROUNDTRIPS,
    model_from_values,
    spec_values,
    values_checksum,
)
from link.node.process import Node
from link.plan.request import RunRequest
from link.plan.runplan import RunPlan, resolve
from link.protocol import keys
from link.protocol import wire as w
from link.protocol.sessions import SessionOptions, free_port, open_session
from sim.errors import ConfigError
from tests.linkhelp import configs_file

N = 4001  # 40 s of exchanges: long enough for stalls and queue swings to show


def _recorded(tmp: Path, n: int = 1000) -> Path:
    """A run folder's link.parquet with distinct roundtrips and a few losses."""
    rng = np.random.default_rng(3)
    rtt = rng.gamma(4.0, 0.05, n)
    lost = rng.random(n) < 0.02
    rtt[lost] = np.nan
    pd.DataFrame({"seq": range(n), "rtt_s": rtt, "lost": lost}).to_parquet(tmp / "link.parquet")
    return tmp


def _over_the_wire(values: dict[str, Any]) -> dict[str, Any]:
    back = json.loads(json.dumps(values))
    assert values_checksum(back) == values_checksum(values)
    return back


def _same_draw(spec: str, values: dict[str, Any], n: int, seed: int) -> None:
    want = parse_link_spec(spec).draw(n, seed)  # the model the file gives, as before
    got = model_from_values(_over_the_wire(values)).draw(n, seed)
    for field in ("forward_ns", "backward_ns", "echo_back_ns", "lost_forward", "lost_backward"):
        assert np.array_equal(getattr(got, field), getattr(want, field)), (spec, field)
    assert got.in_order == want.in_order


@pytest.mark.parametrize(
    "spec",
    [
        "none",
        "fixed:0.2",  # A2, B2
        "fixed:0.1,0.3",
        "profile:campus-ethernet",  # A3
        "profile:internet-cn-de",  # A4
        "profile:internet-cn-de-bench",  # B3
        "profile:internet-cn-de@2",  # a sweep's point
        "independent:internet-cn-de",
    ],
)
def test_a_node_draws_from_values_what_the_file_gives(spec: str) -> None:
    for seed in (0, 7):
        _same_draw(spec, spec_values(spec), N, seed)


def test_a_profile_file_travels_as_its_tables(tmp_path: Path) -> None:
    shipped = Path(__file__).parents[2] / "link/emulation/profiles/campus-ethernet.toml"
    mine = tmp_path / "secret-site-profile.toml"
    mine.write_text(shipped.read_text())
    values = spec_values(f"profile:{mine}")
    assert str(tmp_path) not in json.dumps(values)  # no folder of this site travels
    assert values["name"] == "secret-site-profile.toml"
    _same_draw(f"profile:{mine}", values, N, 1)


def test_a_replay_travels_as_its_roundtrips_bounded_by_the_run(tmp_path: Path) -> None:
    folder = _recorded(tmp_path, 1000)
    spec = f"replay:{folder}"
    full = spec_values(spec)
    assert full["roundtrips"] == 1000 and str(tmp_path) not in json.dumps(full)
    _same_draw(spec, full, 2500, 0)  # longer than the recording: repeated from the start
    short = spec_values(spec, n_draw=301)  # a 3 s run draws 301 exchanges
    assert short["roundtrips"] == 301 and len(json.dumps(short)) < len(json.dumps(full)) / 3
    _same_draw(spec, short, 301, 0)


def test_what_a_replay_may_carry_is_bounded(tmp_path: Path) -> None:
    folder = _recorded(tmp_path, MAX_REPLAY_ROUNDTRIPS + 1)
    spec_values(f"replay:{folder}", n_draw=180_002)  # a full cycle: fine
    with pytest.raises(ConfigError, match=f"at most {MAX_REPLAY_ROUNDTRIPS}"):
        spec_values(f"replay:{folder}", n_draw=MAX_REPLAY_ROUNDTRIPS + 1)
    small = tmp_path / "small"
    small.mkdir()
    good = spec_values(f"replay:{_recorded(small, 10)}")
    for change, match in (
        ({"roundtrips": MAX_REPLAY_ROUNDTRIPS + 1}, "roundtrips must be"),
        ({"roundtrips": 11}, "rtt_ns must be base64 of 88 bytes"),  # claims more than it has
        ({"rtt_ns": "!" * len(good["rtt_ns"])}, "rtt_ns is not base64"),
        ({"rtt_ns": good["rtt_ns"][:-4] + "////"}, "rtt_ns must be base64 of 80 bytes"),
        ({"rtt_ns": base64.b64encode(np.full(10, -1, "<i8").tobytes()).decode()}, "negative"),
        ({"name": "x" * 201}, "name must be"),
    ):
        with pytest.raises(ConfigError, match=match):
            model_from_values({**good, **change})


def test_the_plan_records_the_link_checksum(tmp_path: Path) -> None:
    configs = configs_file(tmp_path, replay=_recorded(tmp_path))
    plan = resolve(RunRequest(config="R1", duration_s=3.0, config_file=configs), lambda _: "r").plan
    body = plan.to_json()
    assert (
        body["link"]["kind"] == "replay" and body["link"]["roundtrips"] == 302
    )  # the exchanges a node draws
    assert plan.summary()["link_checksum"] == body["link_checksum"]
    assert plan.summary()["link"] == f"replay:{tmp_path}"  # run.json: what the operator named
    back = RunPlan.from_json(json.loads(json.dumps(body)))
    assert back.link == f"replay:{tmp_path.name}" and back.link_checksum() == plan.link_checksum()


# ---------------------------------------------------------------- sealed HELLOs at a node

RID = "20261216-000000-A2-abcd"


def _body(**change: Any) -> dict[str, Any]:
    req = RunRequest(config="A2", duration_s=1.0, options={"model": "toy"})
    return {**resolve(req, lambda _: RID).plan.to_json(), **change}


def _sealed(key: w.WireKey, body: dict[str, Any], seq: int) -> bytes:
    data = w.encode_json(w.Kind.HELLO, body["run_id"], 0, time.time_ns(), body)
    return key.seal(data, w.Sender.CTL, seq)


def _attacks(tmp: Path, bus_port: int) -> dict[str, dict[str, Any]]:
    secret = tmp / "root-only.toml"
    secret.write_text("not = 'a profile'\n")
    secret.chmod(0o600)
    return {
        "replay": {"link": f"replay:{_recorded(tmp)}"},
        "shadow": {"link": "replay:/etc/shadow"},
        "profile": {"link": f"profile:{secret}"},
        "bus": {"can": {"interface": "remote", "channel": f"ws://127.0.0.1:{bus_port}/"}},
    }


OPENED: list[str] = []


def _audit(event: str, args: tuple[Any, ...]) -> None:
    if event == "open" and args and isinstance(args[0], str | bytes | os.PathLike):
        OPENED.append(os.fsdecode(args[0]))


sys.addaudithook(_audit)


def test_a_started_node_refuses_a_plan_that_names_a_file_or_a_bus(tmp_path: Path) -> None:
    key = w.WireKey.fresh()
    said: list[str] = []
    node = Node(w.Role.II, SessionOptions(), key=key, log=said.append)
    attacks = _attacks(tmp_path, 1)
    OPENED.clear()
    for seq, (name, change) in enumerate(attacks.items(), 1):
        node.take_hello(_sealed(key, _body(**change, run_id=f"{RID}-{name}"), seq))
    assert node._plan is None and node.bad == {"malformed": len(attacks)}
    assert len(said) == len(attacks) and all(s.startswith("refused run ") for s in said), said
    assert "never a file or a name" in said[0] and "never taken from the wire" in said[-1]
    assert not [p for p in OPENED if "root-only" in p or "shadow" in p or "link.parquet" in p]
    # The node keeps serving: a plan of values is taken.
    node.take_hello(_sealed(key, _body(), 9))
    assert node._plan is not None and node._plan.run_id == RID


@pytest.mark.slow
def test_a_waiting_node_process_refuses_them_and_keeps_serving(tmp_path: Path) -> None:
    """A node at another site (key in the HELLO): the positive control (a plan of values is
    taken and run) first, then each forged plan gets its one-line ABORT, the bus's listener
    sees no connection, and the node still serves."""
    listener = socket.create_server(("127.0.0.1", 0))
    listener.settimeout(0.5)
    ep = f"tcp/127.0.0.1:{free_port()}"
    log = tmp_path / "node.log"
    with open(log, "wb") as out:
        node = subprocess.Popen(
            [sys.executable, "-m", "link.node", "II", "--listen", ep, "--wait", "20",
             "--insecure"],
            stdout=out, stderr=subprocess.STDOUT,
        )  # fmt: skip
    key = w.WireKey.fresh()
    said: dict[str, str] = {}
    got = threading.Condition()

    def on_ctl(sample: zenoh.Sample) -> None:
        msg = key.open(sample.payload.to_bytes(), None)
        if msg.header.kind == w.Kind.ABORT:
            with got:
                said[msg.header.run_id] = str(msg.body)
                got.notify_all()

    session = open_session(SessionOptions(connect=(ep,)))
    try:
        sub = session.declare_subscriber("xil/*/ctl/II", on_ctl)
        seq = iter(range(1, 1000))

        def hello(body: dict[str, Any]) -> None:
            session.put(keys.hello("II"), _sealed(key, {**body, "wire_key": key.hex()}, next(seq)))

        deadline = time.monotonic() + 30
        while "building the module" not in log.read_text() and time.monotonic() < deadline:
            hello(_body())
            time.sleep(0.5)
        assert f"run {RID}: building the module" in log.read_text()  # the control
        attacks = {
            f"{RID}-{n}": c for n, c in _attacks(tmp_path, listener.getsockname()[1]).items()
        }
        with got:
            while set(attacks) - set(said) and time.monotonic() < deadline:
                for rid, change in attacks.items():
                    if rid not in said:
                        hello(_body(**change, run_id=rid))
                got.wait(0.5)
        sub.undeclare()
    finally:
        session.close()
        alive = node.poll() is None
        node.terminate()
        node.wait(20)
    assert set(attacks) <= set(said), said
    assert all(said[r].startswith("refused: run plan: ") for r in attacks), said
    assert "never a file or a name" in said[f"{RID}-shadow"]
    assert "node II's own option" in said[f"{RID}-bus"]
    with pytest.raises(TimeoutError):
        listener.accept()  # nobody connected to the bus the plan named
    listener.close()
    assert alive  # it did not crash on any of them
    text = log.read_text()
    for rid in attacks:  # one line each, however often it was sent
        assert len([ln for ln in text.splitlines() if f"refused run {rid}:" in ln]) == 1, text
    assert "Traceback" not in text and "TOML" not in text


def test_a_bus_for_a_remote_module_ii_is_refused_before_any_folder(tmp_path: Path) -> None:
    from link.run import execute_run

    req = RunRequest(
        config="B3",
        mode="realtime",
        duration_s=1.0,
        runs_dir=tmp_path,
        can_interface="virtual",
        can_channel="x",
        options={"endpoint": f"tcp/127.0.0.1:{free_port()}", "insecure": "1"},
    )
    with pytest.raises(ConfigError, match="Module II runs at the remote site"):
        execute_run(req)
    assert not any(tmp_path.iterdir())
