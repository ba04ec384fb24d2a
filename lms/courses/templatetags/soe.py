"""Template tags of the LMS pages: the user's roles for the navigation, and the dashboard."""

from __future__ import annotations

from django import template

from lms.accounts.models import Membership, Role
from lms.courses import selectors

register = template.Library()


@register.simple_tag
def roles_of(user) -> frozenset[str]:
    """The role names ``user`` holds anywhere (``{% roles_of user as roles %}``)."""
    if not user.is_authenticated:
        return frozenset()
    roles = set(Membership.objects.filter(user=user).values_list("role", flat=True))
    if user.is_superuser:
        roles |= {Role.INSTRUCTOR.value, Role.COMPANY_ADMIN.value}
    return frozenset(roles)


@register.inclusion_tag("courses/_dashboard.html")
def dashboard(user) -> dict:
    """The logged-in home page: my courses with progress, the courses I teach."""
    enrolled = [(e, selectors.course_progress(e.course, user)) for e in selectors.enrollments_of(user)]
    taught = list(selectors.courses_taught_by(user).filter(published=True)[:20])
    return {"enrolled": enrolled, "taught": taught, "roles": roles_of(user)}
