"""What starts a completion check: every result that may be the last step of a course.

A course completes with a counted assignment result (an attempt verified, or a grade changed by
an instructor) or with a passed final test of its quiz. The models that record these belong to
layers below this one (``assignments``, ``lms.courses``), which do not know about certificates;
so the check listens to their saves here and runs once the transaction that wrote them has
committed (the result is then visible to it, and a failed write starts nothing). A failing
check is logged and leaves the write that started it in place; the job
``certification.check`` runs the same check again.
"""

from __future__ import annotations

from django.contrib.auth import get_user_model
from django.db import transaction
from django.db.models.signals import post_save
from django.dispatch import receiver

from assignments.models import Attempt, AttemptStatus, GradeOverride
from lms.certification.services import certificates_check_for
from lms.courses.models import QuestionPool, QuizAttempt


def _check_after_commit(student_id: int) -> None:
    def check() -> None:
        student = get_user_model().objects.filter(pk=student_id).first()
        if student is not None:
            certificates_check_for(student=student)

    transaction.on_commit(check, robust=True)


@receiver(post_save, sender=Attempt, dispatch_uid="certification.attempt_saved")
def attempt_saved(sender, instance: Attempt, **kwargs) -> None:
    if instance.status == AttemptStatus.VERIFIED:
        _check_after_commit(instance.student_id)


@receiver(post_save, sender=GradeOverride, dispatch_uid="certification.override_saved")
def override_saved(sender, instance: GradeOverride, created: bool, **kwargs) -> None:
    if created and instance.passed:
        _check_after_commit(instance.result.attempt.student_id)


@receiver(post_save, sender=QuizAttempt, dispatch_uid="certification.quiz_attempt_saved")
def quiz_attempt_saved(sender, instance: QuizAttempt, **kwargs) -> None:
    if instance.kind == QuestionPool.FINAL and instance.passed:
        _check_after_commit(instance.student_id)
