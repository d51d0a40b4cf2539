"""The sink's throttle and drop-oldest queue: exact counts."""

from __future__ import annotations

import pytest

from services.rerun_sink.flow import DropOldest, Throttle


def test_the_throttle_keeps_one_message_per_period_of_stamps_per_topic() -> None:
    th = Throttle({"scan": 0.1, "pose": 0.0})
    stamps = [0.0, 0.03, 0.06, 0.1, 0.12, 0.25]
    kept = [t for t in stamps if th.keep("scan", t)]
    assert kept == [0.0, 0.1, 0.25]
    assert th.throttled == {"scan": 3}
    assert all(th.keep("pose", t) for t in stamps)  # period 0: every message
    assert all(th.keep("goal", t) for t in stamps)  # no period given: every message


def test_a_stamp_that_goes_back_starts_the_throttle_over() -> None:
    th = Throttle({"scan": 1.0})
    assert th.keep("scan", 50.0)
    assert not th.keep("scan", 50.5)
    assert th.keep("scan", 0.2)  # the sender restarted
    assert not th.keep("scan", 0.4)


def test_a_full_queue_drops_the_oldest_and_counts_it() -> None:
    q: DropOldest[int] = DropOldest(3, Throttle({}))
    for i in range(5):
        q.offer("pose", float(i), i)
    assert len(q) == 3
    assert q.counts.dropped == 2
    assert q.take(2) == [2, 3]
    assert q.take(10) == [4]
    assert q.take(10) == []
    assert (q.counts.offered, q.counts.taken, q.counts.throttled) == (5, 3, 0)


def test_throttled_messages_never_enter_the_queue() -> None:
    q: DropOldest[float] = DropOldest(100, Throttle({"scan": 0.5}))
    for i in range(80):
        q.offer("scan", i / 8, i / 8)  # 8 Hz for 10 s (stamps exact in binary)
    assert q.counts.throttled == 60
    assert q.take(100) == [k / 2 for k in range(20)]


def test_capacity_must_be_positive() -> None:
    with pytest.raises(ValueError, match="capacity"):
        DropOldest(0, Throttle({}))
