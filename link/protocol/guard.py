"""Message integrity on both ends of the wire: sealing what a participant sends, checking what
it receives, and counting what it refuses.

* ``Sealer`` / ``SealedSession`` — every message a participant puts is sealed with the run's
  key (``wire.WireKey``): its sender and a sequence number strictly increasing per kind are
  stamped into the header under one lock per kind, held through the put, so that the order on
  the wire is the order of the numbers.
* ``Guard`` — every message received is checked in this order: the tag (``forged``), the
  structure and run (``malformed``), the sender the key expression promises (``forged``) and
  the sequence number per sender and kind (``replayed``); only then is it handed on.
* ``BadInput`` — the counts by category, reported in run.json (``bad_input``); any forged or
  replayed message, or more than ``SUSPECT_BAD_MESSAGES`` bad ones, makes the run suspect.
* ``safe_callback`` — no exception escapes a Zenoh callback (Zenoh would only print it): it is
  counted (``callback_errors``) and told once.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Container
from typing import Any

import zenoh

from link.protocol import wire as w

CATEGORIES = ("forged", "replayed", "malformed", "unexpected", "out_of_range", "callback_errors")
"""What a receiver refuses: no valid tag or the wrong sender; a sequence number seen before;
not a message of this protocol and run; the wrong kind for its key; records or rows outside
the run's exchanges; an error inside a callback."""
SUSPECT_BAD_MESSAGES = 10
"""More bad messages than this in one run (any category) make it suspect; one forged or
replayed message does."""


class BadInput:
    """Counts of refused input by category (thread-safe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.counts: dict[str, int] = dict.fromkeys(CATEGORIES, 0)

    def add(self, category: str, n: int = 1) -> None:
        with self._lock:
            self.counts[category] += n

    def total(self) -> int:
        with self._lock:
            return sum(self.counts.values())

    def as_dict(self) -> dict[str, int]:
        with self._lock:
            return dict(self.counts)


def merge_counts(*parts: dict[str, Any] | None) -> dict[str, int]:
    """Several participants' counts added up (unknown categories from the wire are ignored)."""
    out = dict.fromkeys(CATEGORIES, 0)
    for part in parts:
        for cat in CATEGORIES:
            value = (part or {}).get(cat, 0)
            if isinstance(value, int) and value > 0:
                out[cat] += value
    return out


def suspect_reasons(counts: dict[str, int]) -> list[str]:
    """Why a run with these counts is suspect (empty: it is not)."""
    reasons = []
    for cat in ("forged", "replayed"):
        if counts.get(cat, 0):
            reasons.append(f"{counts[cat]} {cat} message(s)")
    total = sum(counts.values())
    if total > SUSPECT_BAD_MESSAGES:
        reasons.append(f"{total} bad messages (more than {SUSPECT_BAD_MESSAGES})")
    return reasons


class Sealer:
    """One participant's outgoing seal: its sender id and a sequence counter per kind."""

    def __init__(self, key: w.WireKey, sender: w.Sender) -> None:
        self.key = key
        self.sender = sender
        self._locks = {k: threading.Lock() for k in w.Kind}
        self._seq = dict.fromkeys(w.Kind, 0)
        self._bytes = dict.fromkeys(w.Kind, 0)

    def put(self, put: Callable[..., Any], key_expr: str | None, data: bytes, **kw: Any) -> None:
        """Seal ``data`` (an ``encode_*`` message) and hand it to ``put`` in sequence order."""
        kind = w.Kind(data[3])
        with self._locks[kind]:
            self._seq[kind] += 1
            sealed = self.key.seal(data, self.sender, self._seq[kind])
            self._bytes[kind] += len(sealed)
            if key_expr is None:
                put(sealed, **kw)
            else:
                put(key_expr, sealed, **kw)

    def stats(self) -> dict[str, list[int]]:
        """Messages and bytes sealed per kind (DONE's ``sealed``, for the benchmarks)."""
        return {k.name: [self._seq[k], self._bytes[k]] for k in w.Kind if self._seq[k]}


class SealedPublisher:
    __slots__ = ("_pub", "_sealer")

    def __init__(self, pub: zenoh.Publisher, sealer: Sealer) -> None:
        self._pub, self._sealer = pub, sealer

    def put(self, data: bytes, **kw: Any) -> None:
        self._sealer.put(self._pub.put, None, data, **kw)

    def undeclare(self) -> None:
        self._pub.undeclare()


class SealedSession:
    """A Zenoh session whose puts are sealed; everything else is the session's."""

    def __init__(self, session: zenoh.Session, sealer: Sealer) -> None:
        self.session = session
        self.sealer = sealer

    def put(self, key_expr: str, data: bytes, **kw: Any) -> None:
        self.sealer.put(self.session.put, key_expr, data, **kw)

    def declare_publisher(self, key_expr: str, **kw: Any) -> SealedPublisher:
        return SealedPublisher(self.session.declare_publisher(key_expr, **kw), self.sealer)

    def declare_subscriber(self, key_expr: str, handler: Any, **kw: Any) -> zenoh.Subscriber:
        return self.session.declare_subscriber(key_expr, handler, **kw)

    def liveliness(self) -> zenoh.Liveliness:
        return self.session.liveliness()


class Guard:
    """The receiving checks of one participant in one run (thread-safe)."""

    def __init__(self, key: w.WireKey, run_id: str | None, on_bad: Callable[[str], None]) -> None:
        self.key = key
        self.run_id = run_id
        self.on_bad = on_bad
        self._lock = threading.Lock()
        self._last: dict[tuple[w.Sender, w.Kind], int] = {}

    def open(self, payload: bytes, senders: Container[w.Sender]) -> w.Message | None:
        """The message if it passes every check, else None (counted)."""
        try:
            msg = self.key.open(payload, self.run_id)
        except w.BadMacError:
            self.on_bad("forged")
            return None
        except w.DecodeError:
            self.on_bad("malformed")
            return None
        h = msg.header
        if h.sender not in senders:
            self.on_bad("forged")  # sealed, but not where this sender publishes
            return None
        if not self.fresh(h.sender, h.kind, h.seq):
            self.on_bad("replayed")
            return None
        return msg

    def fresh(self, sender: w.Sender, kind: w.Kind, seq: int) -> bool:
        """Whether ``seq`` is newer than every one seen from ``sender`` for ``kind``."""
        with self._lock:
            if seq <= self._last.get((sender, kind), 0):
                return False
            self._last[sender, kind] = seq
            return True


def safe_callback(
    fn: Callable[[zenoh.Sample], None],
    bad: Callable[[str], None],
    log: Callable[[str], None] | None = None,
) -> Callable[[zenoh.Sample], None]:
    """``fn`` for a Zenoh subscriber: an exception is counted (and logged once), never raised."""
    told = False

    def callback(sample: zenoh.Sample) -> None:
        nonlocal told
        try:
            fn(sample)
        except Exception as err:
            bad("callback_errors")
            if log is not None and not told:
                told = True
                log(f"error in the handler of {sample.key_expr}: {type(err).__name__}: {err}")

    return callback
