"""Two sites on loopback: a node started by hand (the remote site's command), TLS with a test
CA made on the fly by openssl, a router between the sites, and the CLI's one-line errors."""

from __future__ import annotations

import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from link.run import RunRequest, execute_run
from link.session import free_port
from sim.errors import LinkError
from store import load_run
from tests.linkhelp import configs_file

pytestmark = pytest.mark.slow


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True)


@pytest.fixture(scope="module")
def test_ca(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A CA and a leaf certificate for localhost / 127.0.0.1 (the commands in the README)."""
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed")
    d = tmp_path_factory.mktemp("ca")
    _openssl(
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-days",
        "2",
        "-keyout",
        "ca.key",
        "-out",
        "ca.pem",
        "-subj",
        "/CN=xilbench test CA",
        cwd=d,
    )
    _openssl(
        "req",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "node.key",
        "-out",
        "node.csr",
        "-subj",
        "/CN=localhost",
        cwd=d,
    )
    (d / "ext.cnf").write_text(
        "subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\n"
    )
    _openssl(
        "x509",
        "-req",
        "-in",
        "node.csr",
        "-CA",
        "ca.pem",
        "-CAkey",
        "ca.key",
        "-CAcreateserial",
        "-days",
        "2",
        "-out",
        "node.pem",
        "-extfile",
        "ext.cnf",
        cwd=d,
    )
    return d


def _cmd(*args: str) -> list[str]:
    """The quick-starting form of ``xilbench node|router ...``: ``python -m link.node|router``
    (the same options; the console's commands are thin wrappers of these)."""
    return [sys.executable, "-m", f"link.{args[0]}", *args[1:]]


def _start(*args: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        _cmd(*args),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


@pytest.fixture
def procs() -> Iterator[list[subprocess.Popen[bytes]]]:
    started: list[subprocess.Popen[bytes]] = []
    yield started
    for p in started:
        if p.poll() is None:
            p.terminate()
        p.wait(10)


def _mtls(ca: Path) -> list[str]:
    """A site's certificate options (mutual TLS is the default with a certificate)."""
    return [
        "--tls-root-ca",
        str(ca / "ca.pem"),
        "--tls-cert",
        str(ca / "node.pem"),
        "--tls-key",
        str(ca / "node.key"),
    ]


def _site_options(ca: Path) -> dict[str, str]:
    return {
        "tls_root_ca": str(ca / "ca.pem"),
        "tls_cert": str(ca / "node.pem"),
        "tls_key": str(ca / "node.key"),
    }


def test_remote_node_over_mutual_tls(tmp_path: Path, test_ca: Path, procs: list) -> None:
    ep = f"tls/localhost:{free_port()}"
    procs.append(_start("node", "II", "--listen", ep, *_mtls(test_ca), "--wait", "60"))
    req = RunRequest(
        config="A4",
        duration_s=5.0,
        runs_dir=tmp_path / "runs",
        options={"model": "toy", "endpoint": ep, **_site_options(test_ca)},
    )
    run = load_run(execute_run(req))
    assert run.status == "complete" and len(run.signals) == 501
    sites = {s["module"]: s for s in run.meta["sites"]}
    assert sites["II"]["site"] == "remote" and sites["II"]["endpoint"] == ep
    assert run.meta["link"]["received"] == 501
    assert procs[0].wait(15) == 0  # the remote node ran its one run and left


def test_remote_node_in_real_time_uses_the_real_network(tmp_path: Path, procs: list) -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    procs.append(_start("node", "II", "--listen", ep, "--wait", "60", "--insecure"))
    req = RunRequest(
        config="A4",
        duration_s=2.0,
        mode="realtime",
        runs_dir=tmp_path / "runs",
        options={"model": "toy", "endpoint": ep, "insecure": "1"},
    )
    run = load_run(execute_run(req))
    assert run.status == "complete" and run.meta["link"]["model"] == "real network"
    rtt = run.link["rtt_s"].dropna()
    assert len(rtt) >= 190 and (rtt < 0.2).all()  # loopback, not the emulated A4 profile
    assert set(run.health["node"]) == {"I", "II"}


def test_a_controller_without_a_client_certificate_is_refused(
    tmp_path: Path, test_ca: Path, procs: list
) -> None:
    """The node wants mutual TLS: a controller that only trusts the CA (server-side TLS, the
    operator's explicit ``insecure=1``) gets no session, so it never sees the node."""
    ep = f"tls/localhost:{free_port()}"
    procs.append(_start("node", "II", "--listen", ep, *_mtls(test_ca), "--wait", "30"))
    req = RunRequest(
        config="A4",
        duration_s=1.0,
        runs_dir=tmp_path / "runs",
        options={
            "model": "toy",
            "endpoint": ep,
            "appear_timeout_s": "2",
            "tls_root_ca": str(test_ca / "ca.pem"),
            "insecure": "1",
        },
    )
    with pytest.raises(LinkError, match=f"node II did not appear at {ep}"):
        execute_run(req)


def test_two_sites_need_mutual_tls_unless_told_otherwise(tmp_path: Path) -> None:
    from sim.errors import ConfigError

    req = RunRequest(
        config="A4",
        duration_s=1.0,
        runs_dir=tmp_path / "runs",
        options={"model": "toy", "endpoint": f"tcp/127.0.0.1:{free_port()}"},
    )
    with pytest.raises(ConfigError, match="two sites need mutual TLS"):
        execute_run(req)


def test_run_through_a_router_with_the_remote_node_at_it(tmp_path: Path, procs: list) -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    procs.append(_start("router", "--listen", ep, "--insecure"))
    procs.append(
        _start("node", "I", "--mode", "client", "--connect", ep, "--wait", "60", "--insecure")
    )
    req = RunRequest(
        config="N0",
        duration_s=3.0,
        runs_dir=tmp_path / "runs",
        config_file=configs_file(tmp_path),
        options={"model": "toy", "router": ep, "remote": "I", "insecure": "1"},
    )
    run = load_run(execute_run(req))
    assert run.status == "complete" and len(run.signals) == 301
    assert run.meta["link"]["received"] == 301


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["node", "I"], "give --listen and/or --connect"),
        (["node", "II", "--listen", "127.0.0.1:7447"], "expected <proto>/<host>:<port>"),
        (
            ["node", "II", "--connect", "tcp/127.0.0.1:1", "--wait", "0.5", "--insecure"],
            "no run controller",
        ),
        (["node", "II", "--listen", "tcp/127.0.0.1:1"], "without mutual TLS anyone who reaches"),
        (
            ["node", "II", "--listen", "tcp/0.0.0.0:1", "--insecure"],
            "(every interface) needs mutual TLS",
        ),
        (["router", "--listen", "tcp/127.0.0.1:1"], "router: without mutual TLS"),
        (
            [
                "router",
                "--listen",
                "tcp/127.0.0.1:1",
                "--tls-cert",
                "/no/such.pem",
                "--tls-key",
                "/no/such.key",
            ],
            "/no/such.pem",
        ),
    ],
)
def test_cli_errors_are_one_line(args: list[str], needle: str) -> None:
    out = subprocess.run(_cmd(*args), capture_output=True, text=True, timeout=60, check=False)
    assert out.returncode == 2, out.stderr
    assert needle in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 or "waiting for a run" in out.stderr


def test_xilbench_run_rejects_an_unknown_option() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "console.cli", "run", "A2", "--option", "bogus=1"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "xilbench: error: unknown option 'bogus'; known: endpoint, remote, tls_root_ca, "
        "tls_cert, tls_key, appear_timeout_s, peer_timeout_s, model, router, can_interface, "
        "can_channel, can_bitrate, insecure, scheduling"
    ]
