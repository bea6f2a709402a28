"""The one place where xilbench keeps files in the system temporary folder.

The temporary folder (``/tmp``) is shared with every local user, and many machines run with
``fs.protected_symlinks = 0``: a name there that another user can guess (``/tmp/xilbench-…``)
may already be a symlink to one of our files, and an ``open(O_CREAT)`` would follow it and
truncate the target with our rights. So everything goes into one directory per user,
``<tmp>/xilbench-<uid>``, created 0700 and checked every time it is used: a real directory (not
a symlink), owned by us, no group or other access. Anything else is refused with one line
(``PrivateTmpError``) instead of being used or "repaired" — it is not ours to delete. Inside it,
files are opened relative to the directory's descriptor with ``O_NOFOLLOW`` (and ``O_EXCL``
where a fresh file is meant), so a swap of the path after the check changes nothing.

Standard library only: ``hw``, ``link`` and ``console`` all use it.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from sim.errors import XilbenchError

DIR_MODE = 0o700
FILE_MODE = 0o600


class PrivateTmpError(XilbenchError):
    """The per-user temporary directory is not safe to use (names it and why)."""


class PrivateTmpUnavailableError(PrivateTmpError):
    """The per-user temporary directory cannot be made (a read-only or full temp folder): no
    one else's doing, so a caller with a fallback (the port registry) may carry on without."""


def base_dir() -> Path:
    """``<system temp folder>/xilbench-<uid>`` (not checked: see ``private_dir``)."""
    return Path(tempfile.gettempdir()) / f"xilbench-{os.getuid()}"


def _check(fd: int, path: Path) -> None:
    st = os.fstat(fd)
    if not stat.S_ISDIR(st.st_mode):
        raise PrivateTmpError(f"{path}: not a directory; refusing to use it (remove it)")
    if st.st_uid != os.getuid():
        raise PrivateTmpError(
            f"{path}: owned by uid {st.st_uid}, not by this user (uid {os.getuid()}); "
            "refusing to use it (another user may have planted it: remove it)"
        )
    if st.st_mode & 0o077:
        raise PrivateTmpError(
            f"{path}: mode {stat.S_IMODE(st.st_mode):04o} lets other users in; refusing to "
            "use it (chmod 700 it if it is yours, or remove it)"
        )


def _open_dir(path: Path) -> int:
    """A descriptor of ``path``, which must be a real directory (never a symlink's target)."""
    try:
        return os.open(path, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError as err:
        if os.path.islink(path):
            raise PrivateTmpError(
                f"{path}: is a symbolic link; refusing to follow it (remove it)"
            ) from err
        raise PrivateTmpUnavailableError(
            f"{path}: cannot open the private temporary folder: {err}"
        ) from err


@contextlib.contextmanager
def private_dir_fd() -> Iterator[tuple[int, Path]]:
    """The checked per-user directory, as an open descriptor and its path (closed after)."""
    path = base_dir()
    try:
        os.mkdir(path, DIR_MODE)  # mkdir never follows a symlink at ``path``
    except FileExistsError:
        pass
    except OSError as err:
        raise PrivateTmpUnavailableError(
            f"{path}: cannot create the private temporary folder: {err}"
        ) from err
    fd = _open_dir(path)
    try:
        _check(fd, path)
        yield fd, path
    finally:
        os.close(fd)


def private_dir() -> Path:
    """The per-user directory, created and checked (``PrivateTmpError`` if unsafe)."""
    with private_dir_fd() as (_fd, path):
        return path


def refuse_if_unsafe() -> None:
    """``PrivateTmpError`` if the per-user folder exists and is unsafe (before a run makes its
    folder: the refusal is one line, nothing half-made). One that cannot be made at all (a
    read-only temp folder) is not refused here: its users have their own fallbacks."""
    with contextlib.suppress(PrivateTmpUnavailableError):
        private_dir()


def open_private(name: str, flags: int, mode: int = FILE_MODE) -> int:
    """``os.open`` of ``name`` inside the private directory, never through a symlink.

    ``flags`` are the caller's (add ``os.O_EXCL`` for a file that must be new); ``O_NOFOLLOW``
    and ``O_CLOEXEC`` are always added. A symlink at ``name`` fails (``OSError`` ELOOP).
    """
    if "/" in name or name in ("", ".", ".."):
        raise ValueError(f"{name!r}: a plain file name is expected")
    with private_dir_fd() as (dfd, _path):
        fd = os.open(name, flags | os.O_NOFOLLOW | os.O_CLOEXEC, mode, dir_fd=dfd)
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_uid != os.getuid():
            raise OSError(f"{name}: not a regular file of this user")
    except BaseException:
        os.close(fd)
        raise
    return fd


def make_private_dir(prefix: str) -> Path:
    """A fresh 0700 directory inside the private one (``mkdtemp``: a name nobody else has)."""
    return Path(tempfile.mkdtemp(prefix=prefix, dir=private_dir()))


def make_private_file(prefix: str, suffix: str = "") -> tuple[int, Path]:
    """A fresh 0600 file inside the private directory (``mkstemp``: ``O_EXCL``)."""
    fd, name = tempfile.mkstemp(prefix=prefix, suffix=suffix, dir=private_dir())
    return fd, Path(name)


def remove_private_dir(path: Path) -> None:
    """Remove a directory made by ``make_private_dir`` (missing: nothing to do)."""
    shutil.rmtree(path, ignore_errors=True)


def temporary_file() -> IO[bytes]:
    """An anonymous file (``O_TMPFILE``: no name anyone could open) in the private directory."""
    return tempfile.TemporaryFile(dir=private_dir())
