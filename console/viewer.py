"""Where a live run's Rerun stream goes: a viewer the user names, or one served on loopback.

``ViewerServer`` starts the ``rerun`` binary of the pinned rerun-sdk (``rerun_cli``) with
``--serve-web --bind 127.0.0.1``: its gRPC proxy and web viewer listen on loopback only (the
SDK's own ``serve_grpc``/``serve_web_viewer`` bind all interfaces). The binary itself is
started and stopped, not the ``rerun`` Python wrapper, whose death would leave it running.
"""

from __future__ import annotations

import os
import socket
import subprocess
import time
from pathlib import Path
from types import TracebackType
from urllib.parse import quote, urlsplit

from host.ports import LOOPBACK, free_port
from sim.errors import LinkError


def rerun_binary() -> Path:
    import rerun_cli

    return Path(rerun_cli.__file__).parent / "rerun"


def _connectable(host: str, port: int, timeout_s: float) -> OSError | None:
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return None
    except OSError as err:
        return err


VIEWER_SCHEMES = ("rerun+http", "rerun+https", "rerun")
"""What the SDK's gRPC sink accepts (``http://`` and a path other than ``/proxy`` it refuses
with a bare "invalid endpoint" once the run has started)."""


def viewer_url_problem(url: str) -> str | None:
    """What is wrong with a viewer URL, in words (``None``: it has the form the SDK takes)."""
    try:
        parts = urlsplit(url)
        port = parts.port
    except ValueError:
        return "not a URL; expected rerun+http://HOST:PORT/proxy"
    if parts.scheme not in VIEWER_SCHEMES:
        return "expected rerun+http://HOST:PORT/proxy (scheme rerun+http, rerun+https or rerun)"
    if not parts.hostname or port is None:
        return "expected rerun+http://HOST:PORT/proxy (host and port are needed)"
    if parts.path.rstrip("/") != "/proxy" or parts.query or parts.fragment:
        return "expected rerun+http://HOST:PORT/proxy (the path must be /proxy)"
    return None


def check_viewer_url(url: str, timeout_s: float = 2.0) -> None:
    """Fail now, with a one-line reason, if ``url`` is malformed or nothing listens there."""
    problem = viewer_url_problem(url)
    if problem is not None:
        raise LinkError(f"Rerun viewer {url!r}: {problem}")
    parts = urlsplit(url)
    assert parts.hostname is not None and parts.port is not None
    err = _connectable(parts.hostname, parts.port, timeout_s)
    if err is not None:
        reason = err.strerror or type(err).__name__
        raise LinkError(f"Rerun viewer {url}: cannot connect ({reason})")


class ViewerServer:
    """A Rerun web viewer and gRPC proxy on 127.0.0.1, for as long as this object runs."""

    def __init__(self, grpc_port: int = 0, web_port: int = 0) -> None:
        self.grpc_port = grpc_port or free_port()
        self.web_port = web_port or free_port()
        self.process: subprocess.Popen[bytes] | None = None

    @property
    def grpc_url(self) -> str:
        """What the SDK connects to (``rr.GrpcSink(url)``) and a native viewer opens."""
        return f"rerun+http://{LOOPBACK}:{self.grpc_port}/proxy"

    @property
    def web_url(self) -> str:
        """What a browser opens to watch the stream."""
        return f"http://{LOOPBACK}:{self.web_port}/?url={quote(self.grpc_url, safe='')}"

    def start(self, timeout_s: float = 10.0) -> ViewerServer:
        cmd = [
            str(rerun_binary()),
            "--serve-web",
            "--bind", LOOPBACK,
            "--port", str(self.grpc_port),
            "--web-viewer-port", str(self.web_port),
            "--server-memory-limit", "25%",
        ]  # fmt: skip
        env = os.environ | {"RERUN_ANALYTICS": "0"}
        try:
            self.process = subprocess.Popen(
                cmd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )  # fmt: skip
        except OSError as err:
            raise LinkError(f"cannot start the Rerun viewer {cmd[0]}: {err.strerror}") from err
        deadline = time.monotonic() + timeout_s
        while _connectable(LOOPBACK, self.grpc_port, 0.2) is not None:
            if self.process.poll() is not None or time.monotonic() > deadline:
                self.stop()
                raise LinkError(f"the Rerun viewer did not come up on {LOOPBACK}:{self.grpc_port}")
            time.sleep(0.05)
        return self

    def stop(self) -> None:
        if self.process is None:
            return
        self.process.terminate()
        try:
            self.process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self.process = None

    def __enter__(self) -> ViewerServer:
        return self.start()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:  # fmt: skip
        self.stop()
