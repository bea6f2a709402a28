"""free_port: never the same port twice, within a process or across parallel processes."""

import os
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from host import ports
from host.ports import LOOPBACK, _read_taken, free_port
from host.private_tmp import private_dir

CHILD = "from host.ports import free_port\nprint(' '.join(str(free_port()) for _ in range(25)))"


def test_successive_ports_are_distinct_and_bindable() -> None:
    got = [free_port() for _ in range(50)]
    assert len(set(got)) == 50
    with socket.socket() as s:
        s.bind((LOOPBACK, got[-1]))


def test_parallel_processes_never_get_the_same_port() -> None:
    procs = [
        subprocess.Popen([sys.executable, "-c", CHILD], stdout=subprocess.PIPE, text=True)
        for _ in range(4)
    ]
    ports = [int(p) for proc in procs for p in proc.communicate(timeout=60)[0].split()]
    ports += [free_port() for _ in range(10)]
    assert len(ports) == 110 and len(set(ports)) == len(ports)


def test_a_garbled_registry_is_only_a_hint(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # a private folder of its own
    reg = private_dir() / ports.REGISTRY_NAME
    reg.write_bytes(b"junk\n70000 1\n\xff\xfe 12\n5000 abc\n")
    p = free_port()
    fd = os.open(reg, os.O_RDWR)
    try:
        assert set(_read_taken(fd)) == {p}  # junk dropped, the new port kept
    finally:
        os.close(fd)
