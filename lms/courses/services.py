"""Writes of courses: enrolment (one student, or a CSV file of them), quiz submission, and the
installation of the built-in course."""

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
from django.db import transaction

from assignments import builtin_course, builtin_quiz
from assignments.services import assignment_sync_from_document
from lms.accounts.models import Membership, Organisation, Role
from lms.accounts.services import user_create
from lms.courses.models import (
    Course,
    CourseAssignment,
    Enrollment,
    Option,
    Question,
    Quiz,
    QuizAttempt,
)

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


@transaction.atomic
def quiz_submit(*, quiz: Quiz, student: AbstractBaseUser, answers: Mapping[int, int]) -> QuizAttempt:
    """Score one submission: every question answered with one of its own options.

    answers : question id -> chosen option id. Raises ValidationError naming the unanswered
              question numbers, or for an option that is not one of the question's.
    """
    questions = list(quiz.questions.prefetch_related("options"))
    if not questions:
        raise ValidationError("This quiz has no questions yet.")
    missing = [str(number) for number, q in enumerate(questions, 1) if q.pk not in answers]
    if missing:
        raise ValidationError(f"Answer every question; not answered: {', '.join(missing)}.")
    correct = 0
    for number, question in enumerate(questions, 1):
        options = {option.pk: option for option in question.options.all()}
        chosen = options.get(answers[question.pk])
        if chosen is None:
            raise ValidationError(f"The answer to question {number} is not one of its options.")
        correct += chosen.correct
    total = len(questions)
    score = 100.0 * correct / total
    return QuizAttempt.objects.create(
        quiz=quiz, student=student, answers={str(q.pk): answers[q.pk] for q in questions},
        correct=correct, total=total, score_pct=score, passed=score >= quiz.pass_mark_pct,
    )


def _builtin_quiz() -> Quiz:
    """The built-in theory quiz, created or brought up to date (options in a fixed shuffled order,
    so that the right answer is not always in the same place)."""
    quiz, _ = Quiz.objects.update_or_create(
        builtin_key=builtin_quiz.QUIZ_KEY,
        defaults={"title": builtin_quiz.QUIZ_TITLE, "description": builtin_quiz.QUIZ_DESCRIPTION,
                  "pass_mark_pct": builtin_quiz.PASS_MARK_PCT, "organisation": None})
    wanted = []
    for number, question in enumerate(builtin_quiz.QUESTIONS, 1):
        order = list(range(len(question.options)))
        random.Random(f"{builtin_quiz.QUIZ_KEY}:{number}").shuffle(order)
        wanted.append((question.text, question.explanation,
                       [(question.options[i], i == question.correct) for i in order]))
    present = [(q.text, q.explanation, [(o.text, o.correct) for o in q.options.all()])
               for q in quiz.questions.prefetch_related("options")]
    if present != wanted:
        quiz.questions.all().delete()
        for number, (text, explanation, options) in enumerate(wanted, 1):
            question = Question.objects.create(quiz=quiz, position=number, text=text, explanation=explanation)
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
