"""What puts statements in the outbox: an attempt verified, a certificate issued.

The records belong to layers below this one (``assignments``, ``lms.certification``), which do
not know about xAPI; so their saves are heard here, and the statements (and the delivery job)
are written in the same transaction as the save that made them.
"""

from __future__ import annotations

from django.db.models.signals import post_save
from django.dispatch import receiver

from assignments.models import Attempt, AttemptStatus
from lms.certification.models import Certificate
from lms.xapi.services import xapi_queue_attempt, xapi_queue_certificate


@receiver(post_save, sender=Attempt, dispatch_uid="xapi.attempt_saved")
def attempt_saved(sender, instance: Attempt, **kwargs) -> None:
    if instance.status == AttemptStatus.VERIFIED:
        # As stored: a saved instance may still hold what its caller gave (a date as text).
        xapi_queue_attempt(attempt=Attempt.objects.get(pk=instance.pk))


@receiver(post_save, sender=Certificate, dispatch_uid="xapi.certificate_saved")
def certificate_saved(sender, instance: Certificate, created: bool, **kwargs) -> None:
    if created:
        xapi_queue_certificate(certificate=Certificate.objects.get(pk=instance.pk))
