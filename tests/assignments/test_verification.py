"""Verification: a station's upload is replayed by the server and counts only if it reproduces.

Each test records a short autopilot session of a timed assignment, as a station does (log,
thickness field, map, the statistics document), uploads it through the station's service, and
runs the jobs the upload queued, as a worker does.
"""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest
from django.utils import translation

from assignments import services
from assignments.models import AttemptStatus, Verification
from assignments.selectors import counted_results
from assignments.verification import attempt_verify
from assignments.wording import verification_summary
from lms.jobs.models import Job
from lms.jobs.services import jobs_run_pending
from simulator import __version__, metrics, operators
from simulator.build import build_id
from simulator.session import Session
from simulator.station.program import SERIES_METRICS, finite_stats
from tests.lms import factories

pytestmark = pytest.mark.slow

SEED = 1
SESSION_S = 31.0  # the autopilot starts spraying at about 26 s (it backs to its set-up first)
_RECORDINGS: dict[str, dict] = {}


def _record(scenario, folder, monkeypatch=None, build: str | None = None) -> dict:
    """One autopilot session of ``scenario`` and the files and document of its upload."""
    from simulator.concrete.thickness_map import thickness_map_png

    if build is not None:
        monkeypatch.setattr("simulator.session.build_id", lambda: build)
    folder.mkdir(parents=True, exist_ok=True)
    session = Session(scenario, SEED, log_path=folder / "session.soelog", threads=1)
    operator = operators.create("autopilot")
    operator.reset(session)
    series = {"time_s": [], **{m.name: [] for m in SERIES_METRICS}}
    with session:
        while not session.ended:
            session.step(operator.controls(session))
            if session.steps % 60 == 0:
                stats = session.stats()
                series["time_s"].append(session.time_s)
                for m in SERIES_METRICS:
                    value = stats.get(m.name)
                    series[m.name].append(value if value is not None and math.isfinite(value) else None)
    np.savez_compressed(folder / "field.npz", thickness=session.env.thickness,
                        environment_hash=np.array(session.env.content_hash))
    thickness_map_png(session.env, folder / "map.png", scenario.target_thickness_m, mask=session.assessed)
    files = {name: (folder / file).read_bytes()
             for name, file in (("log", "session.soelog"), ("field", "field.npz"), ("map", "map.png"))}
    document = {"stats": finite_stats(session.snapshot(), keep_none=False), "series": series,
                "reason": session.evaluation.reason or "ended", "stopped": None,
                "station_version": __version__, "build": build or build_id()}
    return {"files": files, "document": document}


def _timed_assignment(world):
    return factories.assignment("Timed wall", world.a.organisation, time_limit_s=SESSION_S)


def _upload(world, tmp_path, *, edit_stats=None, edit_log=None, recording=None):
    """Launch the timed assignment on company A's station, upload a recording of it (edited
    as asked) and return the attempt."""
    assignment = _timed_assignment(world)
    attempt = services.attempt_launch(student=world.a.student, assignment=assignment, station=world.a.station,
                                      seed=SEED)
    services.attempt_start_on_station(attempt_id=attempt.pk, station=world.a.station)
    if recording is None:
        key = attempt.version.digest
        if key not in _RECORDINGS:
            _RECORDINGS[key] = _record(attempt.version.to_scenario(), tmp_path / "station")
        recording = _RECORDINGS[key]
    files = dict(recording["files"])
    document = {**json.loads(json.dumps(recording["document"])), "attempt": attempt.pk}
    if edit_stats:
        edit_stats(document["stats"])
    if edit_log:
        files["log"] = edit_log(files["log"])
    document["files"] = {name: hashlib.sha256(data).hexdigest() for name, data in files.items()}
    body = json.dumps(document).encode()
    services.attempt_result_store(attempt_id=attempt.pk, station=world.a.station, document=body,
                                  sha256=hashlib.sha256(body).hexdigest(), files=files)
    return attempt


def _verified(attempt):
    jobs_run_pending()
    attempt.refresh_from_db()
    return attempt


def test_an_honest_attempt_verifies_counts_and_queues_its_report_and_the_course_check(world, tmp_path):
    attempt = _verified(_upload(world, tmp_path))
    assert attempt.status == AttemptStatus.VERIFIED
    verification = attempt.result.verification
    assert verification.verified and verification.differences == []
    assert "reproduced every statistic the station reported and its thickness field" in verification.summary
    # the pages and the report say it again in the reader's language, in English word for word
    assert verification_summary(verification) == verification.summary
    for replay_s in (0.55, 0.45, 1.25, 2.05, 0.5500001):  # half-way times read as the stored summary has them
        verification.replay_s = replay_s
        assert f" in {replay_s:.1f} s " in verification_summary(verification)
    verification.refresh_from_db()
    with translation.override("sv"):
        assert "och återskapade varje statistikvärde stationen rapporterade och dess tjockleksfält" in (
            verification_summary(verification))
    assert verification.steps == round(SESSION_S * 60) and verification.replay_build == verification.log_build
    assert verification.thickness_map.read(8) == b"\x89PNG\r\n\x1a\n"  # the server's map of the stored field
    assert len(verification.nozzle_path["x"]) > 100 and any(verification.nozzle_path["spraying"])
    assert attempt.result.stats[metrics.SPRAYED_M3.name] > 0  # concrete flew: the check means something
    assert counted_results().filter(pk=attempt.result.pk).exists()
    jobs = {job.kind: job for job in Job.objects.filter(status="done")}
    assert {"attempt.verify", "attempt.report", "certification.check"} <= set(jobs)
    attempt.result.refresh_from_db()
    assert attempt.result.report_a4.read(5) == b"%PDF-"


@pytest.mark.parametrize("key, change", [
    (metrics.ADHESION_RATIO.name, lambda v: v + 0.05),
    (metrics.SPRAYED_M3.name, lambda v: v * 1.001),
    (metrics.TIME_S.name, lambda v: v + 1.0),
    (metrics.COLLISIONS.name, lambda v: v + 1),
])
def test_a_station_that_edits_one_metric_is_rejected_naming_that_metric(world, tmp_path, key, change):
    def edit(stats):
        stats[key] = change(stats[key])

    attempt = _verified(_upload(world, tmp_path, edit_stats=edit))
    assert attempt.status == AttemptStatus.REJECTED
    verification = attempt.result.verification
    assert [d["key"] for d in verification.differences] == [key]
    (difference,) = verification.differences
    assert difference["station"] != difference["replay"] and difference["replay"] is not None
    assert key in verification.summary
    assert verification_summary(verification) == verification.summary
    assert not counted_results().filter(pk=attempt.result.pk).exists()


def test_a_rejected_attempt_says_so_to_the_student_and_shows_the_instructor_what_differed(world, tmp_path, client):
    def edit(stats):
        stats[metrics.ADHESION_RATIO.name] = 0.99

    attempt = _verified(_upload(world, tmp_path, edit_stats=edit))
    client.force_login(world.a.student)
    page = client.get(f"/attempts/{attempt.pk}/").content.decode()
    assert "could not be verified" in page and metrics.ADHESION_RATIO.name not in page
    client.force_login(world.a.instructor)
    page = client.get(f"/attempts/{attempt.pk}/").content.decode()
    assert "What the replay did not reproduce" in page and metrics.ADHESION_RATIO.name in page
    assert "99 %" in page  # the station's value, beside the replay's


def test_an_edited_session_log_fails_cleanly_as_rejected(world, tmp_path):
    def flip(data: bytes) -> bytes:
        middle = len(data) // 2
        return data[:middle] + bytes([data[middle] ^ 0xFF]) + data[middle + 1:]

    attempt = _verified(_upload(world, tmp_path, edit_log=flip))
    assert attempt.status == AttemptStatus.REJECTED
    assert "damaged or was altered" in attempt.result.verification.summary
    assert Job.objects.get(kind="attempt.verify").status == "done"  # a verdict, not a crashed job


def test_a_log_of_another_scenario_is_rejected(world, tmp_path):
    other = factories.assignment("Longer wall", world.a.organisation, time_limit_s=SESSION_S + 1)
    recording = _record(other.versions.get().to_scenario(), tmp_path / "other")
    attempt = _verified(_upload(world, tmp_path, recording=recording))
    assert attempt.status == AttemptStatus.REJECTED
    assert "another scenario" in attempt.result.verification.summary


def test_a_log_from_another_build_is_replayed_by_the_servers_build(world, tmp_path, monkeypatch):
    assignment = _timed_assignment(world)
    recording = _record(assignment.versions.get().to_scenario(), tmp_path / "old", monkeypatch, build="0123abcd-old")
    monkeypatch.undo()
    assignment.delete()
    attempt = _verified(_upload(world, tmp_path, recording=recording))
    verification = attempt.result.verification
    assert verification.log_build == "0123abcd-old" and verification.replay_build != "0123abcd-old"
    assert "recorded by build 0123abcd-old" in verification.other_build
    assert attempt.status == AttemptStatus.VERIFIED  # the same physics: it reproduces


def test_verifying_again_changes_nothing(world, tmp_path):
    attempt = _verified(_upload(world, tmp_path))
    first = Verification.objects.get(result__attempt=attempt)
    again = attempt_verify(attempt_id=attempt.pk)
    assert again.pk == first.pk and Verification.objects.filter(result__attempt=attempt).count() == 1
    attempt.refresh_from_db()
    assert attempt.status == AttemptStatus.VERIFIED


def test_the_report_is_only_for_those_who_may_see_the_attempt(world, tmp_path, client):
    attempt = _verified(_upload(world, tmp_path))
    for user, status in ((world.a.student, 200), (world.a.instructor, 200), (world.a.admin, 200),
                         (world.b.student, 404), (world.b.instructor, 404), (world.b.admin, 404)):
        client.force_login(user)
        response = client.get(f"/attempts/{attempt.pk}/report.pdf")
        assert response.status_code == status, user
        if status == 200:
            assert response.content[:5] == b"%PDF-"
    client.force_login(world.a.student)
    assert client.get(f"/attempts/{attempt.pk}/report.pdf?size=letter").status_code == 200
    assert client.get(f"/attempts/{attempt.pk}/report.pdf?size=a3").status_code == 400
    client.logout()
    assert client.get(f"/attempts/{attempt.pk}/report.pdf").status_code == 302
