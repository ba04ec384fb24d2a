"""Reads of organisations and people, scoped to who is asking.

Every page and admin view asks these functions what a user may see; none filters on its own.
The rules: a superuser sees everything; an instructor sees the organisations they teach and
their people; a company admin sees their own organisation's people; a student sees only
themselves. Nobody ever sees another organisation's people.
"""

from __future__ import annotations

from django.conf import settings
from django.contrib.auth import get_user_model
from django.contrib.auth.models import AbstractBaseUser, AnonymousUser
from django.db.models import QuerySet

from lms.accounts.models import Membership, Organisation, Profile, Role

AnyUser = AbstractBaseUser | AnonymousUser


def organisations_with_role(user: AnyUser, *roles: Role) -> QuerySet[Organisation]:
    """Organisations where ``user`` holds one of ``roles`` (every organisation for a superuser)."""
    if not user.is_authenticated:
        return Organisation.objects.none()
    if user.is_superuser:
        return Organisation.objects.all()
    return Organisation.objects.filter(memberships__user=user, memberships__role__in=roles).distinct()


def organisations_taught_by(user: AnyUser) -> QuerySet[Organisation]:
    """The organisations ``user`` teaches as an instructor."""
    return organisations_with_role(user, Role.INSTRUCTOR)


def organisations_administered_by(user: AnyUser) -> QuerySet[Organisation]:
    """The organisations ``user`` administers as a company admin."""
    return organisations_with_role(user, Role.COMPANY_ADMIN)


def organisations_of(user: AnyUser) -> QuerySet[Organisation]:
    """Every organisation ``user`` belongs to, in any role."""
    return organisations_with_role(user, *Role)


def user_has_role(user: AnyUser, role: Role) -> bool:
    """Whether ``user`` holds ``role`` in at least one organisation."""
    if not user.is_authenticated:
        return False
    return Membership.objects.filter(user=user, role=role).exists()


def user_is_instructor(user: AnyUser) -> bool:
    """An instructor somewhere, or a superuser (who may do everything an instructor does)."""
    return user.is_authenticated and (user.is_superuser or user_has_role(user, Role.INSTRUCTOR))


def user_is_company_admin(user: AnyUser) -> bool:
    return user.is_authenticated and (user.is_superuser or user_has_role(user, Role.COMPANY_ADMIN))


def people_visible_to(viewer: AnyUser) -> QuerySet:
    """The users ``viewer`` may see: everyone (superuser), the members of the organisations they
    teach or administer, and always themselves."""
    User = get_user_model()
    if not viewer.is_authenticated:
        return User.objects.none()
    if viewer.is_superuser:
        return User.objects.all()
    organisations = organisations_with_role(viewer, Role.INSTRUCTOR, Role.COMPANY_ADMIN)
    in_scope = User.objects.filter(memberships__organisation__in=organisations)
    return User.objects.filter(pk__in=in_scope.values("pk")) | User.objects.filter(pk=viewer.pk)


def students_visible_to(viewer: AnyUser) -> QuerySet:
    """Students of the organisations ``viewer`` teaches or administers (all for a superuser);
    a student sees only themselves."""
    User = get_user_model()
    if not viewer.is_authenticated:
        return User.objects.none()
    if viewer.is_superuser:
        return User.objects.filter(memberships__role=Role.STUDENT).distinct()
    organisations = organisations_with_role(viewer, Role.INSTRUCTOR, Role.COMPANY_ADMIN)
    scoped = User.objects.filter(memberships__role=Role.STUDENT, memberships__organisation__in=organisations)
    if user_has_role(viewer, Role.STUDENT):
        scoped = scoped | User.objects.filter(pk=viewer.pk)
    return scoped.distinct()


def students_taught_by(viewer: AnyUser) -> QuerySet:
    """Students of the organisations ``viewer`` teaches (all students for a superuser): the
    people whose grades ``viewer`` may change."""
    User = get_user_model()
    if not viewer.is_authenticated:
        return User.objects.none()
    if viewer.is_superuser:
        return User.objects.filter(memberships__role=Role.STUDENT).distinct()
    return User.objects.filter(memberships__role=Role.STUDENT,
                               memberships__organisation__in=organisations_taught_by(viewer)).distinct()


def student_organisations(student) -> QuerySet[Organisation]:
    """The organisations where ``student`` is enrolled as a student."""
    return Organisation.objects.filter(memberships__user=student, memberships__role=Role.STUDENT)


def members_of(organisation: Organisation) -> QuerySet[Membership]:
    """The memberships of one organisation, with their users (callers check they may look)."""
    return Membership.objects.filter(organisation=organisation).select_related("user")


def profile_language(user: AnyUser) -> str:
    """The language ``user`` chose in their profile; "" where they chose none (or nobody is
    logged in): the browser's language holds then."""
    if not user.is_authenticated:
        return ""
    return Profile.objects.filter(user=user).values_list("language", flat=True).first() or ""


def language_of(user: AnyUser) -> str:
    """The language of what is made for ``user`` without a request (a PDF a job draws up): their
    profile's, else ``settings.LANGUAGE_CODE``."""
    return profile_language(user) or settings.LANGUAGE_CODE
