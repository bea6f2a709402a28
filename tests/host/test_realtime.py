"""The paced loops' claim on the CPU (``host.realtime``): granted where the OS permits it,
refused with its reason where it does not, and undone when the loop ends."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading

import pytest

from host.realtime import LOOP_PRIORITY, SWITCH_INTERVAL_S, claim, paced

linux_only = pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux scheduling")


def _policy(tid: int = 0) -> tuple[int, int]:
    return os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority


@linux_only
def test_paced_block_claims_every_thread_and_restores_them() -> None:
    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)
    other.start()
    assert other.native_id is not None
    before = (_policy(), _policy(other.native_id), sys.getswitchinterval())
    with paced() as got:
        if not got.realtime:  # an unprivileged machine: then the reason must be said
            assert "not permitted" in got.note
        else:
            # The loop's thread and the one that shares the interpreter with it.
            assert _policy() == (os.SCHED_FIFO, LOOP_PRIORITY)
            assert _policy(other.native_id) == (os.SCHED_FIFO, LOOP_PRIORITY)
        assert sys.getswitchinterval() == pytest.approx(SWITCH_INTERVAL_S)
    assert (_policy(), _policy(other.native_id), sys.getswitchinterval()) == before
    stop.set()


def test_not_asked_is_time_sharing_and_says_so() -> None:
    got = claim(want=False)
    assert not got.realtime and got.policy == "SCHED_OTHER" and "not asked" in got.note


CHILD = """
import json, os
from host.realtime import claim
os.setgid(65534); os.setuid(65534)  # nobody: no CAP_SYS_NICE, RLIMIT_RTPRIO 0
got = claim()
print(json.dumps([got.as_dict(), os.sched_getscheduler(0)]))
"""


@linux_only
@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to drop to an unprivileged user")
def test_refused_claim_is_reported_and_leaves_the_thread_as_it_was() -> None:
    out = subprocess.run(
        [sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=30, check=True
    )
    got, policy = json.loads(out.stdout)
    assert got["policy"] == "SCHED_OTHER" and got["priority"] == 0
    assert "SCHED_FIFO not permitted" in got["note"] and "CAP_SYS_NICE" in got["note"]
    assert policy == os.SCHED_OTHER
