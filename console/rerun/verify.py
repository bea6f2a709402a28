"""Is an .rrd file whole? Checked before an export or a comparison is renamed into place.

Two checks, both needed: ``rerun rrd verify`` (the pinned CLI decodes every message) and
opening the file's footer with ``rr.chunk.RrdReader`` — a file cut short by a few bytes still
decodes message by message, but it has lost its footer, which the SDK always writes last.
"""

from __future__ import annotations

import subprocess
import warnings
from collections.abc import Iterable
from pathlib import Path

from console.viewer import rerun_binary
from sim.errors import RunStoreError


def verify_rrd(path: Path, recording_ids: Iterable[str] = ()) -> None:
    """Raise ``RunStoreError`` unless ``path`` is a complete recording holding
    ``recording_ids``."""
    import rerun as rr

    proc = subprocess.run(
        [str(rerun_binary()), "rrd", "verify", str(path)],
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["unknown error"])[0]
        raise RunStoreError(f"{path}: the recording does not verify: {last}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # "no footer/manifest" comes as a warning first
            reader = rr.chunk.RrdReader(str(path))
            found = {e.recording_id for e in reader.recordings()}
            for entry in reader.recordings():
                reader.store(store=entry)  # needs the footer
    except (RuntimeError, OSError, ValueError, Warning) as err:
        raise RunStoreError(f"{path}: the recording is incomplete: {err}") from err
    missing = set(recording_ids) - found
    if missing:
        raise RunStoreError(f"{path}: the recording lacks {', '.join(sorted(missing))}")
