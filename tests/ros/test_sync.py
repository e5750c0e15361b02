"""joshua.ros.sync: latest value per topic, and the freshness rule a cycle applies."""

from __future__ import annotations

import threading

from joshua.ros.sync import LatestCache, check_fresh


class FakeClock:
    def __init__(self, now: float = 100.0):
        self.now = now

    def __call__(self) -> float:
        return self.now


def test_latest_wins_and_counts():
    clock = FakeClock()
    cache = LatestCache(clock)
    cache.put("/a", 1, stamp=99.0)
    cache.put("/a", 2, stamp=99.5)
    entry = cache.get("/a")
    assert (entry.value, entry.stamp, entry.received, entry.count) == (2, 99.5, 100.0, 2)
    assert cache.get("/b") is None
    assert cache.snapshot(["/a", "/b"]).keys() == {"/a"}
    assert cache.reject("/a") == 1 and cache.rejected() == {"/a": 1}


def test_check_fresh_reasons():
    clock = FakeClock(100.0)
    cache = LatestCache(clock)
    ok, reason = check_fresh(cache.snapshot(), ["/joints"], 0.5, clock())
    assert not ok and reason == "no message yet on /joints"
    cache.put("/joints", 0, stamp=99.8)
    assert check_fresh(cache.snapshot(), ["/joints"], 0.5, clock()) == (True, "")
    clock.now = 100.4  # 0.6 s after the stamp
    ok, reason = check_fresh(cache.snapshot(), ["/joints"], 0.5, clock())
    assert not ok and reason == "stale input on /joints (older than 500 ms)"
    assert check_fresh(cache.snapshot(), ["/joints"], 0.0, clock()) == (True, "")  # 0 = no age limit


def test_stamp_from_a_clock_ahead_does_not_look_fresh_forever():
    clock = FakeClock(100.0)
    cache = LatestCache(clock)
    cache.put("/joints", 0, stamp=1000.0)  # stamped by a clock 900 s ahead
    clock.now = 101.0
    ok, reason = check_fresh(cache.snapshot(), ["/joints"], 0.5, clock())
    assert not ok and "stale" in reason  # receipt time is 1 s old


def test_no_header_uses_receipt_time():
    clock = FakeClock(100.0)
    cache = LatestCache(clock)
    entry = cache.put("/task", "pick", stamp=None)
    assert entry.stamp == 100.0 and not entry.has_header_stamp


def test_listener_and_threads():
    cache = LatestCache()
    seen = []
    cache.add_listener(lambda topic, entry: seen.append((topic, entry.count)))

    def writer(topic):
        for i in range(500):
            cache.put(topic, i)

    threads = [threading.Thread(target=writer, args=(f"/t{k}",)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert cache.counts() == {f"/t{k}": 500 for k in range(4)}
    assert len(seen) == 2000
