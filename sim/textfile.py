"""Reading an operator's input file (a preset, a cycle) as bytes: bounded in size before it
is read, decoded as UTF-8 with an error that names the file and where the bad byte is."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from sim.errors import ConfigError


def read_limited(path: Path, limit: int, what: str) -> bytes:
    """The bytes of ``path``, a regular file of at most ``limit`` bytes (a FIFO or a device
    would block or never end; a huge file would be read whole before anything is checked)."""
    source = str(path)
    try:
        # O_NONBLOCK: opening a FIFO for reading would otherwise wait for a writer.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
        with os.fdopen(fd, "rb") as file:
            info = os.fstat(fd)
            if not stat.S_ISREG(info.st_mode):
                raise ConfigError(f"{source}: cannot read {what}: not a regular file")
            if info.st_size > limit:
                raise ConfigError(
                    f"{source}: {what} file is {info.st_size:,} bytes, more than the "
                    f"{limit:,} accepted"
                )
            data = file.read(limit + 1)  # a file growing meanwhile is cut at the limit
    except OSError as err:
        raise ConfigError(f"{source}: cannot read {what}: {err.strerror or err}") from err
    if len(data) > limit:
        raise ConfigError(f"{source}: {what} file is more than the {limit:,} bytes accepted")
    return data


def decode_text(source: str, data: bytes) -> str:
    """``data`` as UTF-8 text (a leading byte-order mark, as spreadsheets write it, dropped)."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        raise ConfigError(
            f"{source}: not UTF-8 text (byte 0x{data[err.start]:02x} on line {line})"
        ) from err
