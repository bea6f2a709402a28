"""Start the embedded bench: the software bench on a CAN bus of its own.

``embedded_bench()`` is what a real-time ``xilbench run B1`` uses when no CAN adapter is given:
a bridge (``hw.unix_bridge``: python-can-remote's protocol on a Unix socket in a private 0700
folder, for this user only) relaying a ``virtual`` bus, and the bench emulator
(``python -m hw.service``) as its own process on that bridge, so that its watchdog outlives a
dead node. Both are stopped (SIGTERM, then SIGKILL after a grace period)
when the context ends, even on errors.

``lockstep_bench()`` is the software bench in virtual time (accelerated runs): the emulator on
a private python-can ``virtual`` channel of this process, answering each command frame when
the client pumps it after the send (``hw.service.LockstepPump``) — the same frames, DBC,
counters and checksums, without a process or thread hand-off per exchange (each cost more
than the exchange itself on a busy machine). ``embedded_bench(lockstep=True)`` is the same
over the remote bus with the emulator in its own process; the two give identical runs.
``hw.session.BenchSession`` holds one of them, with its client, for a node's run.
"""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import can

from host.die_with_parent import REALTIME_FLAG
from host.private_tmp import PrivateTmpError, make_private_dir, remove_private_dir, temporary_file
from hw.bus import BRIDGE_INTERFACE, DEFAULT_BITRATE, BusSpec, open_bus
from hw.client import DEFAULT_CLIENT, BenchDrivetrain, ClientConfig
from hw.emulator import DEFAULT_WATCHDOG_S, EmulatorConfig
from hw.scaling import BenchScaling
from hw.service import READY_LINE, LockstepPump
from sim.errors import BenchError

STARTUP_TIMEOUT_S = 20.0
LOCKSTEP_NEEDS_SOFTWARE_BENCH = (
    "the bench on {where} runs in real time only: virtual time (accelerated mode) needs the "
    "built-in software bench (no --can-interface), or use --mode realtime"
)
STOP_GRACE_S = 5.0
SOCKET_NAME = "can.sock"
MAX_SOCKET_PATH = 107
"""Longest path a Unix socket may have on Linux (``sun_path`` is 108 bytes with its NUL)."""


def _wait_for_socket(proc: subprocess.Popen[bytes], path: Path, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise BenchError(f"bench bridge on {path} exited with status {proc.returncode}")
        with (
            contextlib.suppress(OSError),
            socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as probe,
        ):
            probe.settimeout(0.2)
            probe.connect(str(path))
            return
        time.sleep(0.05)
    raise BenchError(f"bench bridge on {path} not listening after {timeout_s} s")


def stop_process(proc: subprocess.Popen[bytes], grace_s: float = STOP_GRACE_S) -> int:
    """SIGTERM, wait ``grace_s``, then SIGKILL; returns the exit status."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=grace_s)
    return int(proc.returncode)


def _with_parent(cmd: list[str], realtime: bool = False) -> list[str]:
    """``cmd`` (``python -m ...``) behind ``host.die_with_parent``: it dies with this process;
    ``realtime``: in a real-time scheduling class where permitted (``host.realtime``)."""
    flag = [REALTIME_FLAG] if realtime else []
    return [sys.executable, "-m", "host.die_with_parent", str(os.getpid()), *flag, *cmd[1:]]


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    # Make the child import the same xilbench as this process, installed or not.
    root = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


@dataclass(frozen=True)
class BridgeServer:
    """A running bench bridge (``hw.unix_bridge``) on a Unix socket only this user can reach."""

    path: Path
    """The socket, in a fresh 0700 folder of the per-user private temporary folder."""
    pid: int

    def spec(self, bitrate: int = DEFAULT_BITRATE) -> BusSpec:
        """The bus of this bridge, for ``open_bus`` (and the emulator's command line)."""
        return BusSpec(interface=BRIDGE_INTERFACE, channel=str(self.path), bitrate=bitrate)


def _socket_path() -> tuple[Path, Path]:
    """A fresh private folder and the socket path in it (``BenchError`` if too long)."""
    try:
        folder = make_private_dir("bench-")
    except (PrivateTmpError, OSError) as err:
        raise BenchError(f"cannot make a private folder for the bench bridge: {err}") from err
    path = folder / SOCKET_NAME
    if len(os.fsencode(path)) > MAX_SOCKET_PATH:
        remove_private_dir(folder)
        raise BenchError(
            f"{path}: longer than a Unix socket path may be ({MAX_SOCKET_PATH} bytes); "
            "set TMPDIR to a shorter folder"
        )
    return folder, path


@contextlib.contextmanager
def bridge_server(
    *,
    bitrate: int = DEFAULT_BITRATE,
    log_path: Path | None = None,
    realtime: bool = False,
) -> Iterator[BridgeServer]:
    """The bench bridge over a ``virtual`` bus on a private Unix socket, removed at the end
    (``realtime``: its process in a real-time scheduling class where permitted, as the
    emulator's). The socket's path is on the bridge's and the emulator's command lines (``ps``
    shows it to everyone): harmless, its folder is 0700 and the bridge checks the peer's uid.
    """
    folder, path = _socket_path()
    cmd = [
        sys.executable, "-m", "hw.unix_bridge", "--socket", str(path), f"--bitrate={bitrate}",
    ]  # fmt: skip
    # The bridge logs every connection; keep it out of the operator's terminal.
    sink: IO[bytes] | int = subprocess.DEVNULL
    try:
        sink = open(log_path, "wb") if log_path else subprocess.DEVNULL
        proc = subprocess.Popen(
            _with_parent(cmd, realtime), stdout=sink, stderr=subprocess.STDOUT, env=_child_env()
        )
    except OSError as err:
        if not isinstance(sink, int):
            sink.close()
        remove_private_dir(folder)
        raise BenchError(f"cannot start the bench bridge on {path}: {err}") from err
    try:
        _wait_for_socket(proc, path, STARTUP_TIMEOUT_S)
        yield BridgeServer(path=path, pid=proc.pid)
    finally:
        stop_process(proc)
        if not isinstance(sink, int):
            sink.close()
        remove_private_dir(folder)


def emulator_command(
    spec: BusSpec, *, timeout_ms: float, seed: int, log: Path | None, lockstep: bool = False
) -> list[str]:
    """The command line of the bench emulator process."""
    cmd = [
        sys.executable, "-m", "hw.service", "--interface", spec.interface,
        "--channel", spec.channel, "--bitrate", str(spec.bitrate),
        "--timeout-ms", f"{timeout_ms:g}", "--seed", str(seed),
    ]  # fmt: skip
    if log is not None:
        cmd += ["--log", str(log)]
    if lockstep:
        cmd.append("--lockstep")
    return cmd


@contextlib.contextmanager
def emulator_process(
    spec: BusSpec,
    *,
    timeout_ms: float = DEFAULT_WATCHDOG_S * 1000.0,
    seed: int = 0,
    log: Path | None = None,
    extra_args: Sequence[str] = (),
    stderr_path: Path | None = None,
    lockstep: bool = False,
) -> Iterator[subprocess.Popen[bytes]]:
    """The software bench as a process on ``spec``; returns once it reports ready."""
    cmd = [
        *emulator_command(spec, timeout_ms=timeout_ms, seed=seed, log=log, lockstep=lockstep),
        *extra_args,
    ]
    # stderr goes to a file, not a pipe: nobody drains a pipe while the run goes on.
    try:
        errors = open(stderr_path, "w+b") if stderr_path else temporary_file()
    except (PrivateTmpError, OSError) as err:
        raise BenchError(f"cannot start the bench emulator on {spec.describe()}: {err}") from err
    try:
        proc = subprocess.Popen(
            # In real time the bench's frames keep their period on a busy machine; in lock
            # step the emulator computes as fast as it can and must not own a core.
            _with_parent(cmd, realtime=not lockstep),
            stdout=subprocess.PIPE,
            stderr=errors,
            env=_child_env(),
        )
    except OSError as err:
        errors.close()
        raise BenchError(f"cannot start the bench emulator on {spec.describe()}: {err}") from err
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline().decode(errors="replace")
        if READY_LINE not in line:
            stop_process(proc)
            errors.seek(0)
            err_text = errors.read().decode(errors="replace").strip()
            last = err_text.splitlines()[-1] if err_text else line.strip() or "no output"
            raise BenchError(f"bench emulator on {spec.describe()} did not start: {last}")
        yield proc
    finally:
        stop_process(proc)
        if proc.stdout is not None:
            proc.stdout.close()
        errors.close()


@dataclass(frozen=True)
class EmbeddedBench:
    """The running embedded bench: where the client connects."""

    spec: BusSpec
    """Bus of the bench (``unix``: the bridge's socket)."""
    server_path: Path
    """The bridge's socket (in a 0700 folder: this user's processes only)."""
    server_pid: int
    emulator_pid: int


@contextlib.contextmanager
def embedded_bench(
    *,
    timeout_ms: float = DEFAULT_WATCHDOG_S * 1000.0,
    seed: int = 0,
    bitrate: int = DEFAULT_BITRATE,
    server_log: Path | None = None,
    can_log: Path | None = None,
    emulator_log: Path | None = None,
    lockstep: bool = False,
) -> Iterator[EmbeddedBench]:
    """Bench bridge + bench emulator on a private Unix socket, stopped when the block ends.

    ``emulator_log`` keeps the emulator's standard error (its fault reports) in a file;
    ``lockstep`` starts it in virtual time.
    """
    with bridge_server(bitrate=bitrate, log_path=server_log, realtime=not lockstep) as server:
        spec = server.spec(bitrate)
        with emulator_process(
            spec,
            timeout_ms=timeout_ms,
            seed=seed,
            log=can_log,
            stderr_path=emulator_log,
            lockstep=lockstep,
        ) as proc:
            yield EmbeddedBench(
                spec=spec, server_path=server.path, server_pid=server.pid, emulator_pid=proc.pid
            )


@dataclass(frozen=True)
class LockstepBench:
    """The software bench in virtual time on a private ``virtual`` channel of this process."""

    spec: BusSpec
    """Its channel."""
    pump: LockstepPump
    """Answers the commands waiting on the bench's side (the client calls it after a send)."""

    def client_bus(self) -> can.BusABC | None:
        """The client's bus: the bench answers on it as it sends (``LockstepBus``); None
        with ``LOCKSTEP_OVER_VIRTUAL_BUS``: the client opens ``spec`` and pumps."""
        return None if LOCKSTEP_OVER_VIRTUAL_BUS else self.pump.client_bus()


LOCKSTEP_OVER_VIRTUAL_BUS = False
"""The client of an in-process lock step sends over the ``virtual`` channel (python-can's
copies and queue) instead of ``LockstepBus``: the path before it, kept as the lock-step
benchmark's baseline. The frames are the same either way."""


@contextlib.contextmanager
def lockstep_bench(
    *, seed: int = 0, timeout_ms: float = DEFAULT_WATCHDOG_S * 1000.0
) -> Iterator[LockstepBench]:
    """The software bench in lock step on a private ``virtual`` channel, closed at the end."""
    spec = BusSpec(interface="virtual", channel=f"minihil-lockstep-{uuid.uuid4().hex}")
    bus = open_bus(spec)
    try:
        config = EmulatorConfig(watchdog_s=timeout_ms / 1000.0, seed=seed)
        yield LockstepBench(spec=spec, pump=LockstepPump(bus, config))
    finally:
        bus.shutdown()


@contextlib.contextmanager
def bench_drivetrain(
    scaling: BenchScaling,
    spec: BusSpec | None = None,
    *,
    config: ClientConfig = DEFAULT_CLIENT,
    can_log: Path | None = None,
    seed: int = 0,
    timeout_ms: float = DEFAULT_WATCHDOG_S * 1000.0,
    pump: Callable[[], None] | None = None,
    bus: can.BusABC | None = None,
) -> Iterator[BenchDrivetrain]:
    """The drivetrain for configurations B1–B3: the bench client, connected and reset.

    With ``spec`` None the software bench is started here (the embedded default) and stopped
    afterwards; otherwise the client connects to the bench at ``spec`` (a real adapter).
    ``can_log`` (``.blf``/``.asc``) records the client's traffic next to the run. ``bus``:
    already open on ``spec`` (a lock-step bench's ``client_bus``).
    """
    with contextlib.ExitStack() as stack:
        if spec is None:
            spec = stack.enter_context(embedded_bench(timeout_ms=timeout_ms, seed=seed)).spec
        client = BenchDrivetrain.open(spec, scaling, config, log_path=can_log, pump=pump, bus=bus)
        stack.callback(client.close)
        yield client
