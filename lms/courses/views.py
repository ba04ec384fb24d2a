"""Course pages: my courses, a course, an assignment, the quiz, the roster, my organisation.

Views stay thin: they ask the selectors what the user may see (another organisation's course,
student or roster answers 404, a page for another role 403) and call the services to write.
An instructor who teaches a course sees its course and assignment pages as a preview: the
student's page, marked as such, with nothing to start or submit.
"""

from __future__ import annotations

from django.contrib import messages
from django.contrib.auth.decorators import login_required
from django.core.exceptions import PermissionDenied, ValidationError
from django.http import Http404, HttpRequest, HttpResponse
from django.shortcuts import redirect, render
from django.views.decorators.http import require_http_methods, require_POST

from assignments import services as assignment_services
from assignments.models import Attempt
from assignments.selectors import assignment_scenario, attempts_of
from assignments.wording import ending_sentence, requirement_sentence
from lms.accounts.models import Role
from lms.accounts.selectors import (
    members_of,
    organisations_administered_by,
    user_is_company_admin,
    user_is_instructor,
)
from lms.courses import selectors
from lms.courses.forms import QuizForm
from lms.courses.models import Course
from lms.courses.services import quiz_submit
from lms.stations.selectors import stations_visible_to


@login_required
def course_list(request: HttpRequest) -> HttpResponse:
    """The courses I take, with my progress; the courses I teach; the courses my people take."""
    enrolled = [(e, selectors.course_progress(e.course, request.user))
                for e in selectors.enrollments_of(request.user)]
    taught = selectors.courses_taught_by(request.user) if user_is_instructor(request.user) else []
    company = selectors.company_courses(request.user) if user_is_company_admin(request.user) else []
    return render(request, "courses/course_list.html", {"enrolled": enrolled, "taught": taught, "company": company})


def _enrollment_or_404(request: HttpRequest, course_id: int):
    enrollment = selectors.enrollment_get(request.user, course_id)
    if enrollment is None:
        raise Http404("You are not enrolled in this course.")
    return enrollment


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


@login_required
def course_detail(request: HttpRequest, course_id: int) -> HttpResponse:
    """A course I am enrolled in (or, for its instructors, a preview): its assignments in order
    with my progress, and the quiz."""
    course, preview = _course_or_404(request, course_id)
    progress = selectors.course_progress(course, request.user)
    return render(request, "courses/course_detail.html", {"course": course, "progress": progress, "preview": preview})


def _rules_in_words(scenario) -> tuple[list[str], list[str]]:
    requirements = [requirement_sentence(r.metric, r.op, r.value, r.region) for r in scenario.rules.requirements]
    endings = [ending_sentence(c.metric, c.op, c.value, c.region) for c in scenario.rules.ending_conditions]
    if scenario.time_limit_s is not None:
        endings.append(f"Ends after {scenario.time_limit_s:g} s")
    return requirements, endings


@login_required
def assignment_page(request: HttpRequest, course_id: int, assignment_id: int) -> HttpResponse:
    """The goal, the requirements in plain words with units, how it ends, and Start (for its
    instructors a preview, without Start)."""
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
    attempts = [] if preview else attempts_of(request.user).filter(version__assignment=assignment)[:10]
    return render(request, "courses/assignment_page.html", {
        "course": item.course, "item": item, "assignment": assignment, "scenario": scenario,
        "requirements": requirements, "endings": endings, "attempts": attempts, "preview": preview,
        "stations": [] if preview else stations_visible_to(request.user),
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
        messages.error(request, "Choose one of your organisation's stations.")
        return redirect("courses:assignment", course_id=course_id, assignment_id=assignment_id)
    try:
        attempt: Attempt = assignment_services.attempt_launch(student=request.user, assignment=item.assignment,
                                                              station=station)
    except ValidationError as error:
        messages.error(request, " ".join(error.messages))
        return redirect("courses:assignment", course_id=course_id, assignment_id=assignment_id)
    messages.success(request, f"Attempt launched on {station.name}. Go to the station to begin.")
    return redirect("assignments:attempt_detail", attempt_id=attempt.pk)


@login_required
@require_http_methods(["GET", "POST"])
def quiz_take(request: HttpRequest, course_id: int) -> HttpResponse:
    """The course's theory quiz; after submitting, the score and each question's right answer."""
    enrollment = _enrollment_or_404(request, course_id)
    course = enrollment.course
    if course.quiz is None:
        raise Http404("This course has no quiz.")
    form = QuizForm(request.POST or None, quiz=course.quiz)
    submission = None
    if request.method == "POST" and form.is_valid():
        try:
            submission = quiz_submit(quiz=course.quiz, student=request.user, answers=form.answers())
        except ValidationError as error:
            form.add_error(None, error)
    best = selectors.quiz_best_score(request.user, course.quiz)
    return render(request, "courses/quiz.html", {
        "course": course, "quiz": course.quiz, "form": form, "submission": submission, "best": best,
        "needed": course.quiz_score_needed,
    }, status=400 if request.method == "POST" and submission is None else 200)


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
