"""Courses, their ordered assignments and pass rules, enrolments, and theory quizzes.

A :class:`Course` lists assignments in order (:class:`CourseAssignment`), each with whether it
must be passed and how many times; it may name a :class:`Quiz` and the score needed on it, and
how long the certificate it leads to stays valid, and how often and how soon the quiz's final
test may be taken again. A course without an organisation belongs to the shared catalogue (the
built-in course); the others belong to the organisation whose instructors wrote them. Progress
is computed from attempts and final-test tries (``lms.courses.selectors.course_progress``),
never stored.

A quiz is a bank of questions, each in one pool: *practice* or *final*. Every try
(:class:`QuizAttempt`) gets its own paper, drawn from one pool and shuffled, and stored with
the try, so that a reload shows the same paper and grading uses exactly the questions shown.
"""

from __future__ import annotations

from django.conf import settings
from django.db import models
from django.db.models import Q
from django.utils import timezone
from django.utils.translation import gettext_lazy as _


class QuestionPool(models.TextChoices):
    """The two pools of a quiz's questions: a practice test never draws a final-test question."""

    PRACTICE = "practice", _("practice")
    FINAL = "final", _("final test")


class Quiz(models.Model):
    """A theory quiz: a bank of questions with one correct option each, and the mark that passes it.

    final_question_count, practice_question_count : how many questions one paper draws from
        each pool (spread over the topics); None draws the whole pool
    """

    title = models.CharField(max_length=200)
    organisation = models.ForeignKey("accounts.Organisation", on_delete=models.PROTECT, null=True,
                                     blank=True, related_name="quizzes",
                                     help_text="Blank: the shared catalogue.")
    description = models.TextField(blank=True)
    pass_mark_pct = models.PositiveSmallIntegerField("pass mark (%)", default=75)
    final_question_count = models.PositiveSmallIntegerField(
        "questions per final test", null=True, blank=True,
        help_text="Drawn afresh for every try from the final-test questions, spread over their topics. "
                  "Blank: all of them.")
    practice_question_count = models.PositiveSmallIntegerField(
        "questions per practice test", null=True, blank=True,
        help_text="Drawn from the practice questions. Blank: all of them.")
    builtin_key = models.CharField(max_length=80, unique=True, null=True, blank=True, editable=False)

    class Meta:
        ordering = ["title"]
        verbose_name_plural = "quizzes"
        constraints = [
            models.CheckConstraint(condition=Q(pass_mark_pct__lte=100), name="quiz_pass_mark_range"),
            models.CheckConstraint(condition=Q(final_question_count__isnull=True) | Q(final_question_count__gte=1),
                                   name="quiz_final_count_positive"),
            models.CheckConstraint(condition=Q(practice_question_count__isnull=True)
                                   | Q(practice_question_count__gte=1),
                                   name="quiz_practice_count_positive"),
        ]

    def __str__(self) -> str:
        return self.title

    def paper_size(self, kind: QuestionPool) -> int | None:
        """How many questions a paper of ``kind`` draws (None: the whole pool)."""
        return self.final_question_count if kind == QuestionPool.FINAL else self.practice_question_count


class Question(models.Model):
    """One question of a quiz's bank: its topic (what a student who gets it wrong is told to
    revise) and its pool (practice or final test)."""

    quiz = models.ForeignKey(Quiz, on_delete=models.CASCADE, related_name="questions")
    position = models.PositiveSmallIntegerField(default=0)
    text = models.TextField()
    topic = models.CharField(max_length=80, default="General",
                             help_text="What to revise when this is answered wrongly; the student is "
                                       "told the topic, never the answer.")
    pool = models.CharField(max_length=10, choices=QuestionPool.choices, default=QuestionPool.FINAL,
                            help_text="Practice questions are never on the final test, and the other way round.")
    explanation = models.TextField(blank=True, help_text="For instructors: why the right answer is right. "
                                                         "Never shown to students.")

    class Meta:
        ordering = ["position", "pk"]
        constraints = [
            models.CheckConstraint(condition=Q(pool__in=QuestionPool.values), name="question_pool_known"),
        ]

    def __str__(self) -> str:
        return self.text if len(self.text) <= 80 else self.text[:79] + "…"


class Option(models.Model):
    question = models.ForeignKey(Question, on_delete=models.CASCADE, related_name="options")
    position = models.PositiveSmallIntegerField(default=0)
    text = models.CharField(max_length=300)
    correct = models.BooleanField(default=False)

    class Meta:
        ordering = ["position", "pk"]
        constraints = [
            # At most one correct option per question (at least one is checked by the admin form).
            models.UniqueConstraint(fields=["question"], condition=Q(correct=True),
                                    name="option_one_correct_per_question"),
        ]

    def __str__(self) -> str:
        return self.text


class QuizAttempt(models.Model):
    """One try of a course's quiz: the paper drawn for it and, once submitted, the answers and score.

    kind : the pool the paper was drawn from (practice, or the final test that counts)
    paper : ``[{"question": id, "options": [option id, ...]}, ...]`` in the order shown
    answers : ``{"<question id>": option id}``
    topics_missed : ``[{"topic": str, "wrong": int, "asked": int}, ...]``, the topics of the
        wrong answers, kept with the try so that it reads the same after the bank is edited
    passed : whether the score reached what the course needed when it was submitted

    A try is open (``submitted_at`` empty, no score) until it is submitted; a student has at most
    one open paper per course and kind.
    """

    quiz = models.ForeignKey(Quiz, on_delete=models.PROTECT, related_name="attempts")
    course = models.ForeignKey("Course", on_delete=models.PROTECT, null=True, blank=True,
                               related_name="quiz_attempts")
    student = models.ForeignKey(settings.AUTH_USER_MODEL, on_delete=models.PROTECT, related_name="quiz_attempts")
    kind = models.CharField(max_length=10, choices=QuestionPool.choices, default=QuestionPool.FINAL)
    paper = models.JSONField(default=list, help_text="The questions drawn, with their options, in the order shown.")
    answers = models.JSONField(default=dict, help_text="Question id -> the option id chosen.")
    correct = models.PositiveSmallIntegerField(null=True, blank=True)
    total = models.PositiveSmallIntegerField()
    score_pct = models.FloatField(null=True, blank=True)
    passed = models.BooleanField(null=True, blank=True)
    topics_missed = models.JSONField(default=list, blank=True)
    started_at = models.DateTimeField(default=timezone.now)
    submitted_at = models.DateTimeField(null=True, blank=True)

    class Meta:
        ordering = ["-started_at", "-pk"]
        constraints = [
            models.CheckConstraint(condition=Q(score_pct__gte=0) & Q(score_pct__lte=100),
                                   name="quiz_attempt_score_range"),
            models.CheckConstraint(condition=Q(correct__lte=models.F("total")),
                                   name="quiz_attempt_correct_at_most_total"),
            models.CheckConstraint(condition=Q(kind__in=QuestionPool.values), name="quiz_attempt_kind_known"),
            # Open: nothing graded yet; submitted: every grade field set.
            models.CheckConstraint(
                condition=(Q(submitted_at__isnull=True, correct__isnull=True, score_pct__isnull=True,
                             passed__isnull=True)
                           | Q(submitted_at__isnull=False, correct__isnull=False, score_pct__isnull=False,
                               passed__isnull=False)),
                name="quiz_attempt_graded_when_submitted"),
            models.UniqueConstraint(fields=["student", "course", "kind"], condition=Q(submitted_at__isnull=True),
                                    name="quiz_attempt_one_open_paper"),
        ]

    def __str__(self) -> str:
        if self.score_pct is None:
            return f"{self.quiz} by {self.student}: open"
        return f"{self.quiz} by {self.student}: {self.score_pct:.0f} %"


class Course(models.Model):
    """A course: ordered assignments, an optional theory quiz, and what it takes to pass.

    quiz_min_score_pct : the final-test score this course needs; blank uses the quiz's own pass mark
    quiz_max_tries : how many times a student may sit the quiz's final test
    quiz_cooldown_hours : how long after a failed final-test try the next may start
    certificate_validity_months : how long the certificate earned stays valid
    """

    title = models.CharField(max_length=200)
    organisation = models.ForeignKey("accounts.Organisation", on_delete=models.PROTECT, null=True,
                                     blank=True, related_name="courses",
                                     help_text="Blank: the shared catalogue, for every organisation.")
    description = models.TextField(blank=True)
    quiz = models.ForeignKey(Quiz, on_delete=models.PROTECT, null=True, blank=True, related_name="courses")
    quiz_min_score_pct = models.PositiveSmallIntegerField(
        "minimum quiz score (%)", null=True, blank=True, help_text="Blank: the quiz's own pass mark.")
    # Three sittings, a day apart: room to revise between tries, and a student who fails three
    # times talks to the instructor (who may raise the limit here) rather than guessing on.
    quiz_max_tries = models.PositiveSmallIntegerField(
        "final test tries", default=3, help_text="How many times a student may sit the quiz's final test.")
    quiz_cooldown_hours = models.PositiveSmallIntegerField(
        "hours between final test tries", default=24,
        help_text="After a failed try, the next may start this many hours later (0: at once).")
    certificate_validity_months = models.PositiveSmallIntegerField(default=36)
    published = models.BooleanField(default=False)
    builtin_key = models.CharField(max_length=80, unique=True, null=True, blank=True, editable=False)
    created_at = models.DateTimeField(auto_now_add=True)
    updated_at = models.DateTimeField(auto_now=True)

    class Meta:
        ordering = ["title", "pk"]
        constraints = [
            models.CheckConstraint(condition=Q(quiz_min_score_pct__isnull=True) | Q(quiz_min_score_pct__lte=100),
                                   name="course_quiz_score_range"),
            models.CheckConstraint(condition=Q(certificate_validity_months__gte=1),
                                   name="course_validity_positive"),
            models.CheckConstraint(condition=Q(quiz_max_tries__gte=1), name="course_quiz_tries_positive"),
        ]

    def __str__(self) -> str:
        return self.title

    @property
    def quiz_score_needed(self) -> int | None:
        """The final-test score (%) this course needs, or None without a quiz."""
        if self.quiz is None:
            return None
        return self.quiz_min_score_pct if self.quiz_min_score_pct is not None else self.quiz.pass_mark_pct


class CourseAssignment(models.Model):
    """An assignment's place in a course and the passes it needs."""

    course = models.ForeignKey(Course, on_delete=models.CASCADE, related_name="items")
    assignment = models.ForeignKey("assignments.Assignment", on_delete=models.PROTECT, related_name="course_items")
    position = models.PositiveSmallIntegerField(default=0)
    required = models.BooleanField(default=True, help_text="Must be passed to complete the course.")
    passes_required = models.PositiveSmallIntegerField(default=1, help_text="Verified passes needed.")

    class Meta:
        ordering = ["course", "position", "pk"]
        constraints = [
            models.UniqueConstraint(fields=["course", "assignment"], name="course_assignment_once"),
            models.CheckConstraint(condition=Q(passes_required__gte=1), name="course_assignment_passes_positive"),
        ]

    def __str__(self) -> str:
        return f"{self.course}: {self.position}. {self.assignment}"


class Enrollment(models.Model):
    """A student taking a course."""

    course = models.ForeignKey(Course, on_delete=models.CASCADE, related_name="enrollments")
    student = models.ForeignKey(settings.AUTH_USER_MODEL, on_delete=models.CASCADE, related_name="enrollments")
    enrolled_by = models.ForeignKey(settings.AUTH_USER_MODEL, on_delete=models.SET_NULL, null=True,
                                    blank=True, related_name="+")
    enrolled_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["course", "student__username"]
        constraints = [
            models.UniqueConstraint(fields=["course", "student"], name="enrollment_once"),
        ]

    def __str__(self) -> str:
        return f"{self.student} in {self.course}"
