"""Organisations (companies and training centres), and who belongs to which in what role.

A user's role is held per organisation by a :class:`Membership`: the same person can teach at
one company and administer another. Staff (``is_staff``) and superusers are Django's own flags;
an instructor is made staff so that they can author courses in the admin, while what they see
there is still scoped to the organisations they teach (``lms.accounts.selectors``).
"""

from __future__ import annotations

from django.conf import settings
from django.db import models
from django.utils.translation import gettext_lazy as _


class Organisation(models.Model):
    """A company whose people are trained, or the training centre itself."""

    name = models.CharField(max_length=200, unique=True)
    slug = models.SlugField(max_length=80, unique=True)
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["name"]

    def __str__(self) -> str:
        return self.name


class Role(models.TextChoices):
    STUDENT = "student", _("Student")
    INSTRUCTOR = "instructor", _("Instructor")
    COMPANY_ADMIN = "company_admin", _("Company admin")


class Membership(models.Model):
    """``user`` belongs to ``organisation`` as ``role`` (one role per user and organisation)."""

    user = models.ForeignKey(settings.AUTH_USER_MODEL, on_delete=models.CASCADE, related_name="memberships")
    organisation = models.ForeignKey(Organisation, on_delete=models.CASCADE, related_name="memberships")
    role = models.CharField(max_length=20, choices=Role.choices)
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["organisation__name", "user__username"]
        constraints = [
            models.UniqueConstraint(fields=["user", "organisation"], name="membership_one_role_per_organisation"),
            models.CheckConstraint(condition=models.Q(role__in=Role.values), name="membership_role_known"),
        ]

    def __str__(self) -> str:
        return f"{self.user} — {self.get_role_display()} at {self.organisation}"


class Profile(models.Model):
    """What a user chooses for themselves: the language SOE speaks to them in.

    A blank ``language`` follows the browser (its Accept-Language); otherwise it is one of
    ``settings.LANGUAGES`` and holds for every page, PDF and message made for this user, also
    those made without a request (a certificate issued by a job).
    """

    user = models.OneToOneField(settings.AUTH_USER_MODEL, on_delete=models.CASCADE, related_name="profile")
    language = models.CharField(_("language"), max_length=8, blank=True, choices=settings.LANGUAGES,
                                help_text=_("Blank: the language your browser asks for."))

    class Meta:
        constraints = [
            models.CheckConstraint(
                condition=models.Q(language="") | models.Q(language__in=[code for code, _name in settings.LANGUAGES]),
                name="profile_language_known",
            ),
        ]

    def __str__(self) -> str:
        return f"{self.user}: {self.language or 'browser'}"
