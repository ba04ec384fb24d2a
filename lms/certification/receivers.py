"""What starts a completion check: every result that may be the last step of a course.

A course completes with a counted assignment result (an attempt verified, or a grade changed by
an instructor) or with a passed final test of its quiz. The models that record these belong to
layers below this one (``assignments``, ``lms.courses``), which do not know about certificates;
so the check listens to their saves here and queues the job ``certification.check`` for the
student in the same transaction: the job is stored with the write that started it or not at
all, and a worker issues what is earned once it commits (a retried or repeated check issues
nothing twice).
"""

from __future__ import annotations

from django.db.models.signals import post_save
from django.dispatch import receiver

from assignments.models import Attempt, AttemptStatus, GradeOverride
from lms.courses.models import QuestionPool, QuizAttempt
from lms.jobs.services import job_enqueue


def _check(student_id: int) -> None:
    job_enqueue(kind="certification.check", subject=f"student:{student_id}", again=True)


@receiver(post_save, sender=Attempt, dispatch_uid="certification.attempt_saved")
def attempt_saved(sender, instance: Attempt, **kwargs) -> None:
    if instance.status == AttemptStatus.VERIFIED:
        _check(instance.student_id)


@receiver(post_save, sender=GradeOverride, dispatch_uid="certification.override_saved")
def override_saved(sender, instance: GradeOverride, created: bool, **kwargs) -> None:
    if created and instance.passed:
        _check(instance.result.attempt.student_id)


@receiver(post_save, sender=QuizAttempt, dispatch_uid="certification.quiz_attempt_saved")
def quiz_attempt_saved(sender, instance: QuizAttempt, **kwargs) -> None:
    if instance.kind == QuestionPool.FINAL and instance.passed:
        _check(instance.student_id)
