"""Helpers for the link tests: an observer that keeps events, a configurations file, a test
CA with site certificates, polling for a condition."""

from __future__ import annotations

import re
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from link.protocol.sessions import TlsOptions
from link.run import SampleBatch

EXTRA_CONFIGS = """
[N0]
location = "same"
delay = "0"
environment = "two nodes, no delay"
coupling = "network"
link = "none"
drivetrain = "model"
criterion = "A1"

[R1]
location = "same"
delay = "replayed"
environment = "replay of an earlier run"
coupling = "network"
link = "replay:{replay}"
drivetrain = "model"
criterion = "A1"
"""


def wait_until(predicate: Callable[[], object], timeout_s: float, every_s: float = 0.01) -> bool:
    """Poll ``predicate`` until it holds (True) or ``timeout_s`` has passed (False).

    For what must happen, ``assert wait_until(...)`` waits no longer than it takes; for what
    must not, ``assert not wait_until(...)`` fails as soon as it does happen, and a pass means
    it did not within a window the test chose after a positive control."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() >= deadline:
            return bool(predicate())
        time.sleep(every_s)
    return True


def configs_file(tmp: Path, replay: Path | str = "none") -> Path:
    path = tmp / "configs.toml"
    path.write_text(EXTRA_CONFIGS.format(replay=replay))
    return path


class Recorder:
    """A RunObserver that keeps everything and can signal the first samples."""

    def __init__(self) -> None:
        self.events: list[tuple[str, str]] = []
        self.rows = 0
        self.link: list[SampleBatch] = []
        """What ``on_link`` brought: roundtrips and loop health as they arrived."""
        self.run_id: str | None = None
        self.started = threading.Event()
        self.samples = threading.Event()
        self.finished: tuple[str, Any] | None = None

    def on_start(self, run_id: str, run_dir: Path, duration_s: float) -> None:
        self.run_id = run_id

    def on_link(self, batch: SampleBatch) -> None:
        self.link.append(batch)

    def on_samples(self, batch: SampleBatch) -> None:
        self.rows += len(batch.time_s)
        if self.rows >= 100:
            self.samples.set()

    def on_event(self, level: str, text: str) -> None:
        self.events.append((level, text))
        if "started (" in text:
            self.started.set()

    def on_finish(self, status: str, reason: str | None) -> None:
        self.finished = (status, reason)

    def pid(self, role: str) -> int:
        for _, text in self.events:
            m = re.match(rf"started node {role} \(pid (\d+)\)", text)
            if m:
                return int(m.group(1))
        raise AssertionError(f"no pid for node {role} in {self.events}")

    def endpoints(self) -> list[str]:
        return [m.group(1) for _, t in self.events if (m := re.search(r" on (tcp/\S+)", t))]


SITE_CERTS = {"sitea": "ctl I", "siteb": "II", "router": "router", "stranger": "localhost"}
"""Test certificates (file stem → common name): site A runs the controller and Module I, site
B Module II (``link.protocol.keys.cert_name``), a router; ``stranger`` is a valid certificate of the
same CA whose name speaks for no participant."""


@dataclass(frozen=True)
class SiteCA:
    """A CA and one certificate per ``SITE_CERTS`` entry, all for localhost / 127.0.0.1."""

    dir: Path

    def tls(self, site: str) -> TlsOptions:
        """``site``'s mutual-TLS options as a session takes them."""
        return TlsOptions(
            root_ca=self.dir / "ca.pem",
            certificate=self.dir / f"{site}.pem",
            private_key=self.dir / f"{site}.key",
            mutual=True,
        )

    def args(self, site: str) -> list[str]:
        """``site``'s ``--tls-*`` options (a node's or a router's command line)."""
        return [
            "--tls-root-ca",
            str(self.dir / "ca.pem"),
            "--tls-cert",
            str(self.dir / f"{site}.pem"),
            "--tls-key",
            str(self.dir / f"{site}.key"),
        ]

    def options(self, site: str) -> dict[str, str]:
        """``site``'s ``--option tls_*`` of ``xilbench run``."""
        return {
            "tls_root_ca": str(self.dir / "ca.pem"),
            "tls_cert": str(self.dir / f"{site}.pem"),
            "tls_key": str(self.dir / f"{site}.key"),
        }


def make_test_ca(d: Path, names: dict[str, str] = SITE_CERTS) -> SiteCA:
    """The README's openssl commands: a CA, then per file stem a key and a certificate signed
    by the CA with that common name, for localhost and 127.0.0.1."""

    def openssl(*args: str) -> None:
        subprocess.run(["openssl", *args], cwd=d, check=True, capture_output=True)

    openssl(
        "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2",
        "-keyout", "ca.key", "-out", "ca.pem", "-subj", "/CN=xilbench test CA",
    )  # fmt: skip
    (d / "ext.cnf").write_text(
        "subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\n"
    )
    for stem, name in names.items():
        openssl(
            "req", "-newkey", "rsa:2048", "-nodes", "-keyout", f"{stem}.key",
            "-out", f"{stem}.csr", "-subj", f"/CN={name}",
        )  # fmt: skip
        openssl(
            "x509", "-req", "-in", f"{stem}.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
            "-CAcreateserial", "-days", "2", "-out", f"{stem}.pem", "-extfile", "ext.cnf",
        )  # fmt: skip
    return SiteCA(d)


def make_cert(
    d: Path,
    stem: str,
    name: str,
    issuer: Path | None,
    *,
    days: tuple[float, float] = (-1.0, 2.0),
    hosts: tuple[str, ...] = ("localhost", "127.0.0.1"),
) -> None:
    """``<stem>.pem``/``.key`` made with cryptography: a certificate for ``hosts`` named
    ``name``, valid from ``days[0]`` to ``days[1]`` days from now (one in the
    past: expired), signed by ``<issuer>.pem`` with ``<issuer>.key`` (a CA, as
    ``make_test_ca``'s ``ca``), or a CA of its own if ``issuer`` is None."""
    import datetime as dt
    import ipaddress

    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    if issuer is None:
        ca_name, ca_key = subject, key
    else:
        ca_cert = x509.load_pem_x509_certificate(issuer.with_suffix(".pem").read_bytes())
        loaded = serialization.load_pem_private_key(issuer.with_suffix(".key").read_bytes(), None)
        ca_name, ca_key = ca_cert.subject, loaded  # type: ignore[assignment]
    now = dt.datetime.now(dt.UTC)
    builder = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(ca_name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now + dt.timedelta(days=days[0]))
        .not_valid_after(now + dt.timedelta(days=days[1]))
        .add_extension(x509.BasicConstraints(ca=issuer is None, path_length=None), critical=True)
    )
    if issuer is not None:
        san: list[x509.GeneralName] = []
        for host in hosts:
            try:
                san.append(x509.IPAddress(ipaddress.ip_address(host)))
            except ValueError:
                san.append(x509.DNSName(host))
        builder = builder.add_extension(x509.SubjectAlternativeName(san), critical=False)
    cert = builder.sign(ca_key, hashes.SHA256())  # type: ignore[arg-type]
    (d / f"{stem}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    (d / f"{stem}.key").write_bytes(
        key.private_bytes(
            serialization.Encoding.PEM,
            serialization.PrivateFormat.PKCS8,
            serialization.NoEncryption(),
        )
    )


class SampleTap:
    """Real ``zenoh.Sample`` objects for driving callbacks by hand: a session with no
    endpoints (nothing leaves the process) that delivers its own puts and liveliness tokens to
    its own subscribers, and hands back each sample (``zenoh.Sample`` has no constructor)."""

    def __init__(self) -> None:
        from link.protocol.sessions import SessionOptions, open_session

        self.session = open_session(SessionOptions())
        self._got: list[Any] = []
        self._cond = threading.Condition()
        self.session.declare_subscriber("xil/**", self._add)
        self.session.liveliness().declare_subscriber("xil/**", self._add)

    def _add(self, sample: Any) -> None:
        with self._cond:
            self._got.append(sample)
            self._cond.notify_all()

    def _next(self, timeout_s: float = 5.0) -> Any:
        with self._cond:
            if not self._cond.wait_for(lambda: self._got, timeout_s):
                raise AssertionError(f"no sample within {timeout_s} s")
            return self._got.pop(0)

    def put(self, key_expr: str, data: bytes) -> Any:
        """The sample a subscriber of ``key_expr`` gets for ``data``."""
        self.session.put(key_expr, data)
        return self._next()

    def token(self, key_expr: str) -> tuple[Any, Any]:
        """The liveliness samples of a token that appears and then goes (PUT, DELETE)."""
        token = self.session.liveliness().declare_token(key_expr)
        appeared = self._next()
        token.undeclare()
        return appeared, self._next()

    def close(self) -> None:
        self.session.close()
