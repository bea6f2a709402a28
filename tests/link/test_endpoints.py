"""Every interface is refused by what the endpoint means, not how it is spelled: each spelling
of the unspecified address that Zenoh (through ``getaddrinfo``) listens on everywhere is
refused without mutual TLS, with one line naming the endpoint; loopback still listens."""

from __future__ import annotations

import ipaddress
import subprocess
import sys
from dataclasses import replace

import pytest

from link.protocol.endpoints import endpoint_host, every_interface
from link.protocol.sessions import SessionOptions, check_trust, free_port
from sim.errors import ConfigError
from tests.linkhelp import SiteCA

EVERY_INTERFACE = [
    "tcp/0.0.0.0:7447",
    "tcp/0:7447",
    "tcp/00:7447",
    "tcp/0x0:7447",
    "tcp/0x00000000:7447",
    "tcp/00.0.0.0:7447",
    "tcp/000.000.000.000:7447",
    "tcp/0.0:7447",
    "tcp/0.0.0:7447",
    "tcp/[::]:7447",
    "tcp/[::0]:7447",
    "tcp/[0:0:0:0:0:0:0:0]:7447",
    "tcp/[0000::0000]:7447",
    "tcp/[::ffff:0.0.0.0]:7447",
    "tcp/[::ffff:0:0]:7447",
    "tls/0:7448",
    "udp/[::]:7447",
    "quic/0.0.0.0:7447",
    "tcp/0.0.0.0:7447#iface=lo",
    "tcp/[::]:7447?prio=1-7",
    "tcp/:7447",
]
LOOPBACK = [
    "tcp/127.0.0.1:7447",
    "tcp/127.1:7447",  # inet_aton's short form of 127.0.0.1
    "tcp/[::1]:7447",
    "tcp/localhost:7447",
    "tls/localhost:7448",
    "tcp/0.0.0.1:7447",  # in 0/8, but not the unspecified address
    "unixsock-stream//tmp/x.sock",
]


@pytest.mark.parametrize("endpoint", EVERY_INTERFACE)
def test_each_spelling_of_every_interface_is_refused(endpoint: str) -> None:
    addr = every_interface(endpoint)
    assert addr is not None and (addr.is_unspecified or addr == ipaddress.ip_address("::ffff:0:0"))
    with pytest.raises(ConfigError) as err:
        check_trust("node II", SessionOptions(listen=(endpoint,)), insecure=True)
    text = str(err.value)
    assert f"--listen {endpoint} (every interface) needs mutual TLS" in text
    assert "\n" not in text


@pytest.mark.parametrize("endpoint", LOOPBACK)
def test_loopback_and_named_hosts_are_not_every_interface(endpoint: str) -> None:
    assert every_interface(endpoint) is None
    check_trust("node II", SessionOptions(listen=(endpoint,)), insecure=True)  # warned only


def test_mutual_tls_may_listen_everywhere(test_ca: SiteCA) -> None:
    mutual = SessionOptions(listen=("tcp/0:7447",), tls=test_ca.tls("siteb"))
    check_trust("node II", mutual, insecure=False)
    server_only = replace(test_ca.tls("siteb"), mutual=False)  # no client certificates
    with pytest.raises(ConfigError, match="every interface"):
        check_trust("node II", replace(mutual, tls=server_only), insecure=True)


def test_host_parsing() -> None:
    assert endpoint_host("tcp/[::1]:7447") == "::1"
    assert endpoint_host("tcp/0x0:7447#iface=eth0") == "0x0"
    assert endpoint_host("unixsock-stream//run/x.sock") is None


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", *args], capture_output=True, text=True, timeout=60, check=False
    )


@pytest.mark.slow
@pytest.mark.parametrize("host", ["0", "00.0.0.0", "[::0]", "[0:0:0:0:0:0:0:0]"])
def test_node_and_router_refuse_every_interface_in_one_line(host: str) -> None:
    # Positive control first: the same command on loopback listens and waits for a run.
    ok = _run("link.node.process", "II", "--listen", f"tcp/[::1]:{free_port()}", "--insecure",
              "--wait", "0.3")  # fmt: skip
    assert ok.returncode == 2 and "waiting for a run" in ok.stderr, ok.stderr
    assert "no run controller contacted node II" in ok.stderr
    ep = f"tcp/{host}:{free_port()}"
    for cmd in (
        ("link.node.process", "II", "--listen", ep, "--insecure", "--wait", "5"),
        ("link.router", "--listen", ep, "--insecure", "--seconds", "5"),
    ):
        out = _run(*cmd)
        assert out.returncode == 2, out.stderr
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and f"--listen {ep} (every interface)" in lines[0], out.stderr
        assert "waiting for a run" not in out.stderr and "listening" not in out.stdout
