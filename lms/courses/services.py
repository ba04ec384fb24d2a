"""Writes of courses: enrolment (one student, or a CSV file of them: previewed as a plan, then
confirmed), quiz tries (drawing a paper and grading it), and the installation of the built-in
course."""

from __future__ import annotations

import csv
import dataclasses
import enum
import hashlib
import io
import json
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
from django.utils.translation import gettext as _
from django.utils.translation import gettext_lazy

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


class CsvAction(enum.StrEnum):
    """What a row of an enrolment file does."""

    ENROL = "enrol"                 # enrol an existing student of the organisation
    ALREADY = "already enrolled"    # nothing to do
    CREATE = "create"               # create a student account in the organisation, and enrol it
    REFUSE = "refuse"               # nothing: the row cannot be used (``detail`` says why)


@dataclass(frozen=True)
class CsvRow:
    """One line of an enrolment file and what it does.

    username : as written in the file
    account : the username of the account enrolled or to be created ("" when refused)
    """

    line: int
    username: str
    action: CsvAction
    account: str = ""
    detail: str = ""
    email: str = ""
    first_name: str = ""
    last_name: str = ""


@dataclass(frozen=True)
class EnrolmentPlan:
    """What an enrolment file would do to one course, row by row; :attr:`digest` names it, so
    that a confirmation carries out exactly the plan that was shown."""

    course_id: int
    organisation_id: int
    rows: tuple[CsvRow, ...]

    def of(self, action: CsvAction) -> list[CsvRow]:
        return [row for row in self.rows if row.action == action]

    @property
    def enrol(self) -> list[CsvRow]:
        return self.of(CsvAction.ENROL)

    @property
    def create(self) -> list[CsvRow]:
        return self.of(CsvAction.CREATE)

    @property
    def already(self) -> list[CsvRow]:
        return self.of(CsvAction.ALREADY)

    @property
    def refused(self) -> list[CsvRow]:
        return self.of(CsvAction.REFUSE)

    @property
    def digest(self) -> str:
        document = [self.course_id, self.organisation_id, [dataclasses.astuple(row) for row in self.rows]]
        return hashlib.sha256(json.dumps(document).encode()).hexdigest()


@dataclass(frozen=True)
class EnrolmentReport:
    """What a confirmed plan did: the plan, and the initial password of each account created
    (by line; shown once, never stored)."""

    plan: EnrolmentPlan
    passwords: dict[int, str] = field(default_factory=dict)

    @property
    def created(self) -> list[tuple[CsvRow, str]]:
        """Each account created, with its initial password."""
        return [(row, self.passwords[row.line]) for row in self.plan.create]


class EnrolmentPlanChanged(ValidationError):
    """The file would now do something else than the plan confirmed (someone enrolled a student
    or created an account in between); ``plan`` is what it would do now. Nothing was done."""

    def __init__(self, plan: EnrolmentPlan) -> None:
        super().__init__("Something changed since the preview: check the new preview and confirm again.")
        self.plan = plan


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


def csv_account_name(username: str, organisation: Organisation) -> str:
    """The username of an account created from an enrolment file: ``<username>@<organisation slug>``.

    Usernames are unique across organisations, so an account created under the name as written
    would fail exactly when another organisation holds it, and tell so. Qualified by the
    organisation, the name a new account gets never depends on who else exists.
    """
    suffix = f"@{organisation.slug}"
    return username if username.endswith(suffix) else username + suffix


def enrollment_csv_plan(*, course: Course, organisation: Organisation, data: bytes) -> EnrolmentPlan:
    """What enrolling the students listed in a CSV file into ``course`` would do; writes nothing.

    The file has a header line with ``username`` and optionally ``email``, ``first_name``,
    ``last_name``. A row naming a student of ``organisation`` (by their username, or by the name
    it was created under from a file) enrols them; a row naming anyone else creates a new student
    account in ``organisation`` (:func:`csv_account_name`), whether the name exists in another
    organisation or not, so that the plan never tells. Rows that cannot be used are refused with
    the reason: no username, a bad e-mail address, twice in the file, an invalid name, a member
    of ``organisation`` who is not a student. A file that is not such a CSV raises ValidationError.
    """
    User = get_user_model()
    username_field = User._meta.get_field(User.USERNAME_FIELD)
    read = _read_csv(data)
    names = {row["username"] for _line, row in read if row["username"]}
    wanted = names | {csv_account_name(name, organisation) for name in names}
    members = {m.user.username: m for m in Membership.objects.filter(organisation=organisation,
                                                                    user__username__in=wanted).select_related("user")}
    enrolled = set(Enrollment.objects.filter(course=course, student__username__in=wanted)
                   .values_list("student__username", flat=True))
    taken = set(User.objects.filter(username__in=wanted).values_list("username", flat=True))

    rows: list[CsvRow] = []
    lines: dict[str, int] = {}     # username as written -> its first line
    accounts: dict[str, int] = {}  # account enrolled or created -> its first line
    for line, row in read:
        username = row["username"]
        contact = {"email": row["email"], "first_name": row["first_name"], "last_name": row["last_name"]}
        if not username:
            rows.append(CsvRow(line, username, CsvAction.REFUSE, detail="the username is missing"))
            continue
        if username in lines:
            rows.append(CsvRow(line, username, CsvAction.REFUSE,
                               detail=f"the username is already on line {lines[username]}"))
            continue
        lines[username] = line
        if row["email"]:
            try:
                validate_email(row["email"])
            except ValidationError:
                rows.append(CsvRow(line, username, CsvAction.REFUSE, detail=f"{row['email']!r} is not an e-mail address"))
                continue
        qualified = csv_account_name(username, organisation)
        found = [members[name] for name in (username, qualified) if name in members]
        student = next((m for m in found if m.role == Role.STUDENT), None)
        if student is not None:
            account = student.user.username
            action = CsvAction.ALREADY if account in enrolled else CsvAction.ENROL
        elif found:
            rows.append(CsvRow(line, username, CsvAction.REFUSE, detail=(
                f"not a student: the account's role in {organisation} is {found[0].get_role_display().lower()}")))
            continue
        else:
            try:
                username_field.clean(qualified, None)
            except ValidationError as error:
                rows.append(CsvRow(line, username, CsvAction.REFUSE,
                                   detail=f"{qualified!r} cannot be a username: {' '.join(error.messages)}"))
                continue
            if qualified in taken:
                # Only an account made outside these files can hold a name qualified by this
                # organisation: the one case where a plan shows that a name is in use.
                rows.append(CsvRow(line, username, CsvAction.REFUSE, detail=f"the name {qualified!r} is in use"))
                continue
            account, action = qualified, CsvAction.CREATE
        first = accounts.setdefault(account, line)
        if first != line:
            rows.append(CsvRow(line, username, CsvAction.REFUSE, detail=f"the same student as line {first}"))
            continue
        rows.append(CsvRow(line, username, action, account, **(contact if action == CsvAction.CREATE else {})))
    return EnrolmentPlan(course_id=course.pk, organisation_id=organisation.pk, rows=tuple(rows))


@transaction.atomic
def enrollment_csv_apply(*, course: Course, organisation: Organisation, data: bytes, digest: str,
                         by: AbstractBaseUser | None) -> EnrolmentReport:
    """Carry out the plan of :func:`enrollment_csv_plan` for this file, exactly as previewed.

    digest : the :attr:`EnrolmentPlan.digest` of the plan that was shown and confirmed.
    The plan is made again; if it is no longer the one confirmed, EnrolmentPlanChanged is raised
    with the new plan and nothing is done. Otherwise existing students are enrolled and new
    student accounts created (each with an initial password, returned in the report) and
    enrolled; refused rows change nothing.
    """
    plan = enrollment_csv_plan(course=course, organisation=organisation, data=data)
    if plan.digest != digest:
        raise EnrolmentPlanChanged(plan)
    User = get_user_model()
    passwords: dict[int, str] = {}
    try:
        for row in plan.rows:
            if row.action == CsvAction.ENROL:
                enrollment_create(course=course, student=User.objects.get(username=row.account), by=by)
            elif row.action == CsvAction.CREATE:
                passwords[row.line] = secrets.token_urlsafe(9)
                student = user_create(username=row.account, organisation=organisation, role=Role.STUDENT,
                                      password=passwords[row.line], email=row.email,
                                      first_name=row.first_name, last_name=row.last_name)
                enrollment_create(course=course, student=student, by=by)
    except IntegrityError:
        # Another enrolment of the same people ran at the same moment; this one undoes itself.
        raise ValidationError("Another enrolment changed these accounts at the same moment; "
                              "nothing was done: preview the file again.") from None
    return EnrolmentReport(plan=plan, passwords=passwords)


NOT_ON_PAPER = gettext_lazy("An answer was given to a question that is not on your paper; nothing was recorded.")
STALE = gettext_lazy("The quiz has changed since this paper was drawn; open the quiz again for a new paper.")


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
        raise ValidationError(_("This course has no quiz."))
    if not Enrollment.objects.filter(course=course, student=student).exists():
        raise ValidationError(_("You are not enrolled in this course."))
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
        raise ValidationError(_("This paper is not yours."))
    if attempt.submitted_at is not None:
        raise ValidationError(_("This paper has been submitted already."))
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
        raise ValidationError(_("Answer every question; not answered: %(numbers)s.") % {"numbers": ", ".join(missing)})
    correct = 0
    asked: dict[str, int] = {}
    wrong: dict[str, int] = {}
    for number, entry in enumerate(paper, 1):
        chosen = next((option for option in entry.options if option.pk == answers[entry.question.pk]), None)
        if chosen is None:
            raise ValidationError(_("The answer to question %(number)s is not one of its options.") % {"number": number})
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
    quiz, _created = Quiz.objects.update_or_create(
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
    course, _created = Course.objects.update_or_create(
        builtin_key=builtin_course.COURSE_KEY,
        defaults={"title": builtin_course.COURSE_TITLE, "description": builtin_course.COURSE_DESCRIPTION,
                  "organisation": None, "quiz": quiz, "quiz_min_score_pct": None, "published": True,
                  "certificate_validity_months": builtin_course.CERTIFICATE_VALIDITY_MONTHS})
    keep = []
    for position, spec in enumerate(builtin_course.ASSIGNMENTS, 1):
        assignment = assignment_sync_from_document(key=spec.key, document=spec.document())
        item, _created = CourseAssignment.objects.update_or_create(
            course=course, assignment=assignment,
            defaults={"position": position, "required": spec.required, "passes_required": spec.passes_required})
        keep.append(item.pk)
    course.items.exclude(pk__in=keep).delete()
    return course
