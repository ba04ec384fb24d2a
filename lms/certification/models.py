"""Certificates: what a student earned by completing a course, and whether it still stands.

A :class:`Certificate` is issued once per holder and course while it is *current* (neither
revoked nor superseded): the database's partial unique constraint
``certificate_one_current_per_holder_and_course`` is what keeps two completions checked at the
same moment from issuing two. It keeps what it certifies as it was at issue: the course's title
and version (:func:`lms.certification.services.course_version_of`), and the passed assignments
with their key figures, so that later edits of the course or of a grade never change it.

Its status is read from the dates and the two end states: *revoked* (by an instructor, with a
reason), *superseded* (renewed: a newer certificate replaces it), else *expired* once the day
after ``valid_until`` has begun, else *valid*.
"""

from __future__ import annotations

from datetime import date

from django.conf import settings
from django.db import models
from django.db.models import Q
from django.utils import timezone
from django.utils.translation import gettext_lazy as _


class CertificateStatus(models.TextChoices):
    VALID = "valid", _("Valid")
    EXPIRED = "expired", _("Expired")
    REVOKED = "revoked", _("Revoked")
    SUPERSEDED = "superseded", _("Superseded")


# Neither revoked nor superseded: the one certificate a holder has for a course at a time.
CURRENT = Q(revoked_at__isnull=True, superseded_at__isnull=True)


class Certificate(models.Model):
    """A certificate of course completion.

    organisation   : the holder's organisation when it was issued (blank: they had none)
    course_title   : the course's title at issue
    course_version : ``v`` and 8 hex digits naming what the course required at issue
    valid_until    : the last day it is valid (inclusive)
    code           : the unguessable code printed on it, ``XXXX-XXXX-XXXX-XXXX-XXXX`` (base32)
    passed         : ``[{"assignment", "assignment_id", "version", "attempt_id", "score",
                     "passed_on", "key_figures": {statistics key: value}}, ...]`` in course order
    superseded_at  : when a renewal replaced it (``superseded_by`` names the new one)
    """

    holder = models.ForeignKey(settings.AUTH_USER_MODEL, on_delete=models.PROTECT, related_name="certificates")
    organisation = models.ForeignKey("accounts.Organisation", on_delete=models.PROTECT, null=True, blank=True,
                                     related_name="certificates")
    course = models.ForeignKey("courses.Course", on_delete=models.PROTECT, related_name="certificates")
    course_title = models.CharField(max_length=200)
    course_version = models.CharField(max_length=20)
    issued_at = models.DateTimeField(default=timezone.now)
    valid_until = models.DateField()
    code = models.CharField(max_length=24, unique=True, editable=False)
    passed = models.JSONField(default=list, blank=True)
    revoked_at = models.DateTimeField(null=True, blank=True)
    revoked_by = models.ForeignKey(settings.AUTH_USER_MODEL, on_delete=models.PROTECT, null=True, blank=True,
                                   related_name="+")
    revoke_reason = models.CharField(max_length=300, blank=True)
    superseded_at = models.DateTimeField(null=True, blank=True)
    superseded_by = models.OneToOneField("self", on_delete=models.PROTECT, null=True, blank=True,
                                         related_name="supersedes")
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["-issued_at", "-pk"]
        indexes = [models.Index(fields=["valid_until"], name="certificate_valid_until")]
        constraints = [
            models.UniqueConstraint(fields=["holder", "course"], condition=CURRENT,
                                    name="certificate_one_current_per_holder_and_course"),
            models.CheckConstraint(
                condition=(Q(revoked_at__isnull=True, revoke_reason="", revoked_by__isnull=True)
                           | (Q(revoked_at__isnull=False) & ~Q(revoke_reason=""))),
                name="certificate_revoked_with_reason"),
            models.CheckConstraint(condition=Q(revoked_at__isnull=True) | Q(superseded_at__isnull=True),
                                   name="certificate_revoked_or_superseded_not_both"),
            models.CheckConstraint(condition=Q(superseded_by__isnull=True) | Q(superseded_at__isnull=False),
                                   name="certificate_superseded_by_when_superseded"),
        ]

    def __str__(self) -> str:
        return f"{self.course_title} — {self.holder} ({self.code})"

    @property
    def is_current(self) -> bool:
        return self.revoked_at is None and self.superseded_at is None

    def status_on(self, today: date) -> CertificateStatus:
        """The status on ``today``: revoked and superseded first, then the dates."""
        if self.revoked_at is not None:
            return CertificateStatus.REVOKED
        if self.superseded_at is not None:
            return CertificateStatus.SUPERSEDED
        if self.valid_until < today:
            return CertificateStatus.EXPIRED
        return CertificateStatus.VALID

    @property
    def status(self) -> CertificateStatus:
        """The status today (the server's local date)."""
        return self.status_on(timezone.localdate())

    @property
    def holder_name(self) -> str:
        """The holder's full name, or their username when they have none."""
        return self.holder.get_full_name() or self.holder.get_username()
