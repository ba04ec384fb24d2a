"""Writes of assignments, versions, attempts and grades.

Authoring: duplicate, publish and unpublish an assignment; freeze its scenario into a version.
Attempts: launch (which freezes the version it will run), start, finish (grading with
:mod:`simulator.rules` on the final statistics), record the verification, cancel, expire.
A launch needs an online station that is free, and a student without another open attempt
(the database holds both rules too); a launched attempt not started within
:data:`~assignments.models.LAUNCH_EXPIRY` expires, checked whenever attempts are launched,
started, cancelled or read (no job queue runs it; ``manage.py attempts_expire`` can).
Grades: an override writes an audit row with who, when, why and what it replaced; it needs a
finished attempt with the station's statistics, and never makes a rejected attempt a pass.
Every function is keyword-only and atomic; bad input raises ValidationError and changes nothing.
"""

from __future__ import annotations

import hashlib
import json
import math
import secrets
from collections.abc import Mapping, Sequence
from datetime import datetime
from typing import Any

from django.contrib.auth.models import AbstractBaseUser
from django.core.exceptions import PermissionDenied, ValidationError
from django.core.files.base import ContentFile
from django.db import IntegrityError, transaction
from django.db.models import Max
from django.utils import timezone

from assignments.live import attempt_status_publish
from assignments.models import (
    FINISHED_STATUSES,
    LAUNCH_EXPIRY,
    OPEN_STATUSES,
    SILENT_STATION_LIMIT,
    Assignment,
    AssignmentVersion,
    Attempt,
    AttemptComment,
    AttemptStatus,
    GradeOverride,
    Result,
)
from assignments.scenario_columns import SCENARIO_COLUMN_NAMES, assignment_columns_from_scenario
from assignments.selectors import (
    assignment_scenario,
    attempt_cancellable_by,
    attempt_endable_by,
    attempt_open_of,
    result_override_problem,
)
from lms.jobs.services import job_enqueue
from lms.stations.live import station_poke
from lms.stations.services import station_seen
from simulator import metrics
from simulator.scenario import ScenarioError, validate_scenario
from simulator.station import protocol

SEED_RANGE = 2**31

EXPIRED_NOTE = f"Not started at the station within {int(LAUNCH_EXPIRY.total_seconds() // 60)} minutes of its launch."

# Statistics of a finished attempt may carry at most this many keys and series this many points
# (a 10-minute session sampled at 2 Hz is 1,200): more is a malformed upload, not a session.
MAX_STATS_KEYS = 2_000
MAX_SERIES_POINTS = 20_000


@transaction.atomic
def assignment_version_freeze(*, assignment: Assignment) -> AssignmentVersion:
    """The version holding the assignment's current scenario document, created if it is new.

    Raises ValidationError when the scenario does not validate.
    """
    scenario = assignment_scenario(assignment)
    text = scenario.to_json()
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
    Assignment.objects.select_for_update().filter(pk=assignment.pk).first()
    existing = assignment.versions.filter(digest=digest).first()
    if existing is not None:
        return existing
    number = (assignment.versions.aggregate(top=Max("number"))["top"] or 0) + 1
    return AssignmentVersion.objects.create(assignment=assignment, number=number,
                                            scenario=scenario.to_dict(), digest=digest)


@transaction.atomic
def assignment_publish(*, assignment: Assignment) -> AssignmentVersion:
    """Validate, freeze and publish: students can now launch it."""
    version = assignment_version_freeze(assignment=assignment)
    if not assignment.published:
        assignment.published = True
        assignment.save(update_fields=["published", "updated_at"])
    return version


@transaction.atomic
def assignment_unpublish(*, assignment: Assignment) -> Assignment:
    """Withdraw: no new attempts; past attempts and results stay."""
    if assignment.published:
        assignment.published = False
        assignment.save(update_fields=["published", "updated_at"])
    return assignment


@transaction.atomic
def assignment_sync_from_document(*, key: str, document: Mapping[str, Any], organisation=None) -> Assignment:
    """Create or update the assignment known by ``key`` from a scenario document, published.

    Used for built-in courses: installing again changes nothing when the document is the same,
    and a changed document becomes a new version (attempts keep the one they ran).
    """
    try:
        scenario = validate_scenario(document)
    except ScenarioError as error:
        raise ValidationError(f"{key}: {error}") from None
    columns = assignment_columns_from_scenario(scenario.to_dict())
    assignment, _ = Assignment.objects.update_or_create(
        builtin_key=key, defaults={**columns, "organisation": organisation})
    rows = [(r.metric, r.op, r.value, r.region or "", r.weight) for r in scenario.rules.requirements]
    if rows != [(r.metric, r.op, r.value, r.region, r.weight) for r in assignment.requirements.all()]:
        assignment.requirements.all().delete()
        for position, (metric, op, value, region, weight) in enumerate(rows, 1):
            assignment.requirements.create(position=position, metric=metric, op=op, value=value,
                                           region=region, weight=weight)
    rows = [(c.metric, c.op, c.value, c.region or "") for c in scenario.rules.ending_conditions]
    if rows != [(c.metric, c.op, c.value, c.region) for c in assignment.ending_conditions.all()]:
        assignment.ending_conditions.all().delete()
        for position, (metric, op, value, region) in enumerate(rows, 1):
            assignment.ending_conditions.create(position=position, metric=metric, op=op, value=value, region=region)
    assignment_publish(assignment=assignment)
    return assignment


@transaction.atomic
def assignment_duplicate(*, assignment: Assignment, organisation, by: AbstractBaseUser | None,
                         title: str = "") -> Assignment:
    """An unpublished copy with the same scenario and rules, owned by ``organisation``."""
    scenario = {name: getattr(assignment, name) for name in SCENARIO_COLUMN_NAMES}
    copy = Assignment(**{**scenario, "title": title or f"{assignment.title} (copy)"},
                      organisation=organisation, created_by=by, published=False)
    copy.full_clean()
    copy.save()
    for row in assignment.requirements.all():
        copy.requirements.create(position=row.position, metric=row.metric, op=row.op,
                                 value=row.value, region=row.region, weight=row.weight)
    for row in assignment.ending_conditions.all():
        copy.ending_conditions.create(position=row.position, metric=row.metric, op=row.op,
                                      value=row.value, region=row.region)
    return copy


REVOKED_NOTE = "The station was revoked during the session: the session does not count."
SILENT_NOTE = (f"The station was not heard from for {int(SILENT_STATION_LIMIT.total_seconds() // 3600)} hours "
               "during the session: the session was lost. Launch it again.")


@transaction.atomic
def attempts_close_lost(*, now: datetime | None = None) -> int:
    """Close the running attempts whose station was revoked (:data:`REVOKED_NOTE`) or has not
    been heard from for ``SILENT_STATION_LIMIT`` (:data:`SILENT_NOTE`: a result that arrives
    later is still stored); returns how many were closed."""
    now = now or timezone.now()
    running = Attempt.objects.filter(status=AttemptStatus.RUNNING, station__isnull=False)
    revoked = running.filter(station__revoked_at__isnull=False)
    silent = running.filter(station__revoked_at__isnull=True, station__last_seen_at__lt=now - SILENT_STATION_LIMIT)
    if not (revoked.exists() or silent.exists()):  # pages call this on every read: look first
        return 0
    closed = [_attempt_close(attempt, REVOKED_NOTE) for attempt in revoked.select_for_update(of=("self",))]
    closed += [_attempt_close(attempt, SILENT_NOTE) for attempt in silent.select_for_update(of=("self",))]
    return len(closed)


@transaction.atomic
def attempts_expire(*, now: datetime | None = None) -> int:
    """Expire every launched attempt older than ``LAUNCH_EXPIRY``; returns how many expired.
    Closes the running attempts that were lost with their station too
    (:func:`attempts_close_lost`)."""
    now = now or timezone.now()
    attempts_close_lost(now=now)
    stale = Attempt.objects.filter(status=AttemptStatus.LAUNCHED, launched_at__lt=now - LAUNCH_EXPIRY)
    # Pages call this on every read: look first, so that a read writes (and, on SQLite, locks
    # the whole database) only when something has expired.
    if not stale.exists():
        return 0
    return stale.update(status=AttemptStatus.EXPIRED, note=EXPIRED_NOTE, closed_at=now)


def _open_attempt_words(attempt: Attempt) -> str:
    station = f" on {attempt.station.name}" if attempt.station else ""
    return (f"{attempt.version.assignment.title}{station}, "
            f"{attempt.get_status_display().lower()} {timezone.localtime(attempt.launched_at):%H:%M}")


@transaction.atomic
def attempt_launch(*, student: AbstractBaseUser, assignment: Assignment, station=None,
                   seed: int | None = None) -> Attempt:
    """Create an attempt of the assignment's current version (frozen now) for ``student``.

    station : the student's organisation's station, online and free; None only for runs with no
              station (the headless check of the built-in course)
    Refused with ValidationError when the student already has an open attempt, or the station
    is offline or busy with another one.
    """
    if not assignment.published:
        raise ValidationError("This assignment is not published.")
    if station is not None and station.organisation_id not in set(
            student.memberships.values_list("organisation_id", flat=True)):
        raise ValidationError("That station belongs to another organisation.")
    attempts_expire()
    mine = attempt_open_of(student)
    if mine is not None:
        raise ValidationError(f"You already have an open attempt ({_open_attempt_words(mine)}): "
                              "finish it at the station or cancel it on its page first.")
    if station is not None:
        if not station.is_online:
            raise ValidationError(f"{station.name} is offline: start the station program there, "
                                  "or choose a station that is online.")
        if Attempt.objects.filter(station=station, status__in=OPEN_STATUSES).exists():
            raise ValidationError(f"{station.name} is busy with another attempt: choose another station "
                                  "or wait until it is free.")
    version = assignment_version_freeze(assignment=assignment)
    try:
        # Two launches at the same moment both pass the checks above; the database's
        # one-open-attempt constraints let only one of them in.
        with transaction.atomic():
            attempt = Attempt.objects.create(student=student, version=version, station=station,
                                             seed=secrets.randbelow(SEED_RANGE) if seed is None else seed)
    except IntegrityError:
        raise ValidationError("Another attempt was launched at the same moment, for you or on that "
                              "station: open it from your results, or try again.") from None
    if station is not None:
        station_poke(station.pk, reason="attempt launched")
        attempt_status_publish(attempt)
    return attempt


@transaction.atomic
def attempt_start(*, attempt: Attempt) -> Attempt:
    """The station has begun the session (refused once the launch has expired)."""
    attempts_expire()
    attempt.refresh_from_db(fields=["status", "note", "closed_at"])
    if attempt.status != AttemptStatus.LAUNCHED:
        raise ValidationError(f"Only a launched attempt can start; this one is {attempt.status}.")
    attempt.status = AttemptStatus.RUNNING
    attempt.started_at = timezone.now()
    attempt.save(update_fields=["status", "started_at"])
    attempt_status_publish(attempt)
    return attempt


def _checked_stats(stats: Any) -> dict[str, float]:
    if not isinstance(stats, Mapping):
        raise ValidationError("Statistics must be an object of metric names to numbers.")
    if len(stats) > MAX_STATS_KEYS:
        raise ValidationError(f"Too many statistics ({len(stats)}; at most {MAX_STATS_KEYS}).")
    clean: dict[str, float] = {}
    for key, value in stats.items():
        try:
            metrics.split_qualified(key)
        except (KeyError, ValueError, TypeError):
            raise ValidationError(f"Unknown statistic {key!r}.") from None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValidationError(f"Statistic {key!r} must be a finite number, not {value!r}.")
        clean[key] = float(value)
    return clean


def _checked_series(series: Any) -> dict[str, list[float]]:
    if series is None:
        return {}
    if not isinstance(series, Mapping) or metrics.TIME_S.name not in series:
        raise ValidationError(f"A series must be an object with a {metrics.TIME_S.name!r} list.")
    length = len(series[metrics.TIME_S.name]) if isinstance(series[metrics.TIME_S.name], Sequence) else -1
    if not 0 <= length <= MAX_SERIES_POINTS:
        raise ValidationError(f"A series holds at most {MAX_SERIES_POINTS} points.")
    clean: dict[str, list[float]] = {}
    for key, values in series.items():
        try:
            metrics.split_qualified(key)
        except (KeyError, ValueError, TypeError):
            raise ValidationError(f"Unknown statistic {key!r} in the series.") from None
        if not isinstance(values, Sequence) or len(values) != length or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values):
            raise ValidationError(f"Series {key!r} must be {length} finite numbers, like {metrics.TIME_S.name!r}.")
        clean[key] = [float(v) for v in values]
    return clean


@transaction.atomic
def attempt_finish(*, attempt: Attempt, stats: Mapping[str, float],
                   series: Mapping[str, Sequence[float]] | None = None,
                   thickness_map_png: bytes | None = None, stopped: str | None = None) -> Result:
    """Grade the final statistics with the version's rules and store the result.

    stats   : flat final statistics keyed by metric names (``metric@region`` per region)
    series  : statistics over time for the plots, ``{"time_s": [...], name: [...]}``
    stopped : why the session was stopped from outside, if it was; a session that ended
              without reaching an ending condition is graded as stopped all the same
    """
    attempts_expire()
    attempt.refresh_from_db(fields=["status", "note", "closed_at"])
    if attempt.status in (AttemptStatus.CANCELLED, AttemptStatus.EXPIRED):
        raise ValidationError(f"This attempt is {attempt.get_status_display().lower()}; it cannot finish.")
    if attempt.status not in OPEN_STATUSES:
        raise ValidationError(f"This attempt is {attempt.get_status_display().lower()}; it cannot finish again.")
    clean = _checked_stats(stats)
    clean_series = _checked_series(series)
    if thickness_map_png is not None and not thickness_map_png.startswith(b"\x89PNG\r\n\x1a\n"):
        raise ValidationError("The thickness map must be a PNG image.")
    rules = attempt.version.to_scenario().session_rules()
    evaluation = rules.evaluate(clean, stopped=stopped)
    if not evaluation.ended:
        evaluation = rules.evaluate(clean, stopped="ended before an ending condition was reached")
    result = Result(attempt=attempt, stats=clean, outcomes=evaluation.to_dict()["requirements"],
                    reason=evaluation.reason, terminated=evaluation.terminated,
                    score=evaluation.score, passed=evaluation.passed,
                    final_score=evaluation.score, final_passed=evaluation.passed,
                    series=clean_series)
    if thickness_map_png is not None:
        result.thickness_map.save(f"attempt-{attempt.pk}.png", ContentFile(thickness_map_png), save=False)
    result.save()
    attempt.status = AttemptStatus.FINISHED
    attempt.finished_at = timezone.now()
    attempt.save(update_fields=["status", "finished_at"])
    attempt_status_publish(attempt)
    return result


@transaction.atomic
def attempt_verification_record(*, attempt: Attempt, verified: bool, note: str = "") -> Attempt:
    """Record the replay check of a finished attempt: verified (it counts) or rejected."""
    if attempt.status != AttemptStatus.FINISHED:
        raise ValidationError(f"Only a finished attempt can be verified; this one is {attempt.status}.")
    attempt.status = AttemptStatus.VERIFIED if verified else AttemptStatus.REJECTED
    attempt.note = note
    attempt.save(update_fields=["status", "note"])
    attempt_status_publish(attempt)
    return attempt


@transaction.atomic
def attempt_cancel(*, attempt: Attempt, by: AbstractBaseUser, reason: str) -> Attempt:
    """Cancel a launched attempt (the student changed their mind, the station is needed elsewhere);
    the reason is kept with who and when.

    by : the attempt's student or an instructor of the student's organisation; anyone else is
         refused with PermissionDenied
    """
    reason = (reason or "").strip()
    if not reason:
        raise ValidationError({"reason": "Give the reason for cancelling."})
    if not attempt_cancellable_by(attempt, by):
        raise PermissionDenied("Only the student and their instructors may cancel an attempt.")
    attempts_expire()
    attempt = Attempt.objects.select_for_update().get(pk=attempt.pk)
    if attempt.status != AttemptStatus.LAUNCHED:
        reasons = {
            AttemptStatus.RUNNING: "It is running at the station: end it there.",
            AttemptStatus.CANCELLED: "It is already cancelled.",
            AttemptStatus.EXPIRED: "It has already expired.",
        }
        raise ValidationError("Only a launched attempt can be cancelled. " + reasons.get(
            attempt.status, "A finished attempt keeps its result."))
    attempt.status = AttemptStatus.CANCELLED
    attempt.note = reason
    attempt.cancelled_by = by
    attempt.closed_at = timezone.now()
    attempt.save(update_fields=["status", "note", "cancelled_by", "closed_at"])
    if attempt.station_id is not None:
        station_poke(attempt.station_id, reason="attempt cancelled")  # it may hold the launch
    attempt_status_publish(attempt)
    return attempt


@transaction.atomic
def attempt_end_request(*, attempt: Attempt, by: AbstractBaseUser, reason: str) -> Attempt:
    """An instructor ends ``attempt`` from the monitor: a running one is stopped at its station
    (the session ends cleanly and its results are uploaded and graded as usual, marked as
    stopped with ``reason``); a launched one that has not started is cancelled.

    by : an instructor of the student's organisation (any superuser); anyone else is refused
         with PermissionDenied
    """
    reason = (reason or "").strip()
    if not reason:
        raise ValidationError({"reason": "Give the reason for ending the attempt."})
    if len(reason) > 300:
        raise ValidationError({"reason": "Keep the reason under 300 characters."})
    if not attempt_endable_by(attempt, by):
        raise PermissionDenied("Only the student's instructors may end an attempt.")
    attempt = Attempt.objects.select_for_update().get(pk=attempt.pk)
    if attempt.status == AttemptStatus.LAUNCHED:
        return attempt_cancel(attempt=attempt, by=by, reason=reason)
    if attempt.status != AttemptStatus.RUNNING:
        raise ValidationError(f"This attempt is {attempt.get_status_display().lower()}: there is no session to end.")
    if attempt.end_requested_at is None:
        attempt.end_requested_at = timezone.now()
        attempt.end_requested_by = by
        attempt.end_reason = reason
        attempt.save(update_fields=["end_requested_at", "end_requested_by", "end_reason"])
    station_poke(attempt.station_id, reason="end requested")
    return attempt


@transaction.atomic
def result_override(*, result: Result, by: AbstractBaseUser, passed: bool, reason: str,
                    score: float | None = None) -> GradeOverride:
    """Set the final grade of ``result``; ``reason`` is required and kept with who and when.

    score : the new final score, 0..100; None keeps the current one
    Refused when the attempt has not finished with the station's statistics, and when it would
    make a rejected attempt a pass (:func:`assignments.selectors.result_override_problem`).
    """
    reason = (reason or "").strip()
    if not reason:
        raise ValidationError({"reason": "Give the reason for changing the grade."})
    if score is not None and (isinstance(score, bool) or not isinstance(score, (int, float))
                              or not 0.0 <= score <= 100.0):
        raise ValidationError({"score": "A score is a number from 0 to 100."})
    result = Result.objects.select_for_update().select_related("attempt").get(pk=result.pk)
    problem = result_override_problem(result, passed=bool(passed))
    if problem is not None:
        field, message = problem
        raise ValidationError({field: message} if field else message)
    override = GradeOverride.objects.create(
        result=result, by=by, reason=reason, passed=bool(passed),
        score=result.final_score if score is None else float(score),
        previous_passed=result.final_passed, previous_score=result.final_score,
    )
    result.final_passed = override.passed
    result.final_score = override.score
    result.save(update_fields=["final_passed", "final_score"])
    job_enqueue(kind="attempt.report", subject=f"attempt:{result.attempt_id}", again=True)
    return override


@transaction.atomic
def attempt_comment_add(*, attempt: Attempt, by: AbstractBaseUser, text: str) -> AttemptComment:
    """Add an instructor's comment to a finished attempt; the report is rendered again."""
    text = (text or "").strip()
    if not text:
        raise ValidationError({"text": "Write the comment first."})
    if attempt.status not in FINISHED_STATUSES:
        raise ValidationError("Only a finished attempt can be commented on.")
    comment = AttemptComment.objects.create(attempt=attempt, by=by, text=text[:4000])
    job_enqueue(kind="attempt.report", subject=f"attempt:{attempt.pk}", again=True)
    return comment


# --- on behalf of a station -------------------------------------------------------------------


class UploadRefused(Exception):
    """A result upload the server will not store: ``status`` is the HTTP status to answer
    (400 malformed or a wrong hash, 403 not this station's attempt, 404 no such attempt, 409 a
    different result is stored already, 410 the attempt was cancelled or expired)."""

    def __init__(self, status: int, detail: str) -> None:
        super().__init__(detail)
        self.status = status
        self.detail = detail


def _station_attempt(*, attempt_id: int, station) -> Attempt:
    """The attempt ``attempt_id`` locked for update, when it was launched on ``station``."""
    attempt = (Attempt.objects.select_for_update(of=("self",)).select_related("version__assignment", "station")
               .filter(pk=attempt_id).first())
    if attempt is None:
        raise UploadRefused(404, f"There is no attempt {attempt_id}.")
    if attempt.station_id != station.pk:
        raise UploadRefused(403, f"Attempt {attempt_id} was not launched on this station.")
    return attempt


@transaction.atomic
def attempt_start_on_station(*, attempt_id: int, station) -> Attempt:
    """The station reports it has begun the session of ``attempt_id`` (UploadRefused when the
    attempt is not this station's; ValidationError when it is neither launched nor running).
    Saying it again (a station repeats an unanswered call after a reconnect) changes nothing."""
    attempt = _station_attempt(attempt_id=attempt_id, station=station)
    if attempt.status == AttemptStatus.RUNNING:
        return attempt
    return attempt_start(attempt=attempt)


@transaction.atomic
def attempt_fail_on_station(*, attempt_id: int, station, reason: str) -> Attempt:
    """The station could not run ``attempt_id`` (its environment would not load, the scenario
    is too new for it): the attempt is cancelled with the station's reason, so the student
    may launch again."""
    attempt = _station_attempt(attempt_id=attempt_id, station=station)
    if attempt.status not in OPEN_STATUSES:
        raise ValidationError(f"This attempt is {attempt.get_status_display().lower()}; it cannot fail now.")
    return _attempt_close(attempt, f"The station could not run it: {reason.strip()[:400] or 'no reason given'}")


def _attempt_close(attempt: Attempt, note: str) -> Attempt:
    attempt.status = AttemptStatus.CANCELLED
    attempt.note = note
    attempt.closed_at = timezone.now()
    attempt.save(update_fields=["status", "note", "closed_at"])
    attempt_status_publish(attempt)
    return attempt


LOST_NOTE = ("The station restarted during the session and had no result for it: "
             "the session was lost. Launch it again.")


@transaction.atomic
def attempts_lost_on_station(*, station, running: int | None, holding: Sequence[int]) -> list[Attempt]:
    """Close the attempts ``station`` was running and no longer has: after it connects again,
    it says which attempt it is running (``running``) and which results it still holds for
    delivery (``holding``); a running attempt of the station that is neither was lost with
    the station (a crash mid-session), and is cancelled with :data:`LOST_NOTE`."""
    keep = set(holding) | ({running} if running is not None else set())
    lost = Attempt.objects.select_for_update().filter(station=station, status=AttemptStatus.RUNNING).exclude(
        pk__in=keep)
    return [_attempt_close(attempt, LOST_NOTE) for attempt in lost]


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


@transaction.atomic
def attempt_result_store(*, attempt_id: int, station, document: bytes, sha256: str,
                         files: Mapping[str, bytes]) -> tuple[Result, bool]:
    """Store and grade the result a station uploads for ``attempt_id``; ``(result, created)``.

    document : the exact bytes of the upload's statistics document (``protocol.RESULT_DOCUMENT``)
    sha256   : what the station says their SHA-256 is: the upload's identity, so the same upload
               sent again is answered with the stored result (created False) and stored once
    files    : the uploaded parts by name (``log``, ``field``, ``map``), each checked against the
               SHA-256 the document gives for it
    Raises UploadRefused, and changes nothing then.
    """
    if not isinstance(sha256, str) or _sha256(document) != sha256.lower():
        raise UploadRefused(400, "The result document does not match its SHA-256.")
    try:
        doc = protocol.check_result_document(json.loads(document))
    except (ValueError, RecursionError) as error:  # ProtocolError is a ValueError
        raise UploadRefused(400, f"The result document is not valid: {error}") from None
    if doc["attempt"] != attempt_id:
        raise UploadRefused(400, f"The result document is for attempt {doc['attempt']}, not {attempt_id}.")
    attempt = _station_attempt(attempt_id=attempt_id, station=station)
    station_seen(station=station)
    if attempt.status == AttemptStatus.CANCELLED and attempt.note == SILENT_NOTE:
        # Closed as lost while its station was unheard from: the station was not lost after
        # all, and its result is the attempt's.
        attempt.status, attempt.note, attempt.closed_at = AttemptStatus.RUNNING, "", None
        attempt.save(update_fields=["status", "note", "closed_at"])
    existing = Result.objects.filter(attempt=attempt).first()
    if existing is not None:
        if existing.upload_sha256 == sha256.lower():
            return existing, False
        raise UploadRefused(409, "This attempt has a different result stored already.")
    if attempt.status in (AttemptStatus.CANCELLED, AttemptStatus.EXPIRED):
        raise UploadRefused(410, f"This attempt was {attempt.get_status_display().lower()}: "
                                 "there is nothing to store its result against.")
    unexpected = sorted(set(files) - set(doc["files"]))
    if unexpected:
        raise UploadRefused(400, f"The upload has a part the document does not list: {unexpected[0]}.")
    for name, digest in doc["files"].items():
        if name not in files:
            raise UploadRefused(400, f"The upload lacks the part {name!r} its document lists.")
        if _sha256(files[name]) != digest:
            raise UploadRefused(400, f"The part {name!r} does not match its SHA-256.")
    stats = {key: value for key, value in doc["stats"].items() if value is not None}
    try:
        result = attempt_finish(attempt=attempt, stats=stats, series=doc.get("series") or None,
                                thickness_map_png=files.get("map"), stopped=doc.get("stopped"))
    except ValidationError as error:
        raise UploadRefused(400, " ".join(error.messages)) from None
    result.upload_sha256 = sha256.lower()
    result.station_version = doc["station_version"]
    result.build = doc["build"]
    result.session_log.save(f"attempt-{attempt.pk}.soelog", ContentFile(files["log"]), save=False)
    if "field" in files:
        result.thickness_field.save(f"attempt-{attempt.pk}.npz", ContentFile(files["field"]), save=False)
    result.save()
    job_enqueue(kind="attempt.verify", subject=f"attempt:{attempt.pk}")
    return result, True
