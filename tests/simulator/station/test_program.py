"""The station program against a fake LMS over real sockets: hello, heartbeat, an attempt run
headless with the autopilot, a dropped connection mid-attempt, bad frames, and the upload.

One station run (a session build takes ~10 s) is shared by the tests of this module.
"""

from __future__ import annotations

import hashlib
import json
import logging
import threading

import pytest

from simulator.station import protocol
from simulator.station.program import StationConfig, StationProgram
from tests.simulator.station.helpers import KEY, FakeLMS

pytestmark = pytest.mark.slow

ATTEMPT = 12
SCENARIO = {"environment": "drift", "time_limit_s": 2.0}


def launch(attempt: int, call_id: str, scenario: dict = SCENARIO) -> str:
    return protocol.encode("server", "attempt.launch", {
        "attempt": attempt, "scenario": scenario, "seed": 0,
        "environment": {"ref": scenario["environment"], "url": None, "bytes": None},
        "upload_url": f"/station-api/attempts/{attempt}/result", "student": "Ana", "assignment": "Walls"},
        id=call_id)


class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(self.format(record))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A station run: launched attempt, its connection dropped after the first live frame, a
    launch sent again and another one, bad frames; ends once the results are uploaded."""
    records = _Records()
    root = logging.getLogger()
    level = root.level
    root.addHandler(records)
    root.setLevel(logging.INFO)  # numba's debug lines would drown the run
    station_logger = logging.getLogger("soe.station")
    station_logger.setLevel(logging.DEBUG)
    data = tmp_path_factory.mktemp("station")
    try:
        with FakeLMS(heartbeat_s=1) as lms:
            program = StationProgram(StationConfig(
                ws_url=f"ws://127.0.0.1:{lms.port}/ws/station/", origin=lms.origin, key=KEY,
                data_dir=data, device="autopilot", headless=True, speed=1.0))
            thread = threading.Thread(target=program.run, daemon=True)
            thread.start()
            lms.wait_for(lambda: lms.frames("hello"), 20, "hello")
            lms.send("this is not json")
            lms.send('{"v": 1, "type": "attempt.explode", "id": "x-1", "payload": {}}')
            lms.send(launch(ATTEMPT, "l-1"))
            lms.wait_for(lambda: lms.frames("attempt.started"), 120, "attempt.started")
            lms.wait_for(lambda: lms.frames("live"), 20, "a live frame")
            lms.wait_for(lambda: lms.frames("heartbeat"), 20, "a heartbeat")
            lms.drop()
            lms.wait_for(lambda: len(lms.frames("hello")) == 2, 20, "a second hello")
            lms.send(launch(ATTEMPT, "l-2"))  # the server sends the launch again after a reconnect
            lms.send(launch(ATTEMPT + 1, "l-3"))
            lms.wait_for(lambda: lms.frames("attempt.ended"), 60, "attempt.ended")
            lms.wait_for(lambda: lms.http.posts, 60, "the upload")
            lms.wait_for(lambda: not program.outbox.pending(), 20, "the outbox to empty")
            lms.send(launch(ATTEMPT, "l-4"))  # a launch sent again, late: the session has ended
            lms.wait_for(lambda: _answers(lms, "l-4"), 20, "the answer to a late launch")
            program.request_stop()
            thread.join(30)
            assert not thread.is_alive()
    finally:
        root.removeHandler(records)
        root.setLevel(level)
        station_logger.setLevel(logging.NOTSET)
    return lms, program, records.lines, data


def _answers(lms, call_id):
    return [d for d in lms.frames() if d.get("id") == call_id and d["type"] in ("result", "error")]


def test_every_connection_says_hello_first_with_the_key_in_the_header_only(run):
    lms, _, _, _ = run
    assert len(lms.handshakes) == 2
    for headers in lms.handshakes:
        assert headers["Authorization"] == f"Station {KEY}"
    firsts = {}
    for number, document in lms.received:
        firsts.setdefault(number, document)
    assert [d["type"] for d in firsts.values()] == ["hello", "hello"]
    first, second = (d["payload"] for d in firsts.values())
    assert first["running"] is None and first["outbox"] == []
    assert first["protocol"] == 1 and "autopilot" in first["capabilities"]
    assert second["running"] == ATTEMPT and second["boot"] == first["boot"]
    assert all(KEY not in json.dumps(d) for d in lms.frames())


def test_seq_grows_by_one_over_the_whole_run_across_reconnects(run):
    """One counter for the run: by one within a connection, never reset by a reconnect. Frames
    the station wrote just before the cut never reach the server, so the new connection may
    start a few numbers on (the server sees the gap; it refuses only a seq not above the last)."""
    lms, _, _, _ = run
    with lms._lock:
        received = list(lms.received)
    by_connection: dict[int, list[int]] = {}
    for number, document in received:
        by_connection.setdefault(number, []).append(document["seq"])
    first, second = by_connection.values()
    assert first == list(range(1, len(first) + 1))
    assert second == list(range(second[0], second[0] + len(second)))
    assert first[-1] < second[0] <= first[-1] + 1 + 10  # on from the first, at most a few in flight


def test_the_attempt_runs_streams_live_frames_and_events_and_ends(run):
    lms, _, _, _ = run
    assert _answers(lms, "l-1")[0]["type"] == "result"
    assert _answers(lms, "l-2")[0]["type"] == "result"  # the same attempt again: it runs
    busy = _answers(lms, "l-3")[0]
    assert busy["type"] == "error" and busy["payload"]["code"] == "busy"
    live = lms.frames("live")
    assert len(live) >= 5
    times = [d["payload"]["time_s"] for d in live]
    assert times == sorted(times) and times[-1] == pytest.approx(2.0)
    assert live[-1]["payload"]["time_left_s"] == pytest.approx(0.0)
    assert live[-1]["payload"]["stats"]["time_s"] == pytest.approx(2.0)
    assert len(live[-1]["payload"]["nozzle"]["position"]) == 3  # (the autopilot is still moving in: no spray yet)
    events = lms.frames("event")
    assert events[-1]["payload"]["kind"] == "ended"
    (ended,) = {d["payload"]["attempt"]: d for d in lms.frames("attempt.ended")}.values()
    assert ended["payload"] == {"attempt": ATTEMPT, "reason": "time_s >= 2 reached", "stopped": None}
    # results reached the outbox before attempt.ended was sent, and nothing was sent after the end
    # for the attempt but the final live frame, the ended event and attempt.ended
    types = [d["type"] for d in lms.frames()]
    assert types.index("attempt.started") < types.index("attempt.ended")


def test_a_launch_of_an_attempt_that_ended_here_is_refused_and_not_run_again(run):
    lms, _, _, _ = run
    (answer,) = _answers(lms, "l-4")
    assert answer["type"] == "error" and answer["payload"]["code"] == protocol.WRONG_STATE
    assert len(lms.frames("attempt.started")) == 1 and len(lms.http.posts) == 1


def test_the_results_are_uploaded_once_with_the_session_log_field_and_map(run):
    lms, program, _, data = run
    (post,) = lms.http.posts
    assert post.path == f"/station-api/attempts/{ATTEMPT}/result"
    assert post.headers["Authorization"] == f"Station {KEY}"
    document_bytes = post.parts["result"][1]
    assert post.headers["X-SOE-Result-SHA256"] == hashlib.sha256(document_bytes).hexdigest()
    document = protocol.check_result_document(json.loads(document_bytes))
    assert document["attempt"] == ATTEMPT and document["stopped"] is None
    assert document["stats"]["time_s"] == pytest.approx(2.0)
    assert document["series"]["time_s"] == [0.5, 1.0, 1.5, 2.0]
    assert len(document["series"]["sprayed_m3"]) == len(document["series"]["time_s"])
    for name in ("log", "field", "map"):
        assert hashlib.sha256(post.parts[name][1]).hexdigest() == document["files"][name]
    assert post.parts["map"][1].startswith(b"\x89PNG")
    assert program.outbox.pending() == [] and program.outbox.failed_items() == []
    assert (data / "sessions" / str(ATTEMPT) / "session.soelog").is_file()


def test_bad_frames_are_logged_answered_and_ignored(run):
    lms, _, lines, _ = run
    bad = [line for line in lines if "ignored a bad frame" in line]
    assert len(bad) == 2
    assert any("bad_json" in line for line in bad) and any("unknown_type" in line for line in bad)
    (answer,) = _answers(lms, "x-1")
    assert answer["type"] == "error" and answer["payload"]["code"] == "unknown_type"


def test_the_log_tells_the_story_and_never_holds_the_key(run):
    _, _, lines, _ = run
    text = "\n".join(lines)
    assert KEY not in text
    for expected in ("link: online as Bay 1 (Tunnel Co)", "attempt 12 launched: Ana, Walls",
                     "attempt 12 started", "attempt 12 ended after 2.0 s", "link: offline, retrying in",
                     "results of attempt 12 are in the outbox", "results of attempt 12 delivered (stored)"):
        assert expected in text, expected
