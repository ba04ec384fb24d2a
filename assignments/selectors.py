"""Reads of assignments, versions, attempts and results.

Scoping by organisation and role is the LMS's business (``lms.accounts.selectors``); these
functions read what they are asked for, by student or by assignment. Two rules are read here
because the services and the forms both need them: who may cancel an attempt, and what stands
in the way of a grade override.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from django.core.exceptions import ValidationError
from django.db.models import Count, Max, Q, QuerySet

from assignments.models import (
    FINISHED_STATUSES,
    OPEN_STATUSES,
    Assignment,
    Attempt,
    AttemptStatus,
    GradeOverride,
    Result,
)
from assignments.scenario_columns import assignment_scenario_document
from lms.accounts.selectors import AnyUser, students_taught_by
from simulator.environment import store
from simulator.rules import EndingCondition, Requirement, RequirementState
from simulator.scenario import Scenario, ScenarioError, validate_scenario


def assignment_scenario(assignment: Assignment) -> Scenario:
    """The validated scenario; a bad one raises ValidationError naming the field path."""
    try:
        return validate_scenario(assignment_scenario_document(assignment))
    except ScenarioError as error:
        raise ValidationError(f"The scenario is not valid: {error}") from None


def attempts_of(student) -> QuerySet[Attempt]:
    """A student's attempts, newest first, with their assignment and result."""
    return (Attempt.objects.filter(student=student)
            .select_related("version__assignment", "station", "result"))


def results_of(student) -> QuerySet[Result]:
    """A student's graded results, newest first."""
    return Result.objects.filter(attempt__student=student).select_related("attempt__version__assignment")


def results_of_students(students) -> QuerySet[Result]:
    """The results of the students in ``students`` (a queryset of users), newest first, with
    how many times an instructor changed each grade."""
    return (Result.objects.filter(attempt__student__in=students)
            .select_related("attempt__student", "attempt__version__assignment")
            .annotate(override_count=Count("overrides")))


def overrides_of_students(students) -> QuerySet[GradeOverride]:
    """Every grade change on the results of ``students``, newest first."""
    return (GradeOverride.objects.filter(result__attempt__student__in=students)
            .select_related("by", "result__attempt__student", "result__attempt__version__assignment"))


def counted_results() -> QuerySet[Result]:
    """Results that count towards a course: those of verified attempts (the server's replay
    reproduced them, :mod:`assignments.verification`). A rejected attempt never counts, nor one
    still awaiting verification."""
    return Result.objects.filter(attempt__status=AttemptStatus.VERIFIED)


def pass_counts(student, assignment_ids: Iterable[int]) -> dict[int, int]:
    """Counted passes per assignment id (every version of it) for one student."""
    rows = (counted_results()
            .filter(attempt__student=student, final_passed=True,
                    attempt__version__assignment_id__in=list(assignment_ids))
            .values("attempt__version__assignment_id")
            .annotate(passes=Count("pk", distinct=True)))
    return {row["attempt__version__assignment_id"]: row["passes"] for row in rows}


def attempt_summaries(student, assignment_ids: Iterable[int]) -> dict[int, dict[str, Any]]:
    """Per assignment id: how many attempts the student made and their best final score."""
    rows = (Attempt.objects.filter(student=student, version__assignment_id__in=list(assignment_ids))
            .values("version__assignment_id")
            .annotate(attempts=Count("pk"), best_score=Max("result__final_score")))
    return {row["version__assignment_id"]: {"attempts": row["attempts"], "best_score": row["best_score"]}
            for row in rows}


def assignments_of(organisations, *, catalogue: bool) -> QuerySet[Assignment]:
    """Assignments owned by ``organisations`` (a queryset), plus the shared catalogue if asked."""
    scope = Q(organisation__in=organisations)
    if catalogue:
        scope |= Q(organisation__isnull=True)
    return Assignment.objects.filter(scope)


def attempts_of_students(students) -> QuerySet[Attempt]:
    """Attempts of the students in ``students`` (a queryset of users)."""
    return (Attempt.objects.filter(student__in=students)
            .select_related("student", "version__assignment", "station", "result", "result__verification"))


def result_end_causes(result: Result) -> tuple[list[tuple[Requirement, float | None]], list[EndingCondition], str]:
    """Why the attempt ended, as its version's rules judge the stored statistics: the requirements
    that failed for good (with the value that settled it), the ending conditions reached, and
    what the stored reason says beyond them (a stop from outside, already in words)."""
    session_rules = result.attempt.version.to_scenario().session_rules()
    # Judged as the session judged them while it ran (not ended): a requirement not met at the
    # end is failed, but only one past an upper bound of a growing metric failed for good.
    failed = [(r, result.stats.get(r.key)) for r in session_rules.requirements
              if r.state(result.stats.get(r.key), ended=False) is RequirementState.FAILED]
    reached = [c for c in session_rules.ending_conditions if c.reached(result.stats.get(c.key))]
    # The stored reason lists the same causes in the same order (simulator.rules.evaluate), then
    # the stop; what follows them is the stop's own text.
    parts = result.reason.split("; ") if result.reason else []
    return failed, reached, "; ".join(parts[len(failed) + len(reached):])


def attempt_open_of(student) -> Attempt | None:
    """The student's launched or running attempt, if there is one (there is at most one)."""
    return attempts_of(student).filter(status__in=OPEN_STATUSES).first()


def station_ids_busy(stations) -> set[int]:
    """The ids of those of ``stations`` (a queryset) that hold an open attempt."""
    return set(Attempt.objects.filter(station__in=stations, status__in=OPEN_STATUSES)
               .values_list("station_id", flat=True))


def attempt_cancellable_by(attempt: Attempt, user: AnyUser) -> bool:
    """Whether ``user`` may cancel ``attempt``: its student, or an instructor of the student's
    organisation (any superuser). Company admins watch; they do not cancel."""
    if not user.is_authenticated:
        return False
    return attempt.student_id == user.pk or students_taught_by(user).filter(pk=attempt.student_id).exists()


def attempt_watchable_by(attempt: Attempt, user: AnyUser) -> bool:
    """Whether ``user`` may watch ``attempt`` live: its student, or an instructor of the
    student's organisation (any superuser). Company admins see records, not live sessions."""
    return attempt_cancellable_by(attempt, user)


def attempt_endable_by(attempt: Attempt, user: AnyUser) -> bool:
    """Whether ``user`` may end ``attempt`` from the monitor: an instructor of the student's
    organisation (any superuser); a student ends their session at the station."""
    return user.is_authenticated and students_taught_by(user).filter(pk=attempt.student_id).exists()


def attempt_open_on(station) -> Attempt | None:
    """The launched or running attempt on ``station``, if any."""
    return (Attempt.objects.filter(station=station, status__in=OPEN_STATUSES)
            .select_related("student", "version__assignment").first())


def environment_file_for_station(station, content_hash: str) -> Path | None:
    """The server's stored file of the environment ``content_hash`` when an assignment of
    ``station``'s organisation, or of the shared catalogue, names it; None otherwise (a station
    gets only the environments of its own training)."""
    if not re.fullmatch(r"[0-9a-f]{64}", content_hash or ""):
        return None
    named = Assignment.objects.filter(Q(organisation=station.organisation_id) | Q(organisation__isnull=True),
                                      environment=content_hash).exists()
    if not named:
        return None
    path = store.stored_path(content_hash)
    return path if path.is_file() else None


def result_override_problem(result: Result, *, passed: bool | None = None) -> tuple[str | None, str] | None:
    """Why ``result`` cannot be overridden (to ``passed``, when given), as ``(form field or None,
    message)``; None when it can. A grade is changed only on an attempt that finished with its
    station's statistics, and a rejected attempt (its replay did not reproduce them) is never
    made a pass."""
    status = result.attempt.status
    if status not in FINISHED_STATUSES:
        return None, (f"This attempt is {result.attempt.get_status_display().lower()}: "
                      "only a finished attempt's grade can be changed.")
    if not result.stats:
        return None, "This attempt has no statistics from its station: there is nothing to grade."
    if passed and status == AttemptStatus.REJECTED:
        return "passed", ("This attempt was rejected (its replay did not reproduce its statistics): "
                          "it cannot be made a pass.")
    return None
