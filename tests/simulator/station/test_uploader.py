"""Uploads out of the outbox, against a real HTTP server: what is sent and what each answer does."""

from __future__ import annotations

import hashlib
import logging

import pytest

from simulator.station import uploader
from simulator.station.outbox import Outbox
from tests.simulator.station.helpers import KEY, FakeHTTP


@pytest.fixture
def outbox(tmp_path):
    log = tmp_path / "session.soelog"
    log.write_bytes(b"log bytes")
    field = tmp_path / "field.npz"
    field.write_bytes(b"field bytes")
    image = tmp_path / "map.png"
    image.write_bytes(b"map bytes")
    box = Outbox(tmp_path / "outbox")
    for attempt in (12, 13):
        box.add(attempt, f"/station-api/attempts/{attempt}/result",
                {"attempt": attempt, "stats": {"time_s": 2.0}, "reason": "done", "stopped": None,
                 "station_version": "0.1.0", "build": "b"},
                {"log": log, "field": field, "map": image})
    return box


@pytest.mark.parametrize("status", [201, 200])
def test_a_stored_upload_is_delivered_with_its_parts_digest_and_key(outbox, status, caplog):
    caplog.set_level(logging.DEBUG)
    first = outbox.pending()[0]
    document = first.document
    with FakeHTTP([status]) as server:
        assert uploader.deliver(outbox, server.origin, KEY)
    assert outbox.pending() == []
    post = server.posts[0]
    assert post.path == "/station-api/attempts/12/result"
    assert post.headers["Authorization"] == f"Station {KEY}"
    assert post.headers["X-SOE-Result-SHA256"] == hashlib.sha256(document).hexdigest()
    assert post.parts["result"] == ("result.json", document)
    assert post.parts["log"] == ("session.soelog", b"log bytes")
    assert post.parts["field"] == ("field.npz", b"field bytes")
    assert post.parts["map"] == ("thickness_map.png", b"map bytes")
    assert [p.path for p in server.posts] == ["/station-api/attempts/12/result",
                                              "/station-api/attempts/13/result"]
    # the key is in the Authorization header only
    for post in server.posts:
        assert KEY not in post.path
        assert [name.lower() for name, value in post.headers.items() if KEY in value] == ["authorization"]
    assert KEY not in caplog.text


def test_a_conflict_is_refused_for_good_and_kept_with_the_servers_reason(outbox):
    with FakeHTTP([409, 201]) as server:
        assert uploader.deliver(outbox, server.origin, KEY)
    assert outbox.pending() == []
    (failed,) = outbox.failed_items()
    assert failed.attempt == 12
    assert (failed.path / "why.txt").read_text() == "HTTP 409: answer 409\n"


@pytest.mark.parametrize("status", [503, 401])
def test_a_server_error_or_refused_key_keeps_the_item_for_later_in_order(outbox, status):
    with FakeHTTP([status, 201]) as server:
        assert not uploader.deliver(outbox, server.origin, KEY)
        assert outbox.attempts() == [12, 13]  # stopped at the first: the order is kept
        assert uploader.deliver(outbox, server.origin, KEY)
    assert outbox.pending() == []
    assert [p.path.split("/")[3] for p in server.posts] == ["12", "12", "13"]


def test_no_server_keeps_the_item(outbox):
    with FakeHTTP() as server:
        origin = server.origin
    assert uploader.upload(outbox.pending()[0], origin, KEY, timeout_s=2).kind == uploader.RETRY
    assert outbox.attempts() == [12, 13]


def test_a_url_of_another_origin_is_never_sent_the_key():
    with pytest.raises(ValueError, match="not on the server"):
        uploader.same_origin_url("http://lms:8000", "http://elsewhere:8000/x")
    with pytest.raises(ValueError):
        uploader.same_origin_url("http://lms:8000", "//elsewhere/x")
    assert uploader.same_origin_url("http://lms:8000", "/a/b") == "http://lms:8000/a/b"


def test_download_fetches_with_the_key_and_a_missing_file_is_an_error(tmp_path):
    with FakeHTTP(files={"/env/abc.npz": b"environment"}) as server:
        target = uploader.download("/env/abc.npz", server.origin, KEY, tmp_path / "abc.npz")
        assert target.read_bytes() == b"environment"
        assert server.received[0].headers["Authorization"] == f"Station {KEY}"
        with pytest.raises(uploader.DownloadError, match="HTTP 404: no such file"):
            uploader.download("/env/missing.npz", server.origin, KEY, tmp_path / "m.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["abc.npz"]  # no partial file left
