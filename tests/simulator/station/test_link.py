"""The link on its own, against a fake LMS: a refused key, a silent server, the send buffer."""

from __future__ import annotations

import logging
import random
import time

import pytest

from simulator.station.link import (
    BACKOFF_CAP_S,
    CLOSE_REASONS,
    OFFLINE,
    ONLINE,
    Link,
    _Outgoing,
    _Queued,
    backoff_delay,
)
from simulator.station.outbox import Outbox
from tests.simulator.station.helpers import KEY, FakeLMS


def _link(lms, tmp_path) -> Link:
    return Link(f"ws://127.0.0.1:{lms.port}/ws/station/", lms.origin, KEY, Outbox(tmp_path / "outbox"),
                capabilities=["autopilot", "headless"], station_version="0.1.0", build="test")


def test_backoff_is_full_jitter_doubling_to_the_cap():
    rng = random.Random(1)
    for failures, ceiling in ((0, 0.5), (1, 1.0), (3, 4.0), (6, 30.0), (40, 30.0)):
        delays = [backoff_delay(failures, rng) for _ in range(200)]
        assert 0 <= min(delays) and max(delays) <= ceiling
        assert max(delays) > 0.8 * ceiling  # spread over the whole range, not bunched


def test_a_refused_key_is_said_clearly_and_retried_at_the_cap(tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="soe.station")
    with FakeLMS(hello_close=4401) as lms:
        link = _link(lms, tmp_path)
        link.start()
        try:
            state = lms.wait_for(lambda: link.state if link.state.phase == OFFLINE else None, 20, "offline")
            assert state.retry_at - time.monotonic() == pytest.approx(BACKOFF_CAP_S, abs=1.0)
            assert CLOSE_REASONS[4401] in caplog.text
            assert "get a new key from your instructor" in state.describe()
        finally:
            link.stop(flush_s=0)
    assert KEY not in caplog.text


def test_a_server_that_stops_answering_heartbeats_is_left_and_reconnected(tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="soe.station")
    with FakeLMS(heartbeat_s=1, answer_heartbeats=False) as lms:
        link = _link(lms, tmp_path)
        link.start()
        try:
            lms.wait_for(lambda: link.state.phase == ONLINE, 20, "online")
            started = time.monotonic()
            lms.wait_for(lambda: len(lms.frames("hello")) >= 2, 20, "a reconnect")
            assert 1.5 <= time.monotonic() - started <= 6  # about two heartbeat intervals
            assert "no answer from the server" in caplog.text
        finally:
            link.stop(flush_s=0)


def test_the_buffer_keeps_the_newest_live_frame_and_drops_events_before_calls():
    buffer = _Outgoing(max_queued=3)
    buffer.put(_Queued("attempt.started", {}, "s-1"))
    for n in range(4):
        buffer.put(_Queued("event", {"n": n}))
    buffer.put_live(_Queued("live", {"n": 1}))
    buffer.put_live(_Queued("live", {"n": 2}))
    sent = []
    while (item := buffer.first()) is not None:
        sent.append((item.kind, item.payload.get("n")))
        buffer.done(item)
    assert sent == [("attempt.started", None), ("event", 2), ("event", 3), ("live", 2)]
    assert buffer.dropped_events == 2
