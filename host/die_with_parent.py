"""``python -m host.die_with_parent PID [--realtime] ARGS...``: exec ``python ARGS...`` that dies
with ``PID``; with ``--realtime`` in a real-time scheduling class where the OS permits it
(``host.realtime``; kept across ``exec`` and by the threads the program starts).

The embedded bench's processes belong to the process that started them (a Module II node). If
that process is killed (``kill -9``) its clean-up never runs; with this prelude the kernel
sends SIGTERM to the child the moment its parent dies (Linux ``PR_SET_PDEATHSIG``, kept across
``exec``), so no server or emulator is left behind. Done in the child rather than in a
``preexec_fn``, which is unsafe in a parent with threads (Zenoh's, the bench client's).
Elsewhere than Linux it only execs. The child ignores SIGINT (see ``main``).
"""

from __future__ import annotations

import os
import signal
import sys

PR_SET_PDEATHSIG = 1
REALTIME_FLAG = "--realtime"


def main(argv: list[str]) -> None:
    parent = int(argv[0])
    # A Ctrl-C at the terminal goes to the whole process group; the bench is its owner's to
    # stop (zero torque first, then SIGTERM), not the keyboard's. Ignored stays ignored
    # across exec, and Python does not install its handler over an ignored SIGINT.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM))
        if os.getppid() != parent:  # the parent died before the prctl: nothing to serve
            sys.exit(1)
    rest = argv[1:]
    if rest[:1] == [REALTIME_FLAG]:
        from host.realtime import claim

        rest = rest[1:]
        got = claim()
        if not got.realtime:
            print(f"bench process not real time: {got.note}", file=sys.stderr, flush=True)
    os.execv(sys.executable, [sys.executable, *rest])


if __name__ == "__main__":
    main(sys.argv[1:])
