"""What the message seal costs: the CPU time of sealing and checking one message of a given
size (``link.protocol.wire.WireKey``), and over all messages a run's nodes sealed (DONE's
``sealed``)."""

from __future__ import annotations

import time
from typing import Any

from link.protocol import wire as w

RID = "20261216-000000-A2-abcd"


def seal_and_check_s(size: int, repeat: int = 2000) -> float:
    """Seconds to seal one message of ``size`` bytes and check it once (best of 3)."""
    key = w.WireKey.fresh()
    head = w.encode_text(w.Kind.STOP, RID, 0, 0, 0, "")
    data = head + bytes(max(0, size - len(head) - w.TAG_SIZE))
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(repeat):
            key.verify(key.seal(data, w.Sender.I, 1))
        best = min(best, (time.perf_counter() - t0) / repeat)
    return best


def run_mac_seconds(sites: list[dict[str, Any]]) -> tuple[float, int]:
    """CPU seconds the seal and one check cost over every message the nodes sent, and the
    number of messages (each kind at its mean size)."""
    total, count = 0.0, 0
    for site in sites:
        for n, nbytes in (site.get("sealed") or {}).values():
            if n:
                total += n * seal_and_check_s(nbytes // n, repeat=max(50, min(2000, n)))
                count += n
    return total, count
