"""Admin of organisations, people, memberships and groups, and of the login lockouts.

Organisations, people and groups span every organisation, so no Django model permission opens
them to anyone else (:class:`~lms.accounts.scoped_admin.SuperuserOnlyAdmin`); instructors get
403 there. The login lockouts of django-axes (the failures counted per username and address)
are open to instructors for the students they teach, who unlock a student by deleting the row;
axes' logs of every login stay with the superusers.
"""

import logging

from axes.admin import AccessAttemptAdmin, AccessFailureLogAdmin, AccessLogAdmin
from axes.models import AccessAttempt, AccessFailureLog, AccessLog
from django.contrib import admin
from django.contrib.auth import get_user_model
from django.contrib.auth.admin import GroupAdmin, UserAdmin
from django.contrib.auth.models import Group
from django.db.models import Model, QuerySet
from django.http import HttpRequest

from lms.accounts.models import Membership, Organisation, Role
from lms.accounts.scoped_admin import ScopedAdmin, SuperuserOnlyAdmin
from lms.accounts.selectors import students_taught_by
from lms.accounts.services import membership_grant

logger = logging.getLogger("axes")


class MembershipFormsetMixin:
    """Memberships saved in the admin go through the service (an instructor becomes staff)."""

    def save_formset(self, request, form, formset, change: bool) -> None:
        super().save_formset(request, form, formset, change)
        if formset.model is Membership:
            for membership in formset.new_objects + [obj for obj, _ in formset.changed_objects]:
                if membership.role == Role.INSTRUCTOR:
                    membership_grant(user=membership.user, organisation=membership.organisation, role=Role.INSTRUCTOR)


class MembershipInline(admin.TabularInline):
    model = Membership
    extra = 0
    autocomplete_fields = ["user"]


@admin.register(Organisation)
class OrganisationAdmin(SuperuserOnlyAdmin, MembershipFormsetMixin, admin.ModelAdmin):
    list_display = ["name", "slug", "created_at"]
    search_fields = ["name", "slug"]
    prepopulated_fields = {"slug": ["name"]}
    inlines = [MembershipInline]


class UserMembershipInline(admin.TabularInline):
    model = Membership
    extra = 0
    autocomplete_fields = ["organisation"]


User = get_user_model()
admin.site.unregister(User)
admin.site.unregister(Group)


@admin.register(User)
class SoeUserAdmin(SuperuserOnlyAdmin, MembershipFormsetMixin, UserAdmin):
    inlines = [UserMembershipInline]


@admin.register(Group)
class SoeGroupAdmin(SuperuserOnlyAdmin, GroupAdmin):
    pass


@admin.register(AccessAttempt)
class LockoutAdmin(ScopedAdmin, AccessAttemptAdmin):
    """The failed logins counted against a username from an address (locked out at the limit).

    An instructor sees those of the students they teach and unlocks one by deleting its row
    (the list's "Delete selected"); a superuser sees and unlocks every one. Rows are made by
    failed logins only, never in the admin. Each unlock is logged with who unlocked whom.
    """

    actions: list = []  # axes' clean-up runs for every user; a superuser has manage.py axes_reset

    def visible(self, request: HttpRequest) -> QuerySet:
        if request.user.is_superuser:
            return AccessAttempt.objects.all()
        return AccessAttempt.objects.filter(username__in=students_taught_by(request.user).values("username"))

    def editable(self, request: HttpRequest) -> QuerySet:
        return self.visible(request)

    def has_add_permission(self, request: HttpRequest) -> bool:
        return False

    def has_change_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        return False  # what a failed login recorded is evidence, not to be edited

    def has_delete_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        if not self._allowed(request):
            return False
        rows = self.editable(request)
        return rows.exists() if obj is None else rows.filter(pk=obj.pk).exists()

    def delete_model(self, request: HttpRequest, obj: AccessAttempt) -> None:
        self._unlocked(request, [obj])
        super().delete_model(request, obj)

    def delete_queryset(self, request: HttpRequest, queryset: QuerySet) -> None:
        self._unlocked(request, list(queryset))
        super().delete_queryset(request, queryset)

    def _unlocked(self, request: HttpRequest, rows: list[AccessAttempt]) -> None:
        for row in rows:
            logger.warning("login unlocked: username %r from %s, by %s", row.username, row.ip_address,
                           request.user.get_username())


class LoginRecordAdmin(SuperuserOnlyAdmin):
    """A record of logins: for superusers, to read and to clear, never to write."""

    def has_add_permission(self, request: HttpRequest) -> bool:
        return False

    def has_change_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        return False


@admin.register(AccessLog)
class LoginLogAdmin(LoginRecordAdmin, AccessLogAdmin):
    """Every login and logout of every account."""


@admin.register(AccessFailureLog)
class LoginFailureLogAdmin(LoginRecordAdmin, AccessFailureLogAdmin):
    """Every failed login of every account."""
