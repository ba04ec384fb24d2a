"""xAPI 1.0.3 statements of verified attempts and certificates: pure functions of the records.

Nothing here writes or talks to the network; :mod:`lms.xapi.services` keeps what these build in
the outbox and the records export calls them directly. Every id is derived (``uuid5``) from the
IRI base and the record's id, so building the statements twice gives the same statements, and
sending one twice is harmless: an LRS keeps one statement per id.

IRIs (``<base>`` is ``settings.XAPI_IRI_BASE``, documented in docs/xapi.md):

- activities   ``<base>/xapi/activities/assignment/<id>``, ``<base>/xapi/activities/course/<id>``
- extensions   ``<base>/xapi/extensions/<name>``: one per metric of ``simulator.metrics`` (in its
               unit) and the context extensions of :data:`CONTEXT_EXTENSIONS`; each answers a
               description at that address (``lms.xapi.views``)
- verbs        ADL's: attempted, passed, failed, completed
"""

from __future__ import annotations

import math
import uuid
from datetime import UTC, datetime
from typing import Any

from django.conf import settings

from assignments.models import Attempt, AttemptStatus, Result
from lms.certification.models import Certificate
from lms.courses.models import Course
from simulator import metrics

XAPI_VERSION = "1.0.3"
PLATFORM = "SOE"
LANGUAGE = "en-US"

VERB_ATTEMPTED = "http://adlnet.gov/expapi/verbs/attempted"
VERB_PASSED = "http://adlnet.gov/expapi/verbs/passed"
VERB_FAILED = "http://adlnet.gov/expapi/verbs/failed"
VERB_COMPLETED = "http://adlnet.gov/expapi/verbs/completed"
VERB_WORDS = {VERB_ATTEMPTED: "attempted", VERB_PASSED: "passed", VERB_FAILED: "failed",
              VERB_COMPLETED: "completed"}

ACTIVITY_ASSESSMENT = "http://adlnet.gov/expapi/activities/assessment"
ACTIVITY_COURSE = "http://adlnet.gov/expapi/activities/course"

# The extensions that are not metrics: name -> (unit or value type, description). Their names
# never clash with a metric's (a test checks), since both live under <base>/xapi/extensions/.
CONTEXT_EXTENSIONS: dict[str, tuple[str, str]] = {
    "station": ("object", "The simulator station the attempt ran on: {\"id\": number, \"name\": text}."),
    "assignment_version": ("number", "The number of the assignment's version the attempt ran (1, 2, ...)."),
    "simulator_build": ("text", "The fingerprint of the simulation build that ran the session."),
    "attempt": ("number", "SOE's id of the attempt."),
    "certificate_code": ("text", "The code printed on the certificate; its public page verifies it."),
    "certificate_valid_until": ("date", "The last day the certificate is valid (ISO 8601 date, inclusive)."),
    "course_version": ("text", "Which version of the course's requirements the certificate was issued for."),
}


def iri_base() -> str:
    """The base of SOE's IRIs, without a trailing slash."""
    return settings.XAPI_IRI_BASE.rstrip("/")


def extension_iri(name: str) -> str:
    """The IRI of the extension ``name`` (a metric name or a :data:`CONTEXT_EXTENSIONS` key)."""
    return f"{iri_base()}/xapi/extensions/{name}"


def extension_description(name: str) -> dict[str, str] | None:
    """What the extension ``name`` holds: ``{"name", "iri", "unit", "description"}``; None if
    SOE has no such extension."""
    if name in CONTEXT_EXTENSIONS:
        unit, description = CONTEXT_EXTENSIONS[name]
    elif name in metrics.names():
        metric = metrics.get(name)
        unit, description = metric.unit, metric.description
    else:
        return None
    return {"name": name, "iri": extension_iri(name), "unit": unit, "description": description}


def assignment_iri(assignment_id: int) -> str:
    return f"{iri_base()}/xapi/activities/assignment/{assignment_id}"


def course_iri(course_id: int) -> str:
    return f"{iri_base()}/xapi/activities/course/{course_id}"


def _uuid(path: str) -> str:
    """A UUID that ``path`` under the IRI base always gives, and no other deployment's base."""
    return str(uuid.uuid5(uuid.NAMESPACE_URL, f"{iri_base()}/xapi/{path}"))


def statement_id(path: str) -> str:
    """The id of the statement named ``path``, e.g. ``"attempt/12/attempted"``."""
    return _uuid(f"statements/{path}")


def iso8601_duration(seconds: float) -> str:
    """``seconds`` as an ISO 8601 duration to the hundredth of a second: 252.5 → ``"PT4M12.5S"``."""
    if not math.isfinite(seconds) or seconds < 0:
        raise ValueError(f"a duration is a finite number of seconds of at least 0, not {seconds!r}")
    hundredths = round(seconds * 100)
    hours, rest = divmod(hundredths, 360_000)
    minutes, rest = divmod(rest, 6000)
    whole, fraction = divmod(rest, 100)
    text = "PT"
    if hours:
        text += f"{hours}H"
    if minutes:
        text += f"{minutes}M"
    if whole or fraction or text == "PT":
        text += f"{whole}.{fraction:02d}".rstrip("0").rstrip(".") + "S"
    return text


def _timestamp(moment: datetime) -> str:
    return moment.astimezone(UTC).isoformat()


def actor(user) -> dict[str, Any]:
    """The xAPI agent of ``user``: by default an account on SOE named by an opaque, stable id
    (never the username, no name): the LRS holds pseudonymous records. With ``XAPI_ACTOR_EMAIL``
    on, a user who has an e-mail address is named by it, with their full name."""
    if settings.XAPI_ACTOR_EMAIL and user.email:
        # An agent has exactly one identifier: mbox or account, not both (xAPI 1.0.3, 2.4.2.1).
        agent: dict[str, Any] = {"objectType": "Agent", "mbox": f"mailto:{user.email}"}
        if user.get_full_name():
            agent["name"] = user.get_full_name()
        return agent
    return {"objectType": "Agent", "account": {"homePage": iri_base(), "name": _uuid(f"agents/{user.pk}")}}


def _verb(iri: str) -> dict[str, Any]:
    return {"id": iri, "display": {LANGUAGE: VERB_WORDS[iri]}}


def _course_activity(course_id: int, title: str) -> dict[str, Any]:
    return {"objectType": "Activity", "id": course_iri(course_id),
            "definition": {"name": {LANGUAGE: title}, "type": ACTIVITY_COURSE}}


def _attempt_context(attempt: Attempt, result: Result) -> dict[str, Any]:
    courses = (Course.objects.filter(items__assignment_id=attempt.version.assignment_id,
                                     enrollments__student_id=attempt.student_id)
               .distinct().order_by("pk"))
    extensions: dict[str, Any] = {
        extension_iri("attempt"): attempt.pk,
        extension_iri("assignment_version"): attempt.version.number,
    }
    if attempt.station is not None:
        extensions[extension_iri("station")] = {"id": attempt.station.pk, "name": attempt.station.name}
    build = result.build or getattr(getattr(result, "verification", None), "replay_build", "")
    if build:
        extensions[extension_iri("simulator_build")] = build
    context: dict[str, Any] = {"registration": _uuid(f"registrations/attempt/{attempt.pk}"),
                               "platform": PLATFORM, "language": LANGUAGE, "extensions": extensions}
    parents = [_course_activity(course.pk, course.title) for course in courses]
    if parents:
        context["contextActivities"] = {"parent": parents}
    return context


def _session_seconds(attempt: Attempt, result: Result) -> float:
    """How long the session ran: its own clock (``time_s``), else the replay's, else the wall clock."""
    value = result.stats.get(metrics.TIME_S.name)
    if isinstance(value, (int, float)) and math.isfinite(value) and value >= 0:
        return float(value)
    verification = getattr(result, "verification", None)
    if verification is not None and verification.session_s > 0:
        return verification.session_s
    start = attempt.started_at or attempt.launched_at
    if attempt.finished_at and start:
        return max(0.0, (attempt.finished_at - start).total_seconds())
    return 0.0


def _metric_extensions(stats: dict[str, Any]) -> dict[str, float]:
    """The session's figures over the assessed region (bare metric names; per-region keys stay out)."""
    known = set(metrics.names())
    return {extension_iri(key): value for key, value in sorted(stats.items())
            if key in known and isinstance(value, (int, float)) and math.isfinite(value)}


def attempt_statements(attempt: Attempt) -> list[dict]:
    """The statements of a verified attempt: "attempted" at its start, then "passed" or "failed"
    at its finish with the final score (an instructor's override included), the session's
    duration and its metrics. ValueError for an attempt that is not verified."""
    if attempt.status != AttemptStatus.VERIFIED:
        raise ValueError(f"Only a verified attempt has xAPI statements; attempt {attempt.pk} is {attempt.status}.")
    result = Result.objects.select_related("verification").filter(attempt=attempt).first() if attempt.pk else None
    if result is None:
        raise ValueError(f"Attempt {attempt.pk} has no result.")
    assignment = attempt.version.assignment
    who = actor(attempt.student)
    activity = {"objectType": "Activity", "id": assignment_iri(assignment.pk),
                "definition": {"name": {LANGUAGE: assignment.title},
                               "description": {LANGUAGE: assignment.goal},
                               "type": ACTIVITY_ASSESSMENT}}
    context = _attempt_context(attempt, result)
    started = attempt.started_at or attempt.launched_at
    finished = attempt.finished_at or started
    score = min(100.0, max(0.0, float(result.final_score)))
    verdict = VERB_PASSED if result.final_passed else VERB_FAILED
    return [
        {"id": statement_id(f"attempt/{attempt.pk}/attempted"), "actor": who, "verb": _verb(VERB_ATTEMPTED),
         "object": activity, "context": context, "timestamp": _timestamp(started)},
        {"id": statement_id(f"attempt/{attempt.pk}/{VERB_WORDS[verdict]}"), "actor": who, "verb": _verb(verdict),
         "object": activity,
         "result": {"score": {"scaled": round(score / 100, 4), "raw": round(score, 2), "min": 0, "max": 100},
                    "success": bool(result.final_passed), "completion": True,
                    "duration": iso8601_duration(_session_seconds(attempt, result)),
                    "extensions": _metric_extensions(result.stats)},
         "context": context, "timestamp": _timestamp(finished)},
    ]


def certificate_statements(certificate: Certificate) -> list[dict]:
    """The statement of a certificate: its holder "completed" the course, on the day of issue.
    A later revocation is not sent (docs/xapi.md): the certificate's page says it."""
    extensions = {extension_iri("certificate_code"): certificate.code,
                  extension_iri("certificate_valid_until"): certificate.valid_until.isoformat(),
                  extension_iri("course_version"): certificate.course_version}
    return [
        {"id": statement_id(f"certificate/{certificate.pk}/completed"), "actor": actor(certificate.holder),
         "verb": _verb(VERB_COMPLETED),
         "object": _course_activity(certificate.course_id, certificate.course_title),
         "result": {"success": True, "completion": True},
         "context": {"registration": _uuid(f"registrations/certificate/{certificate.pk}"),
                     "platform": PLATFORM, "language": LANGUAGE, "extensions": extensions},
         "timestamp": _timestamp(certificate.issued_at)},
    ]
