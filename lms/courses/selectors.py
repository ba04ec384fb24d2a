"""Reads of courses, enrolments, quizzes and progress, scoped to who is asking.

Who sees which course: a student the published courses they are enrolled in; an instructor the
shared catalogue and the courses of the organisations they teach; a company admin the courses
their people are enrolled in; a superuser everything. An instructor who may see a course may
open its pages as a preview (:func:`course_for_preview`). Rosters list only the students the
viewer may see (``lms.accounts.selectors.students_visible_to``). Progress is computed here from
counted attempt results and final-test tries (:func:`course_progress`); where a student stands
on a quiz (tries left, the cool-down, the open paper) is :func:`quiz_standing`.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta

from django.contrib.auth import get_user_model
from django.db.models import Count, Max, Q, QuerySet
from django.utils import timezone
from django.utils.formats import date_format
from django.utils.translation import gettext as _

from assignments.models import Attempt
from assignments.selectors import attempt_summaries, pass_counts
from lms.accounts.models import Role
from lms.accounts.selectors import (
    AnyUser,
    organisations_administered_by,
    organisations_taught_by,
    students_visible_to,
    user_is_instructor,
)
from lms.courses.models import (
    Course,
    CourseAssignment,
    Enrollment,
    Option,
    Question,
    QuestionPool,
    Quiz,
    QuizAttempt,
)
from lms.courses.papers import paper_draw


def courses_taught_by(user: AnyUser) -> QuerySet[Course]:
    """Courses ``user`` may author or enrol students in: the catalogue and their organisations'."""
    if not user_is_instructor(user):
        return Course.objects.none()
    if user.is_superuser:
        return Course.objects.all()
    return Course.objects.filter(Q(organisation__isnull=True) | Q(organisation__in=organisations_taught_by(user)))


def courses_editable_by(user: AnyUser) -> QuerySet[Course]:
    """Courses ``user`` may change: their organisations' (the catalogue only for a superuser)."""
    if user.is_authenticated and user.is_superuser:
        return Course.objects.all()
    return Course.objects.filter(organisation__in=organisations_taught_by(user))


def quizzes_taught_by(user: AnyUser) -> QuerySet[Quiz]:
    if not user_is_instructor(user):
        return Quiz.objects.none()
    if user.is_superuser:
        return Quiz.objects.all()
    return Quiz.objects.filter(Q(organisation__isnull=True) | Q(organisation__in=organisations_taught_by(user)))


def quizzes_editable_by(user: AnyUser) -> QuerySet[Quiz]:
    if user.is_authenticated and user.is_superuser:
        return Quiz.objects.all()
    return Quiz.objects.filter(organisation__in=organisations_taught_by(user))


def enrollments_of(student: AnyUser) -> QuerySet[Enrollment]:
    """The student's enrolments in published courses."""
    if not student.is_authenticated:
        return Enrollment.objects.none()
    return Enrollment.objects.filter(student=student, course__published=True).select_related("course__quiz")


def enrollment_get(student: AnyUser, course_id: int) -> Enrollment | None:
    """The student's enrolment in a published course, or None."""
    return enrollments_of(student).filter(course_id=course_id).first()


def course_item_for_student(student: AnyUser, course_id: int, assignment_id: int) -> CourseAssignment | None:
    """The published assignment ``assignment_id`` of a course the student is enrolled in, or None."""
    if enrollment_get(student, course_id) is None:
        return None
    return (CourseAssignment.objects.filter(course_id=course_id, assignment_id=assignment_id,
                                            assignment__published=True)
            .select_related("course", "assignment").first())


def course_for_preview(viewer: AnyUser, course_id: int) -> Course | None:
    """A course ``viewer`` may preview as its students see it: one they teach (the shared
    catalogue, or their organisations'), published or not."""
    return courses_taught_by(viewer).filter(pk=course_id).first()


def course_item_for_preview(viewer: AnyUser, course_id: int, assignment_id: int) -> CourseAssignment | None:
    """An assignment of a course ``viewer`` may preview, published or not, or None."""
    if course_for_preview(viewer, course_id) is None:
        return None
    return (CourseAssignment.objects.filter(course_id=course_id, assignment_id=assignment_id)
            .select_related("course", "assignment").first())


def course_items(course: Course) -> QuerySet[CourseAssignment]:
    return course.items.select_related("assignment").order_by("position", "pk")


@dataclass(frozen=True)
class ItemProgress:
    """Where a student stands on one assignment of a course."""

    item: CourseAssignment
    passes: int
    attempts: int
    best_score: float | None

    @property
    def done(self) -> bool:
        return self.passes >= self.item.passes_required


@dataclass(frozen=True)
class CourseProgress:
    """Where a student stands on a course.

    A course is complete when every required assignment has its passes and, if it has a quiz,
    the best final-test score reaches the score the course needs (practice never counts).
    ``percent`` counts the required assignments and the quiz as equal steps.
    """

    course: Course
    items: tuple[ItemProgress, ...]
    quiz_best_pct: float | None
    quiz_needed_pct: int | None
    quiz_tries_used: int = 0

    @property
    def quiz_passed(self) -> bool:
        if self.quiz_needed_pct is None:
            return True
        return self.quiz_best_pct is not None and self.quiz_best_pct >= self.quiz_needed_pct

    @property
    def steps_total(self) -> int:
        return sum(1 for p in self.items if p.item.required) + (self.quiz_needed_pct is not None)

    @property
    def steps_done(self) -> int:
        done = sum(1 for p in self.items if p.item.required and p.done)
        return done + (self.quiz_needed_pct is not None and self.quiz_passed)

    @property
    def percent(self) -> int:
        return 100 if self.steps_total == 0 else int(100 * self.steps_done // self.steps_total)

    @property
    def complete(self) -> bool:
        return self.steps_done == self.steps_total

    @property
    def next_item(self) -> ItemProgress | None:
        """The first required assignment not done yet."""
        return next((p for p in self.items if p.item.required and not p.done), None)


def quiz_tries(course: Course, student: AnyUser, kind: QuestionPool) -> QuerySet[QuizAttempt]:
    """The submitted tries of ``kind`` on ``course``'s current quiz by ``student``, newest first."""
    return QuizAttempt.objects.filter(course=course, quiz=course.quiz, student=student, kind=kind,
                                      submitted_at__isnull=False).order_by("-submitted_at", "-pk")


def quiz_best_score(course: Course, student: AnyUser) -> float | None:
    """The student's best final-test score on ``course``'s quiz: the only score that counts."""
    if course.quiz is None:
        return None
    return quiz_tries(course, student, QuestionPool.FINAL).aggregate(best=Max("score_pct"))["best"]


def quiz_pool(quiz: Quiz, kind: QuestionPool) -> QuerySet[Question]:
    """The questions of one pool of ``quiz``, with their options."""
    return quiz.questions.filter(pool=kind).prefetch_related("options")


@dataclass(frozen=True)
class PaperQuestion:
    """A question as a paper shows it: its options in the paper's order."""

    question: Question
    options: tuple[Option, ...]


def paper_questions(quiz: Quiz, paper: list[dict]) -> list[PaperQuestion] | None:
    """The questions of ``paper`` (``QuizAttempt.paper``'s shape) with their options, in the order
    drawn; None when ``quiz``'s bank has changed since the draw (a question or an option gone, or
    options added), so that the paper can no longer be shown or graded as it was drawn."""
    ids = [entry["question"] for entry in paper]
    questions = {q.pk: q for q in Question.objects.filter(quiz=quiz, pk__in=ids).prefetch_related("options")}
    resolved = []
    for entry in paper:
        question = questions.get(entry["question"])
        if question is None:
            return None
        options = {option.pk: option for option in question.options.all()}
        if sorted(options) != sorted(entry["options"]):
            return None
        resolved.append(PaperQuestion(question, tuple(options[pk] for pk in entry["options"])))
    return resolved


def quiz_paper(attempt: QuizAttempt) -> list[PaperQuestion] | None:
    """The paper of ``attempt`` as :func:`paper_questions` resolves it."""
    return paper_questions(attempt.quiz, attempt.paper)


def quiz_sample_paper(quiz: Quiz, kind: QuestionPool) -> list[PaperQuestion]:
    """A paper drawn as a student's would be, but not stored: what an instructor's preview shows."""
    return paper_questions(quiz, paper_draw(list(quiz_pool(quiz, kind)), quiz.paper_size(kind))) or []


def quiz_open_attempt(course: Course, student: AnyUser, kind: QuestionPool) -> QuizAttempt | None:
    """The student's paper of ``kind`` on ``course`` that is drawn but not yet submitted."""
    return QuizAttempt.objects.filter(course=course, student=student, kind=kind, submitted_at__isnull=True).first()


@dataclass(frozen=True)
class QuizStanding:
    """Where a student stands on one test (practice or final) of a course's quiz.

    max_tries : the course's limit on final-test tries; None for practice (no limit)
    next_try_at : when the cool-down after the last failed final-test try ends, if it has not
    pool_size : how many questions the pool holds (0: this test cannot be taken)
    """

    course: Course
    kind: QuestionPool
    tries_used: int
    max_tries: int | None
    best_pct: float | None
    needed_pct: int | None
    next_try_at: datetime | None
    open_attempt: QuizAttempt | None
    last_try: QuizAttempt | None
    pool_size: int

    @property
    def passed(self) -> bool:
        return (self.kind == QuestionPool.FINAL and self.best_pct is not None and self.needed_pct is not None
                and self.best_pct >= self.needed_pct)

    @property
    def tries_left(self) -> int | None:
        return None if self.max_tries is None else max(0, self.max_tries - self.tries_used)

    @property
    def refusal(self) -> str | None:
        """Why a new paper cannot be drawn now, in words for the student; None when it can."""
        if self.pool_size == 0:
            if self.kind == QuestionPool.PRACTICE:
                return _("This quiz has no practice questions yet.")
            return _("This quiz has no final-test questions yet.")
        if self.kind == QuestionPool.PRACTICE:
            return None
        if self.passed:
            return _("You have passed the final test: there is nothing more to take.")
        if self.tries_left == 0:
            return _("You have used all %(tries)s tries of the final test. "
                     "Talk to your instructor about what to do next.") % {"tries": self.max_tries}
        if self.next_try_at is not None:
            at = timezone.localtime(self.next_try_at)
            return _("Your next try of the final test is possible from %(when)s, %(hours)s h after your last "
                     "try. Revise the topics of your last score meanwhile.") % {
                         "when": f"{date_format(at, 'd F Y, H:i')} {at.tzname()}",
                         "hours": self.course.quiz_cooldown_hours}
        return None


def quiz_standing(course: Course, student: AnyUser, kind: QuestionPool) -> QuizStanding:
    """How many tries ``student`` has used and has left on ``course``'s quiz, whether the cool-down
    holds, and their open paper (callers check that ``course`` has a quiz)."""
    tries = quiz_tries(course, student, kind)
    last = tries.first()
    next_try_at = None
    if kind == QuestionPool.FINAL and last is not None and not last.passed and course.quiz_cooldown_hours:
        ends = last.submitted_at + timedelta(hours=course.quiz_cooldown_hours)
        next_try_at = ends if ends > timezone.now() else None
    return QuizStanding(
        course=course, kind=kind, tries_used=tries.count(),
        max_tries=course.quiz_max_tries if kind == QuestionPool.FINAL else None,
        best_pct=tries.aggregate(best=Max("score_pct"))["best"], needed_pct=course.quiz_score_needed,
        next_try_at=next_try_at, open_attempt=quiz_open_attempt(course, student, kind), last_try=last,
        pool_size=course.quiz.questions.filter(pool=kind).count(),
    )


def quiz_tries_in_course(course: Course, viewer: AnyUser) -> QuerySet[QuizAttempt]:
    """Every quiz try on ``course`` (practice and final, open or submitted) by the students
    ``viewer`` may see, newest first: what the roster shows the instructor."""
    return (QuizAttempt.objects.filter(course=course, student__in=students_visible_to(viewer))
            .select_related("student", "quiz").order_by("-started_at", "-pk"))


def course_progress(course: Course, student: AnyUser) -> CourseProgress:
    """Progress of ``student`` on ``course`` (callers check that the viewer may see it)."""
    items = list(course_items(course))
    ids = [item.assignment_id for item in items]
    passes = pass_counts(student, ids)
    summaries = attempt_summaries(student, ids)
    progress = tuple(
        ItemProgress(item=item, passes=passes.get(item.assignment_id, 0),
                     attempts=summaries.get(item.assignment_id, {}).get("attempts", 0),
                     best_score=summaries.get(item.assignment_id, {}).get("best_score"))
        for item in items
    )
    tries = quiz_tries(course, student, QuestionPool.FINAL).count() if course.quiz is not None else 0
    return CourseProgress(course=course, items=progress, quiz_best_pct=quiz_best_score(course, student),
                          quiz_needed_pct=course.quiz_score_needed, quiz_tries_used=tries)


def course_roster(course: Course, viewer: AnyUser) -> list[tuple[Enrollment, CourseProgress]]:
    """The enrolments of ``course`` whose students ``viewer`` may see, with their progress."""
    enrollments = (course.enrollments.filter(student__in=students_visible_to(viewer))
                   .select_related("student").order_by("student__last_name", "student__username"))
    return [(enrollment, course_progress(course, enrollment.student)) for enrollment in enrollments]


def course_recent_attempts(course: Course, viewer: AnyUser, limit: int = 20) -> QuerySet:
    """The latest attempts on ``course``'s assignments by its students that ``viewer`` may see."""
    students = course.enrollments.filter(student__in=students_visible_to(viewer)).values("student")
    return (Attempt.objects.filter(student__in=students, version__assignment__course_items__course=course)
            .select_related("student", "version__assignment", "result")
            .order_by("-launched_at", "-pk")[:limit])


def course_for_roster(viewer: AnyUser, course_id: int) -> Course | None:
    """A course whose roster ``viewer`` may open: one they teach, or, for a company admin, one
    their people are enrolled in."""
    taught = courses_taught_by(viewer).filter(pk=course_id).first()
    if taught is not None:
        return taught
    return courses_of_company(viewer).filter(pk=course_id).first()


def courses_of_company(viewer: AnyUser) -> QuerySet[Course]:
    """Courses the people of the organisations ``viewer`` administers are enrolled in."""
    organisations = organisations_administered_by(viewer)
    return Course.objects.filter(
        enrollments__student__memberships__organisation__in=organisations).distinct()


@dataclass(frozen=True)
class CompanyCourse:
    """A course as a company admin's list shows it: how many of their people take it and have
    completed it."""

    course: Course
    enrolled: int
    complete: int


def company_courses(viewer: AnyUser) -> list[CompanyCourse]:
    """The courses the people of the organisations ``viewer`` administers take, each with the
    count of those people enrolled and of those who have completed it (never other companies')."""
    people = get_user_model().objects.filter(memberships__role=Role.STUDENT,
                                             memberships__organisation__in=organisations_administered_by(viewer))
    courses = (courses_of_company(viewer)
               .annotate(_enrolled=Count("enrollments", filter=Q(enrollments__student__in=people), distinct=True))
               .filter(_enrolled__gt=0).select_related("quiz").order_by("title", "pk"))
    summaries = []
    for course in courses:
        enrollments = course.enrollments.filter(student__in=people).select_related("student")
        complete = sum(1 for e in enrollments if course_progress(course, e.student).complete)
        summaries.append(CompanyCourse(course=course, enrolled=course._enrolled, complete=complete))
    return summaries
