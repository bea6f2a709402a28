"""A run's secrets: the message key and the Zenoh user-password credentials, fresh per run.

The controller makes them (``RunSecret.fresh``) and hands them to the node processes it starts
through an inherited pipe (``--secret-fd``), never on a command line or in a file another user
could read. A remote node gets only the message key, inside the HELLO over its mutual-TLS
session. The credentials are for Zenoh's own user-password authentication
(``transport/auth/usrpwd``): a local session without them is refused by every participant.
"""

from __future__ import annotations

import json
import os
import secrets
from dataclasses import dataclass

from link.protocol.sessions import UsrPwd
from link.protocol.wire import DecodeError, WireKey
from sim.errors import ConfigError

WHO = ("ctl", "I", "II")
MAX_SECRET_BYTES = 4096


@dataclass(frozen=True)
class RunSecret:
    key: WireKey
    passwords: dict[str, str]
    """Zenoh user (``ctl``, ``I``, ``II``) → password; empty between sites (mutual TLS)."""

    @classmethod
    def fresh(cls) -> RunSecret:
        return cls(WireKey.fresh(), {who: secrets.token_hex(24) for who in WHO})

    def usrpwd(self, who: str) -> UsrPwd:
        """``who``'s credential, accepting the other participants of the run."""
        return UsrPwd(user=who, password=self.passwords[who], dictionary=dict(self.passwords))

    def to_bytes(self) -> bytes:
        return json.dumps({"key": self.key.hex(), "passwords": self.passwords}).encode()

    @classmethod
    def from_bytes(cls, data: bytes) -> RunSecret:
        try:
            obj = json.loads(data)
            key = WireKey.from_hex(obj["key"])
            pw = obj["passwords"]
            if not (isinstance(pw, dict) and set(pw) in (set(WHO), set())):
                raise ValueError("passwords for ctl, I and II (or none, between sites) expected")
            if not all(isinstance(v, str) and v.isalnum() for v in pw.values()):
                raise ValueError("passwords must be letters and digits")
        except (ValueError, KeyError, TypeError, DecodeError) as err:
            raise ConfigError(f"run secret: {err}") from None
        return cls(key, {str(k): str(v) for k, v in pw.items()})

    def pipe(self) -> int:
        """A pipe's read end (inheritable) holding the secret; the caller closes it after the
        child has started."""
        r, wfd = os.pipe()
        try:
            os.write(wfd, self.to_bytes())  # far below the pipe's buffer: never blocks
        finally:
            os.close(wfd)
        os.set_inheritable(r, True)
        return r


def read_secret_fd(fd: int) -> RunSecret:
    """The secret from an inherited pipe (``--secret-fd``); the descriptor is closed."""
    try:
        chunks = []
        while chunk := os.read(fd, MAX_SECRET_BYTES):
            chunks.append(chunk)
            if sum(map(len, chunks)) > MAX_SECRET_BYTES:
                raise ConfigError(f"--secret-fd {fd}: more than {MAX_SECRET_BYTES} bytes")
    except OSError as err:
        raise ConfigError(f"--secret-fd {fd}: {err.strerror}") from None
    finally:
        try:
            os.close(fd)
        except OSError:
            pass
    return RunSecret.from_bytes(b"".join(chunks))
