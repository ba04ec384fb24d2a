"""Course pages: my courses, a course, an assignment, the quiz, the roster, my organisation.

Views stay thin: they ask the selectors what the user may see (another organisation's course,
student or roster answers 404, a page for another role 403) and call the services to write.
An instructor who teaches a course sees its course, assignment and quiz pages as a preview:
the student's page, marked as such, with nothing to start or submit.
"""

from __future__ import annotations

from django.contrib import messages
from django.contrib.auth.decorators import login_required
from django.core.exceptions import PermissionDenied, ValidationError
from django.http import Http404, HttpRequest, HttpResponse
from django.shortcuts import redirect, render
from django.utils.translation import gettext as _
from django.views.decorators.http import require_http_methods, require_POST

from assignments import services as assignment_services
from assignments.models import Attempt
from assignments.selectors import (
    assignment_scenario,
    attempt_open_of,
    attempts_of,
    station_ids_busy,
)
from assignments.wording import ending_sentence, requirement_sentence
from lms.accounts.models import Role
from lms.accounts.selectors import (
    members_of,
    organisations_administered_by,
    user_is_company_admin,
    user_is_instructor,
)
from lms.courses import selectors
from lms.courses.forms import NOT_OPEN, QuizForm
from lms.courses.models import Course, QuestionPool
from lms.courses.services import STALE, quiz_attempt_start, quiz_attempt_submit
from lms.stations.selectors import stations_visible_to


@login_required
def course_list(request: HttpRequest) -> HttpResponse:
    """The courses I take, with my progress; the courses I teach; the courses my people take."""
    enrolled = [(e, selectors.course_progress(e.course, request.user))
                for e in selectors.enrollments_of(request.user)]
    taught = selectors.courses_taught_by(request.user) if user_is_instructor(request.user) else []
    company = selectors.company_courses(request.user) if user_is_company_admin(request.user) else []
    return render(request, "courses/course_list.html", {"enrolled": enrolled, "taught": taught, "company": company})


def _course_or_404(request: HttpRequest, course_id: int) -> tuple[Course, bool]:
    """The course as ``request.user`` may see its pages, and whether it is a preview: an enrolled
    student's own course, or one an instructor teaches; 404 for anyone else."""
    enrollment = selectors.enrollment_get(request.user, course_id)
    if enrollment is not None:
        return enrollment.course, False
    course = selectors.course_for_preview(request.user, course_id)
    if course is None:
        raise Http404("You are not enrolled in this course.")
    return course, True


def _quiz_standings(course: Course, user) -> dict[str, selectors.QuizStanding]:
    if course.quiz is None:
        return {}
    return {kind.value: selectors.quiz_standing(course, user, kind) for kind in QuestionPool}


@login_required
def course_detail(request: HttpRequest, course_id: int) -> HttpResponse:
    """A course I am enrolled in (or, for its instructors, a preview): its assignments in order
    with my progress, and the quiz."""
    course, preview = _course_or_404(request, course_id)
    progress = selectors.course_progress(course, request.user)
    return render(request, "courses/course_detail.html", {
        "course": course, "progress": progress, "preview": preview,
        "standings": _quiz_standings(course, request.user),
    })


def _rules_in_words(scenario) -> tuple[list[str], list[str]]:
    requirements = [requirement_sentence(r.metric, r.op, r.value, r.region) for r in scenario.rules.requirements]
    endings = [ending_sentence(c.metric, c.op, c.value, c.region) for c in scenario.rules.ending_conditions]
    if scenario.time_limit_s is not None:
        endings.append(_("Ends after %(seconds)s s") % {"seconds": f"{scenario.time_limit_s:g}"})
    return requirements, endings


@login_required
def assignment_page(request: HttpRequest, course_id: int, assignment_id: int) -> HttpResponse:
    """The goal, the requirements in plain words with units, how it ends, and Start (on a station
    that is online and free, for a student without another open attempt; for its instructors a
    preview, without Start)."""
    preview = False
    item = selectors.course_item_for_student(request.user, course_id, assignment_id)
    if item is None:
        item = selectors.course_item_for_preview(request.user, course_id, assignment_id)
        preview = True
    if item is None:
        raise Http404("No such assignment in your courses.")
    assignment = item.assignment
    try:
        scenario = assignment_scenario(assignment)
    except ValidationError:
        raise Http404("This assignment cannot be run at the moment.") from None
    requirements, endings = _rules_in_words(scenario)
    assignment_services.attempts_expire()
    attempts = [] if preview else attempts_of(request.user).filter(version__assignment=assignment)[:10]
    stations = [] if preview else stations_visible_to(request.user)
    return render(request, "courses/assignment_page.html", {
        "course": item.course, "item": item, "assignment": assignment, "scenario": scenario,
        "requirements": requirements, "endings": endings, "attempts": attempts, "preview": preview,
        "stations": stations, "busy_station_ids": station_ids_busy(stations) if stations else set(),
        "open_attempt": None if preview else attempt_open_of(request.user),
    })


@login_required
@require_POST
def assignment_launch(request: HttpRequest, course_id: int, assignment_id: int) -> HttpResponse:
    """Start an attempt on one of my organisation's stations."""
    item = selectors.course_item_for_student(request.user, course_id, assignment_id)
    if item is None:
        raise Http404("No such assignment in your courses.")
    station = stations_visible_to(request.user).filter(pk=request.POST.get("station") or 0).first()
    if station is None:
        messages.error(request, _("Choose one of your organisation's stations."))
        return redirect("courses:assignment", course_id=course_id, assignment_id=assignment_id)
    try:
        attempt: Attempt = assignment_services.attempt_launch(student=request.user, assignment=item.assignment,
                                                              station=station)
    except ValidationError as error:
        messages.error(request, " ".join(error.messages))
        return redirect("courses:assignment", course_id=course_id, assignment_id=assignment_id)
    messages.success(request, _("Attempt launched on %(station)s. Go to the station to begin.") % {"station": station.name})
    return redirect("assignments:attempt_detail", attempt_id=attempt.pk)


def _status_of(refusal: ValidationError) -> int:
    """403 for what the course's rules refuse (tries, cool-down, passed), 400 for bad input."""
    return 403 if getattr(refusal, "code", None) == "refused" else 400


@login_required
@require_http_methods(["GET", "POST"])
def quiz_take(request: HttpRequest, course_id: int, kind: str) -> HttpResponse:
    """The course's final or practice test: where I stand (tries left, the next possible try),
    my last score and the topics to revise, and my paper.

    POST ``action=start`` draws my paper (redirects back to it); any other POST submits it
    (redirects back to the score). A POST the course's rules refuse (tries used up, the
    cool-down, already passed) answers 403 with the reason; a bad form 400; a preview 403.
    """
    course, preview = _course_or_404(request, course_id)
    if course.quiz is None:
        raise Http404("This course has no quiz.")
    pool = QuestionPool(kind)
    context = {"course": course, "quiz": course.quiz, "kind": pool, "preview": preview,
               "needed": course.quiz_score_needed,
               "has_practice": selectors.quiz_pool(course.quiz, QuestionPool.PRACTICE).exists()}
    if preview:
        if request.method == "POST":
            raise PermissionDenied("A preview cannot be started or submitted.")
        return render(request, "courses/quiz.html", {
            **context, "standing": selectors.quiz_standing(course, request.user, pool), "tries": [],
            "form": QuizForm(paper=selectors.quiz_sample_paper(course.quiz, pool), disabled=True)})

    status, error, form = 200, None, None
    action = request.POST.get("action") if request.method == "POST" else None
    if action == "start":
        try:
            quiz_attempt_start(course=course, student=request.user, kind=pool)
            return redirect(request.path)
        except ValidationError as refusal:
            error, status = " ".join(refusal.messages), _status_of(refusal)
    standing = selectors.quiz_standing(course, request.user, pool)
    attempt = standing.open_attempt
    paper = selectors.quiz_paper(attempt) if attempt is not None else None
    if request.method == "POST" and action != "start":
        if paper is None:
            # Nothing open to grade: during the cool-down or past the limit, say which.
            error = standing.refusal or (STALE if attempt is not None else NOT_OPEN)
            status = 403 if standing.refusal else 400
        else:
            form = QuizForm(request.POST, paper=paper, attempt_id=attempt.pk)
            status = 400
            if form.is_valid():
                try:
                    done = quiz_attempt_submit(attempt=attempt, student=request.user, answers=form.answers())
                    messages.success(request, _("Your answers are in: %(score)s %%.") % {"score": f"{done.score_pct:.0f}"})
                    return redirect(request.path)
                except ValidationError as refusal:
                    form.add_error(None, refusal)
                    status = _status_of(refusal)
    if form is None and paper is not None:
        form = QuizForm(paper=paper, attempt_id=attempt.pk)
    return render(request, "courses/quiz.html", {
        **context, "standing": standing, "form": form, "error": error,
        "stale": attempt is not None and paper is None,
        "tries": selectors.quiz_tries(course, request.user, pool),
    }, status=status)


@login_required
def course_roster(request: HttpRequest, course_id: int) -> HttpResponse:
    """Instructors and company admins: each of their students on this course, with progress."""
    if not (user_is_instructor(request.user) or user_is_company_admin(request.user)):
        raise PermissionDenied("Only instructors and company admins see rosters.")
    course = selectors.course_for_roster(request.user, course_id)
    if course is None:
        raise Http404("No such course among yours.")
    return render(request, "courses/roster.html", {
        "course": course, "items": list(selectors.course_items(course)),
        "roster": selectors.course_roster(course, request.user),
        "attempts": selectors.course_recent_attempts(course, request.user),
        "quiz_tries": selectors.quiz_tries_in_course(course, request.user) if course.quiz is not None else [],
        "can_preview": selectors.course_for_preview(request.user, course.pk) is not None,
    })


@login_required
def organisation_people(request: HttpRequest) -> HttpResponse:
    """Company admins: the people of my organisations and their courses."""
    if not user_is_company_admin(request.user):
        raise PermissionDenied("Only company admins see their organisation's people.")
    organisations = []
    for organisation in organisations_administered_by(request.user):
        people = []
        for membership in members_of(organisation):
            courses = []
            if membership.role == Role.STUDENT:
                courses = [selectors.course_progress(e.course, membership.user)
                           for e in selectors.enrollments_of(membership.user)]
            people.append((membership, courses))
        organisations.append((organisation, people))
    return render(request, "courses/organisation.html", {"organisations": organisations})
