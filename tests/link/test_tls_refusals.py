"""TLS refusals said in one line where they happen: a certificate out of its validity period,
one the root CA did not issue, or a key that is not the certificate's is refused at start by
the controller, a node and a router, naming the file; a remote node whose TLS refuses the
controller's (or is refused) is reported naming its endpoint within ``appear_timeout_s``,
with the reason, and the node's log says why too."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from link.plan.options import placement_from_options
from link.protocol.sessions import SessionOptions, TlsOptions, free_port, open_session
from link.protocol.tls_probe import tls_refusal
from link.run import RunRequest, execute_run
from sim.errors import ConfigError, LinkError
from tests.linkhelp import SiteCA, make_cert


@pytest.fixture(scope="module")
def odd(test_ca: SiteCA, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Certificates the handshake would refuse: expired, not yet valid, of another CA."""
    d = tmp_path_factory.mktemp("odd-certs")
    ca = test_ca.dir / "ca"
    make_cert(d, "sitea-expired", "ctl I", ca, days=(-3, -1))
    make_cert(d, "sitea-future", "ctl I", ca, days=(1, 3))
    make_cert(d, "siteb-expired", "II", ca, days=(-3, -1))
    make_cert(d, "router-expired", "router", ca, days=(-3, -1))
    make_cert(d, "old-ca", "old CA", None, days=(-3, -1))
    make_cert(d, "other-ca", "other CA", None)
    make_cert(d, "sitea-other", "ctl I", d / "other-ca")
    make_cert(d, "siteb-other", "II", d / "other-ca")
    make_cert(d, "sitea-elsewhere", "ctl I", ca, hosts=("sitea.example",))  # not localhost
    return d


def _tls(root: Path, cert: Path | None = None, key: Path | None = None) -> TlsOptions:
    return TlsOptions(root_ca=root, certificate=cert, private_key=key, mutual=cert is not None)


def _files(d: Path, stem: str) -> tuple[Path, Path]:
    return d / f"{stem}.pem", d / f"{stem}.key"


def test_each_side_refuses_what_a_handshake_would_refuse(test_ca: SiteCA, odd: Path) -> None:
    ca = test_ca.dir / "ca.pem"
    test_ca.tls("sitea").check()  # the control: a certificate of the CA, in its dates
    _tls(ca).check()  # a client that only trusts the CA
    cases = [
        (_tls(ca, *_files(odd, "sitea-expired")), r"sitea-expired.pem: 'CN=ctl I' expired on"),
        (_tls(ca, *_files(odd, "sitea-future")), r"sitea-future.pem: 'CN=ctl I' not valid before"),
        (
            _tls(ca, *_files(odd, "sitea-other")),
            r"sitea-other.pem: not issued by the root CA .*ca.pem \(its issuer is 'CN=other CA'\)",
        ),
        (
            _tls(ca, test_ca.dir / "sitea.pem", test_ca.dir / "siteb.key"),
            r"siteb.key: not the key of certificate .*sitea.pem",
        ),
        (_tls(odd / "old-ca.pem"), r"TLS root CA .*old-ca.pem: 'CN=old CA' expired on"),
    ]
    for tls, match in cases:
        with pytest.raises(ConfigError, match=match) as err:
            tls.check()
        assert "\n" not in str(err.value)


def test_the_controller_refuses_an_expired_certificate_before_any_folder(
    tmp_path: Path, test_ca: SiteCA, odd: Path
) -> None:
    ep = f"tls/localhost:{free_port()}"
    good = {"endpoint": ep, **test_ca.options("sitea")}
    placement_from_options(good)  # the control
    cert, key = _files(odd, "sitea-expired")
    req = RunRequest(
        config="A4",
        duration_s=1.0,
        runs_dir=tmp_path / "runs",
        options={"model": "toy", **good, "tls_cert": str(cert), "tls_key": str(key)},
    )
    with pytest.raises(ConfigError, match=f"{cert}: 'CN=ctl I' expired on"):
        execute_run(req)
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


def _run(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", *args], capture_output=True, text=True, timeout=timeout, check=False
    )


@pytest.mark.slow
def test_a_node_and_a_router_refuse_an_expired_certificate_at_start(
    test_ca: SiteCA, odd: Path
) -> None:
    ca = str(test_ca.dir / "ca.pem")
    ep = f"tls/localhost:{free_port()}"
    # The control: the same command with a valid certificate listens and waits for a run.
    ok = _run("link.node.process", "II", "--listen", ep, *test_ca.args("siteb"), "--wait", "0.3")
    assert ok.returncode == 2 and "waiting for a run" in ok.stderr, ok.stderr
    for cmd, stem in (
        (("link.node.process", "II", "--listen", ep, "--wait", "5"), "siteb-expired"),
        (("link.router", "--listen", ep, "--seconds", "5"), "router-expired"),
    ):
        cert, key = _files(odd, stem)
        out = _run(*cmd, "--tls-root-ca", ca, "--tls-cert", str(cert), "--tls-key", str(key))
        assert out.returncode == 2, out.stderr
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and f"{cert}: " in lines[0] and "expired on" in lines[0], lines


@pytest.mark.slow
def test_a_handshake_says_which_side_refused_which_certificate(test_ca: SiteCA, odd: Path) -> None:
    """Against a real Zenoh TLS listener (site B's certificate of the test CA)."""
    ep = f"tls/localhost:{free_port()}"
    ca = test_ca.dir / "ca.pem"
    listener = open_session(SessionOptions(listen=(ep,), tls=test_ca.tls("siteb")))
    try:
        assert tls_refusal(ep, test_ca.tls("sitea")) is None  # the control: accepted
        theirs = tls_refusal(ep, _tls(ca, *_files(odd, "sitea-other")))
        assert theirs == f"{ep} refused this side's certificate: alert unknown ca"
        expired = tls_refusal(ep, _tls(ca, *_files(odd, "sitea-expired")))
        assert expired == f"{ep} refused this side's certificate: alert certificate expired"
        ours = tls_refusal(ep, _tls(odd / "other-ca.pem", *_files(odd, "sitea-other")))
        assert ours is not None and ours.startswith(f"this side refused the certificate of {ep}")
        assert "unable to get local issuer certificate" in ours
    finally:
        listener.close()
    assert tls_refusal(ep, test_ca.tls("sitea")) == f"nothing listens at {ep}"


@pytest.mark.slow
def test_a_remote_node_of_another_ca_is_reported_by_its_endpoint_in_time(
    tmp_path: Path, test_ca: SiteCA, odd: Path
) -> None:
    """Site B's node trusts another CA and shows its certificate: the controller names that
    endpoint and the reason after ``appear_timeout_s`` (not its local node after 30 s), and
    site B's log says it refused a certificate."""
    ep = f"tls/localhost:{free_port()}"
    cert, key = _files(odd, "siteb-other")
    log = tmp_path / "site-b.log"
    with open(log, "wb") as out:
        node = subprocess.Popen(
            [sys.executable, "-m", "link.node", "II", "--listen", ep, "--wait", "60",
             "--tls-root-ca", str(odd / "other-ca.pem"), "--tls-cert", str(cert),
             "--tls-key", str(key)],
            stdout=out, stderr=subprocess.STDOUT,
        )  # fmt: skip
    try:
        deadline = time.monotonic() + 30
        while "waiting for a run" not in log.read_text() and time.monotonic() < deadline:
            time.sleep(0.1)
        req = RunRequest(
            config="A4",
            duration_s=1.0,
            runs_dir=tmp_path / "runs",
            options={
                "model": "toy",
                "endpoint": ep,
                "appear_timeout_s": "3",
                **test_ca.options("sitea"),
            },
        )
        t0 = time.monotonic()
        with pytest.raises(LinkError) as err:
            execute_run(req)
        took = time.monotonic() - t0
    finally:
        node.terminate()
        node.wait(20)
    text = str(err.value)
    assert text.startswith(f"node II did not appear at {ep} within 3 s: "), text
    assert f"this side refused the certificate of {ep}: unable to get local issuer" in text
    assert 3 <= took < 25, took
    site_b = log.read_text()
    assert "zenoh_link_tls" in site_b and ("UnknownCA" in site_b or "UnknownIssuer" in site_b)


@pytest.mark.slow
def test_a_local_node_refused_by_tls_is_told_after_appear_timeout(
    tmp_path: Path, test_ca: SiteCA, odd: Path
) -> None:
    """A site certificate that does not name localhost (where the controller and its local
    node listen between sites): the local node never appears; the reason comes after
    ``appear_timeout_s``, not after the 30 s a local node may take to start."""
    ep = f"tls/localhost:{free_port()}"
    node = subprocess.Popen(
        [sys.executable, "-m", "link.node", "II", "--listen", ep, *test_ca.args("siteb"),
         "--wait", "60"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    cert, key = _files(odd, "sitea-elsewhere")
    req = RunRequest(
        config="A4",
        duration_s=1.0,
        runs_dir=tmp_path / "runs",
        options={
            "model": "toy",
            "endpoint": ep,
            "appear_timeout_s": "4",
            **test_ca.options("sitea"),
            "tls_cert": str(cert),
            "tls_key": str(key),
        },
    )
    try:
        t0 = time.monotonic()
        with pytest.raises(LinkError) as err:
            execute_run(req)
        took = time.monotonic() - t0
    finally:
        node.terminate()
        node.wait(20)
    text = str(err.value)
    assert text.startswith("node I did not appear at tls/localhost:") and "within 4 s: " in text
    assert "this side refused the certificate of tls/localhost:" in text
    assert "not valid for 'localhost'" in text, text
    assert took < 25, took
