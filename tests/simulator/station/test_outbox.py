"""The outbox keeps finished attempts on disk, complete or not at all, until they are delivered."""

from __future__ import annotations

import json

import pytest

from simulator.station.outbox import Outbox, OutboxError, OutboxFull, sha256_file


def _document(attempt: int) -> dict:
    return {"attempt": attempt, "stats": {"time_s": 2.0, "sprayed_m3": 0.01}, "reason": "time_s >= 2 reached",
            "stopped": None, "station_version": "0.1.0", "build": "abc"}


@pytest.fixture
def parts(tmp_path):
    log = tmp_path / "session.soelog"
    log.write_bytes(b"SOELOG\x00" * 100)
    image = tmp_path / "map.png"
    image.write_bytes(b"\x89PNG fake")
    return {"log": log, "map": image}


def test_an_item_holds_the_document_its_parts_and_their_digests(tmp_path, parts):
    outbox = Outbox(tmp_path / "outbox")
    item = outbox.add(12, "/station-api/attempts/12/result", _document(12), parts)
    assert item.path.name == "000001-attempt-12"
    document = json.loads(item.document)
    assert document["files"] == {"log": sha256_file(parts["log"]), "map": sha256_file(parts["map"])}
    assert item.part("log").read_bytes() == parts["log"].read_bytes()
    assert item.part("field") is None
    assert item.upload_url == "/station-api/attempts/12/result"
    assert outbox.pending() == [item]


def test_items_come_out_oldest_first_and_survive_a_reopen(tmp_path, parts):
    outbox = Outbox(tmp_path / "outbox")
    for attempt in (30, 7, 19):
        outbox.add(attempt, f"/u/{attempt}", _document(attempt), parts)
    reopened = Outbox(tmp_path / "outbox")
    assert reopened.attempts() == [30, 7, 19]
    reopened.delivered(reopened.pending()[0])
    assert reopened.attempts() == [7, 19]
    assert [i.ordinal for i in reopened.pending()] == [2, 3]
    # a new item goes after the others even once the first is gone
    assert reopened.add(5, "/u/5", _document(5), parts).ordinal == 4


def test_a_folder_a_crash_left_half_written_is_never_an_item_and_is_cleaned(tmp_path, parts):
    root = tmp_path / "outbox"
    Outbox(root).add(1, "/u/1", _document(1), parts)
    half = root / ".tmp-deadbeef"
    half.mkdir()
    (half / "result.json").write_text('{"attempt": 2')
    stray = root / "notes"  # not the item pattern
    stray.mkdir()
    outbox = Outbox(root)
    assert not half.exists()
    assert outbox.attempts() == [1]


def test_a_bad_document_or_missing_part_leaves_nothing_behind(tmp_path, parts):
    outbox = Outbox(tmp_path / "outbox")
    with pytest.raises(OutboxError, match="not a valid upload"):
        outbox.add(3, "/u/3", {**_document(3), "stats": {"no_such_metric": 1.0}}, parts)
    with pytest.raises(OutboxError, match="cannot write"):
        outbox.add(3, "/u/3", _document(3), {"log": tmp_path / "missing.soelog"})
    with pytest.raises(OutboxError, match="lacks 'log'"):
        outbox.add(3, "/u/3", _document(3), {"map": parts["map"]})
    assert outbox.pending() == []
    assert sorted(p.name for p in outbox.root.iterdir()) == []


def test_a_refused_item_is_kept_under_failed_with_the_reason(tmp_path, parts):
    outbox = Outbox(tmp_path / "outbox")
    item = outbox.add(4, "/u/4", _document(4), parts)
    moved = outbox.failed(item, "HTTP 409: another result is stored")
    assert outbox.pending() == []
    assert moved.path.parent.name == "failed"
    assert (moved.path / "why.txt").read_text() == "HTTP 409: another result is stored\n"
    assert json.loads(moved.document)["attempt"] == 4
    assert outbox.add(5, "/u/5", _document(5), parts).ordinal == 2  # ordinals are never reused


def test_a_full_outbox_refuses_clearly_and_drops_nothing(tmp_path, parts):
    outbox = Outbox(tmp_path / "outbox", max_items=2)
    outbox.add(1, "/u/1", _document(1), parts)
    outbox.add(2, "/u/2", _document(2), parts)
    with pytest.raises(OutboxFull, match="already holds 2 undelivered attempts.*attempt 3"):
        outbox.add(3, "/u/3", _document(3), parts)
    assert outbox.attempts() == [1, 2]
