"""Writes of courses: enrolment (one student, or a CSV file of them), quiz tries (drawing a paper
and grading it), and the installation of the built-in course."""

from __future__ import annotations

import csv
import io
import random
import secrets
from collections.abc import Mapping
from dataclasses import dataclass, field

from django.contrib.auth import get_user_model
from django.contrib.auth.models import AbstractBaseUser
from django.core.exceptions import ValidationError
from django.core.validators import validate_email
from django.db import IntegrityError, transaction
from django.utils import timezone

from assignments import builtin_course, builtin_quiz
from assignments.services import assignment_sync_from_document
from lms.accounts.models import Membership, Organisation, Role
from lms.accounts.services import user_create
from lms.courses import selectors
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

CSV_COLUMNS = ("username", "email", "first_name", "last_name")
CSV_MAX_BYTES = 1_000_000
CSV_MAX_ROWS = 5_000


@transaction.atomic
def enrollment_create(*, course: Course, student: AbstractBaseUser,
                      by: AbstractBaseUser | None = None) -> tuple[Enrollment, bool]:
    """Enrol ``student`` in ``course``; returns the enrolment and whether it is new."""
    if not Membership.objects.filter(user=student, role=Role.STUDENT).exists():
        raise ValidationError(f"{student} is not a student.")
    return Enrollment.objects.get_or_create(course=course, student=student, defaults={"enrolled_by": by})


@dataclass(frozen=True)
class CsvRow:
    """One line of an enrolment file and what happened to it."""

    line: int
    username: str
    outcome: str          # "enrolled", "already enrolled", "refused"
    detail: str = ""      # why it was refused, or that the account was created
    password: str = ""    # the initial password of an account created here (shown once)


@dataclass
class EnrolmentReport:
    rows: list[CsvRow] = field(default_factory=list)

    @property
    def enrolled(self) -> list[CsvRow]:
        return [row for row in self.rows if row.outcome == "enrolled"]

    @property
    def already(self) -> list[CsvRow]:
        return [row for row in self.rows if row.outcome == "already enrolled"]

    @property
    def refused(self) -> list[CsvRow]:
        return [row for row in self.rows if row.outcome == "refused"]


def _read_csv(data: bytes) -> list[tuple[int, dict[str, str]]]:
    """The rows of an enrolment file; ValidationError for a file that is not one."""
    if len(data) > CSV_MAX_BYTES:
        raise ValidationError(f"The file is larger than {CSV_MAX_BYTES // 1000} kB.")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise ValidationError("The file is not UTF-8 text; save it as CSV (UTF-8).") from None
    reader = csv.DictReader(io.StringIO(text))
    header = [name.strip().lower() for name in (reader.fieldnames or [])]
    if "username" not in header:
        raise ValidationError(f"The first line must name the columns, with at least 'username' "
                              f"(allowed: {', '.join(CSV_COLUMNS)}).")
    unknown = [name for name in header if name and name not in CSV_COLUMNS]
    if unknown:
        raise ValidationError(f"Unknown column(s) {', '.join(unknown)}; allowed: {', '.join(CSV_COLUMNS)}.")
    reader.fieldnames = header
    rows = []
    try:
        for raw in reader:
            if len(rows) >= CSV_MAX_ROWS:
                raise ValidationError(f"The file has more than {CSV_MAX_ROWS} rows.")
            if not any((value or "").strip() for key, value in raw.items() if key is not None):
                continue
            rows.append((reader.line_num, {key: (raw.get(key) or "").strip() for key in CSV_COLUMNS}))
    except csv.Error as error:
        raise ValidationError(f"The file is not valid CSV: {error} (line {reader.line_num}).") from None
    return rows


def _enrol_row(*, course: Course, organisation: Organisation, by: AbstractBaseUser | None,
               line: int, row: dict[str, str]) -> CsvRow:
    User = get_user_model()
    username = row["username"]
    if not username:
        return CsvRow(line, username, "refused", "the username is missing")
    if row["email"]:
        try:
            validate_email(row["email"])
        except ValidationError:
            return CsvRow(line, username, "refused", f"{row['email']!r} is not an e-mail address")
    user = User.objects.filter(username=username).first()
    password = ""
    if user is None:
        password = secrets.token_urlsafe(9)
        try:
            with transaction.atomic():
                user = user_create(username=username, organisation=organisation, role=Role.STUDENT,
                                   password=password, email=row["email"], first_name=row["first_name"],
                                   last_name=row["last_name"])
        except ValidationError as error:
            return CsvRow(line, username, "refused", "; ".join(error.messages))
    else:
        membership = Membership.objects.filter(user=user, organisation=organisation).first()
        if membership is None:
            # Say nothing of which organisation holds the name: never another company's data.
            return CsvRow(line, username, "refused", f"this username belongs to an account outside {organisation}")
        if membership.role != Role.STUDENT:
            return CsvRow(line, username, "refused", f"not a student: the account's role here is {membership.get_role_display().lower()}")
    _, created = enrollment_create(course=course, student=user, by=by)
    if not created:
        return CsvRow(line, username, "already enrolled")
    return CsvRow(line, username, "enrolled", "account created" if password else "", password)


@transaction.atomic
def enrollment_bulk_from_csv(*, course: Course, organisation: Organisation, data: bytes,
                             by: AbstractBaseUser | None) -> EnrolmentReport:
    """Enrol the students listed in a CSV file into ``course``.

    The file has a header line with ``username`` and optionally ``email``, ``first_name``,
    ``last_name``. Existing students of ``organisation`` are enrolled; unknown usernames get a new
    student account in ``organisation`` with an initial password (in the report, shown once).
    Rows that cannot be used are refused with the reason; the others are applied. A file that
    is not such a CSV raises ValidationError and changes nothing.
    """
    report = EnrolmentReport()
    seen: dict[str, int] = {}
    for line, row in _read_csv(data):
        username = row["username"]
        if username and username in seen:
            report.rows.append(CsvRow(line, username, "refused", f"the username is already on line {seen[username]}"))
            continue
        seen[username] = line
        report.rows.append(_enrol_row(course=course, organisation=organisation, by=by, line=line, row=row))
    return report


NOT_ON_PAPER = "An answer was given to a question that is not on your paper; nothing was recorded."
STALE = "The quiz has changed since this paper was drawn; open the quiz again for a new paper."


def _refuse(message: str) -> ValidationError:
    """A refusal by the rules of the course (tries used up, cool-down, passed): code "refused"."""
    return ValidationError(message, code="refused")


@transaction.atomic
def quiz_attempt_start(*, course: Course, student: AbstractBaseUser, kind: QuestionPool,
                       rng: random.Random | None = None) -> QuizAttempt:
    """The student's open paper of ``kind`` on ``course``'s quiz, drawn now if none is open.

    The paper is drawn from the pool of ``kind`` (``lms.courses.papers``) and stored with the try.
    A final-test paper is refused (ValidationError, code "refused") once the test is passed,
    when the course's tries are used up, or during the cool-down after a failed try; any paper
    for a student not enrolled, a course without a quiz, or an empty pool. An open paper that the
    bank no longer matches (a question or option deleted or added) is withdrawn and drawn anew:
    it was never submitted, so it is not a try.
    """
    if course.quiz is None:
        raise ValidationError("This course has no quiz.")
    if not Enrollment.objects.filter(course=course, student=student).exists():
        raise ValidationError("You are not enrolled in this course.")
    open_attempt = selectors.quiz_open_attempt(course, student, kind)
    if open_attempt is not None:
        if open_attempt.quiz_id == course.quiz_id and selectors.quiz_paper(open_attempt) is not None:
            return open_attempt
        open_attempt.delete()
    standing = selectors.quiz_standing(course, student, kind)
    if standing.refusal is not None:
        raise _refuse(standing.refusal)
    quiz = course.quiz
    paper = paper_draw(list(selectors.quiz_pool(quiz, kind)), quiz.paper_size(kind), rng)
    try:
        with transaction.atomic():
            return QuizAttempt.objects.create(quiz=quiz, course=course, student=student, kind=kind,
                                              paper=paper, total=len(paper))
    except IntegrityError:
        # Two requests drew at once; the database kept one open paper (quiz_attempt_one_open_paper).
        return selectors.quiz_open_attempt(course, student, kind)


@transaction.atomic
def quiz_attempt_submit(*, attempt: QuizAttempt, student: AbstractBaseUser,
                        answers: Mapping[int, int]) -> QuizAttempt:
    """Grade the open paper ``attempt`` with ``answers`` and close it.

    answers : question id -> chosen option id, for exactly the questions on the paper. Raises
              ValidationError, changing nothing, for another student's or a submitted paper, an
              answer to a question not on the paper, an option that is not one of its question's,
              an unanswered question (naming the numbers), a paper the bank no longer matches; and
              with code "refused" when the final test may no longer be taken (see
              :func:`quiz_attempt_start`). The score counts the right answers; ``passed`` compares
              it with what the course needs; ``topics_missed`` names the topics of the wrong ones.
    """
    attempt = QuizAttempt.objects.select_for_update().get(pk=attempt.pk)
    if attempt.student_id != student.pk:
        raise ValidationError("This paper is not yours.")
    if attempt.submitted_at is not None:
        raise ValidationError("This paper has been submitted already.")
    course = attempt.course
    if attempt.kind == QuestionPool.FINAL:
        standing = selectors.quiz_standing(course, student, QuestionPool.FINAL)
        if standing.refusal is not None:
            raise _refuse(standing.refusal)
    paper = selectors.quiz_paper(attempt)
    if paper is None or attempt.quiz_id != course.quiz_id:
        raise ValidationError(STALE)
    on_paper = {entry.question.pk for entry in paper}
    if set(answers) - on_paper:
        raise ValidationError(NOT_ON_PAPER)
    missing = [str(number) for number, entry in enumerate(paper, 1) if entry.question.pk not in answers]
    if missing:
        raise ValidationError(f"Answer every question; not answered: {', '.join(missing)}.")
    correct = 0
    asked: dict[str, int] = {}
    wrong: dict[str, int] = {}
    for number, entry in enumerate(paper, 1):
        chosen = next((option for option in entry.options if option.pk == answers[entry.question.pk]), None)
        if chosen is None:
            raise ValidationError(f"The answer to question {number} is not one of its options.")
        topic = entry.question.topic
        asked[topic] = asked.get(topic, 0) + 1
        if chosen.correct:
            correct += 1
        else:
            wrong[topic] = wrong.get(topic, 0) + 1
    score = 100.0 * correct / len(paper)
    attempt.answers = {str(entry.question.pk): answers[entry.question.pk] for entry in paper}
    attempt.correct = correct
    attempt.score_pct = score
    attempt.passed = score >= course.quiz_score_needed
    # Most wrong first: what to revise before the next try.
    attempt.topics_missed = [{"topic": topic, "wrong": count, "asked": asked[topic]}
                             for topic, count in sorted(wrong.items(), key=lambda item: (-item[1], item[0]))]
    attempt.submitted_at = timezone.now()
    attempt.save(update_fields=["answers", "correct", "score_pct", "passed", "topics_missed", "submitted_at"])
    return attempt


def _builtin_quiz() -> Quiz:
    """The built-in theory quiz, created or brought up to date (options in a fixed shuffled order,
    so that the right answer is not always in the same place even before a paper shuffles them)."""
    quiz, _ = Quiz.objects.update_or_create(
        builtin_key=builtin_quiz.QUIZ_KEY,
        defaults={"title": builtin_quiz.QUIZ_TITLE, "description": builtin_quiz.QUIZ_DESCRIPTION,
                  "pass_mark_pct": builtin_quiz.PASS_MARK_PCT, "organisation": None,
                  "final_question_count": builtin_quiz.FINAL_QUESTION_COUNT,
                  "practice_question_count": builtin_quiz.PRACTICE_QUESTION_COUNT})
    wanted = []
    for number, question in enumerate(builtin_quiz.QUESTIONS, 1):
        order = list(range(len(question.options)))
        random.Random(f"{builtin_quiz.QUIZ_KEY}:{number}").shuffle(order)
        pool = QuestionPool.PRACTICE if question.practice else QuestionPool.FINAL
        wanted.append((question.text, question.topic, pool, question.explanation,
                       [(question.options[i], i == question.correct) for i in order]))
    present = [(q.text, q.topic, q.pool, q.explanation, [(o.text, o.correct) for o in q.options.all()])
               for q in quiz.questions.prefetch_related("options")]
    if present != wanted:
        quiz.questions.all().delete()
        for number, (text, topic, pool, explanation, options) in enumerate(wanted, 1):
            question = Question.objects.create(quiz=quiz, position=number, text=text, topic=topic, pool=pool,
                                               explanation=explanation)
            Option.objects.bulk_create([Option(question=question, position=position, text=option, correct=correct)
                                        for position, (option, correct) in enumerate(options, 1)])
    return quiz


@transaction.atomic
def builtin_course_install() -> Course:
    """Install "Shotcrete nozzleman — basic" (assignments, quiz, course) in the shared catalogue.

    Idempotent: installing again changes nothing; a changed definition updates the rows and
    freezes new assignment versions, while attempts keep the versions they ran.
    """
    quiz = _builtin_quiz()
    course, _ = Course.objects.update_or_create(
        builtin_key=builtin_course.COURSE_KEY,
        defaults={"title": builtin_course.COURSE_TITLE, "description": builtin_course.COURSE_DESCRIPTION,
                  "organisation": None, "quiz": quiz, "quiz_min_score_pct": None, "published": True,
                  "certificate_validity_months": builtin_course.CERTIFICATE_VALIDITY_MONTHS})
    keep = []
    for position, spec in enumerate(builtin_course.ASSIGNMENTS, 1):
        assignment = assignment_sync_from_document(key=spec.key, document=spec.document())
        item, _ = CourseAssignment.objects.update_or_create(
            course=course, assignment=assignment,
            defaults={"position": position, "required": spec.required, "passes_required": spec.passes_required})
        keep.append(item.pk)
    course.items.exclude(pk__in=keep).delete()
    return course
