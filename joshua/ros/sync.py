"""Latest message per topic, with stamps and age checks: the small message_filters equivalent.

There is no message_filters wheel for the PyPI ROS 2 build, and a control loop wants the *newest*
value of every input rather than exact time alignment, so the node keeps one `Entry` per topic:
the decoded value, the message's header stamp (or the receipt time when it has none) and the
receipt time. A cycle takes a consistent `snapshot()` of all topics under one lock, and
`check_fresh()` tells whether every required topic has a message no older than the age limit.

Ages are measured on the node's clock: `now - stamp`, where `stamp` is the header stamp when the
message has a non-zero one (so the age covers the sensor → node path, as in message_filters) and
the receipt time otherwise (std_msgs/String, or publishers that leave the stamp empty). A stamp
from a clock far ahead of ours (skew, or sim time against wall time) would make every message look
fresh; `check_fresh` therefore also takes the receipt time into account and uses the older of the
two ages.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Entry:
    value: Any  # decoded payload (numpy arrays, text, ...)
    stamp: float  # header stamp (s) if the message had one, else the receipt time
    received: float  # receipt time (s, same clock as stamp)
    count: int  # messages accepted on this topic so far
    has_header_stamp: bool = True

    def age(self, now: float) -> float:
        """Seconds since the message was stamped (or received, whichever is older)."""
        return max(now - self.stamp, now - self.received)


class LatestCache:
    """Thread-safe latest-value-per-topic store. Subscription callbacks `put`, the cycle reads."""

    def __init__(self, clock: Callable[[], float] = time.time):
        self._clock = clock
        self._lock = threading.Lock()
        self._entries: dict[str, Entry] = {}
        self._counts: dict[str, int] = {}
        self._rejected: dict[str, int] = {}
        self._listeners: list[Callable[[str, Entry], None]] = []

    def now(self) -> float:
        return self._clock()

    def put(self, topic: str, value: Any, stamp: float | None = None, received: float | None = None) -> Entry:
        received = self._clock() if received is None else received
        with self._lock:
            count = self._counts.get(topic, 0) + 1
            self._counts[topic] = count
            entry = Entry(value, received if stamp is None else stamp, received, count, stamp is not None)
            self._entries[topic] = entry
        for listener in self._listeners:
            listener(topic, entry)
        return entry

    def reject(self, topic: str) -> int:
        """Count a malformed message on `topic` (it never reaches the cache). Returns the count."""
        with self._lock:
            self._rejected[topic] = self._rejected.get(topic, 0) + 1
            return self._rejected[topic]

    def add_listener(self, listener: Callable[[str, Entry], None]) -> None:
        """Called (in the subscriber's thread) after every put: how on_message triggers are made."""
        self._listeners.append(listener)

    def get(self, topic: str) -> Entry | None:
        with self._lock:
            return self._entries.get(topic)

    def snapshot(self, topics: Iterable[str] | None = None) -> dict[str, Entry]:
        """The current entries of `topics` (all when None), taken together under one lock."""
        with self._lock:
            if topics is None:
                return dict(self._entries)
            return {t: self._entries[t] for t in topics if t in self._entries}

    def counts(self) -> dict[str, int]:
        with self._lock:
            return dict(self._counts)

    def rejected(self) -> dict[str, int]:
        with self._lock:
            return dict(self._rejected)

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()


def check_fresh(
    entries: dict[str, Entry], required: Iterable[str], max_age_s: float, now: float
) -> tuple[bool, str]:
    """(True, "") when every required topic has an entry no older than max_age_s (0 = no limit);
    otherwise (False, reason) naming the first topic that fails."""
    for topic in required:
        entry = entries.get(topic)
        if entry is None:
            return False, f"no message yet on {topic}"
        if max_age_s > 0:
            age = entry.age(now)
            if age > max_age_s:
                return False, f"stale input on {topic} (older than {max_age_s * 1e3:.0f} ms)"
    return True, ""


def stale_ages_ms(entries: dict[str, Entry], required: Iterable[str], now: float) -> dict[str, float]:
    """Age in ms of each required topic's entry (inf when missing): for logs and diagnostics."""
    return {t: (entries[t].age(now) * 1e3 if t in entries else float("inf")) for t in required}
