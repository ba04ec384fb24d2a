"""Writes of organisations, people and memberships.

Keyword-only, typed, atomic. An instructor membership makes the user staff, because instructors
author courses in the admin; the admin itself still shows them only what
``lms.accounts.selectors`` allows.
"""

from __future__ import annotations

from django.conf import settings
from django.contrib.auth import get_user_model
from django.contrib.auth.models import AbstractBaseUser
from django.core.exceptions import ValidationError
from django.db import transaction
from django.utils.text import slugify
from django.utils.translation import gettext as _

from lms.accounts.models import Membership, Organisation, Profile, Role


@transaction.atomic
def organisation_create(*, name: str, slug: str = "") -> Organisation:
    """A new organisation; ``slug`` defaults to the slugified name."""
    name = name.strip()
    if not name:
        raise ValidationError({"name": "An organisation needs a name."})
    organisation = Organisation(name=name, slug=slug or slugify(name)[:80])
    organisation.full_clean()
    organisation.save()
    return organisation


@transaction.atomic
def membership_grant(*, user: AbstractBaseUser, organisation: Organisation, role: Role) -> Membership:
    """Give ``user`` ``role`` in ``organisation`` (replacing any other role they held there)."""
    membership, _created = Membership.objects.update_or_create(
        user=user, organisation=organisation, defaults={"role": Role(role)}
    )
    if role == Role.INSTRUCTOR and not user.is_staff:
        user.is_staff = True
        user.save(update_fields=["is_staff"])
    return membership


@transaction.atomic
def user_create(
    *,
    username: str,
    organisation: Organisation,
    role: Role,
    password: str | None = None,
    email: str = "",
    first_name: str = "",
    last_name: str = "",
) -> AbstractBaseUser:
    """A new user with one membership; no ``password`` leaves the account unable to log in."""
    User = get_user_model()
    user = User(username=username, email=email, first_name=first_name, last_name=last_name)
    if password:
        user.set_password(password)
    else:
        user.set_unusable_password()
    user.full_clean()
    user.save()
    membership_grant(user=user, organisation=organisation, role=role)
    return user


@transaction.atomic
def profile_set_language(*, user: AbstractBaseUser, language: str) -> Profile:
    """Choose the language SOE speaks to ``user`` in: a code of ``settings.LANGUAGES``, or ""
    to follow the browser. An unknown code is refused and nothing changes."""
    if language and language not in dict(settings.LANGUAGES):
        raise ValidationError({"language": _("SOE does not speak this language.")})
    profile, _created = Profile.objects.get_or_create(user=user)
    profile.language = language
    profile.full_clean()
    profile.save(update_fields=["language"])
    return profile
