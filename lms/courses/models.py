"""Courses, their ordered assignments and pass rules, enrolments, and theory quizzes.

A :class:`Course` lists assignments in order (:class:`CourseAssignment`), each with whether it
must be passed and how many times; it may name a :class:`Quiz` and the score needed on it, and
how long the certificate it leads to stays valid. A course without an organisation belongs to
the shared catalogue (the built-in course); the others belong to the organisation whose
instructors wrote them. Progress is computed from attempts and quiz answers
(``lms.courses.selectors.course_progress``), never stored.
"""

from __future__ import annotations

from django.conf import settings
from django.db import models
from django.db.models import Q


class Quiz(models.Model):
    """A theory quiz: questions with one correct option each, and the mark that passes it."""

    title = models.CharField(max_length=200)
    organisation = models.ForeignKey("accounts.Organisation", on_delete=models.PROTECT, null=True,
                                     blank=True, related_name="quizzes",
                                     help_text="Blank: the shared catalogue.")
    description = models.TextField(blank=True)
    pass_mark_pct = models.PositiveSmallIntegerField("pass mark (%)", default=75)
    builtin_key = models.CharField(max_length=80, unique=True, null=True, blank=True, editable=False)

    class Meta:
        ordering = ["title"]
        verbose_name_plural = "quizzes"
        constraints = [
            models.CheckConstraint(condition=Q(pass_mark_pct__lte=100), name="quiz_pass_mark_range"),
        ]

    def __str__(self) -> str:
        return self.title


class Question(models.Model):
    quiz = models.ForeignKey(Quiz, on_delete=models.CASCADE, related_name="questions")
    position = models.PositiveSmallIntegerField(default=0)
    text = models.TextField()
    explanation = models.TextField(blank=True, help_text="Shown after the quiz is submitted.")

    class Meta:
        ordering = ["position", "pk"]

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
    """One submission of a quiz: the answers given and the score."""

    quiz = models.ForeignKey(Quiz, on_delete=models.PROTECT, related_name="attempts")
    student = models.ForeignKey(settings.AUTH_USER_MODEL, on_delete=models.PROTECT, related_name="quiz_attempts")
    answers = models.JSONField(default=dict, help_text="Question id -> the option id chosen.")
    correct = models.PositiveSmallIntegerField()
    total = models.PositiveSmallIntegerField()
    score_pct = models.FloatField()
    passed = models.BooleanField()
    submitted_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["-submitted_at", "-pk"]
        constraints = [
            models.CheckConstraint(condition=Q(score_pct__gte=0) & Q(score_pct__lte=100),
                                   name="quiz_attempt_score_range"),
            models.CheckConstraint(condition=Q(correct__lte=models.F("total")),
                                   name="quiz_attempt_correct_at_most_total"),
        ]

    def __str__(self) -> str:
        return f"{self.quiz} by {self.student}: {self.score_pct:.0f} %"


class Course(models.Model):
    """A course: ordered assignments, an optional theory quiz, and what it takes to pass.

    quiz_min_score_pct : the quiz score this course needs; blank uses the quiz's own pass mark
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
        ]

    def __str__(self) -> str:
        return self.title

    @property
    def quiz_score_needed(self) -> int | None:
        """The quiz score (%) this course needs, or None without a quiz."""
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
