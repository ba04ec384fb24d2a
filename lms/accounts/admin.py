"""Admin of organisations, people, memberships and groups: superusers only.

These span every organisation, so no Django model permission opens them to anyone else
(:class:`~lms.accounts.scoped_admin.SuperuserOnlyAdmin`); instructors get 403 here.
"""

from django.contrib import admin
from django.contrib.auth import get_user_model
from django.contrib.auth.admin import GroupAdmin, UserAdmin
from django.contrib.auth.models import Group

from lms.accounts.models import Membership, Organisation, Role
from lms.accounts.scoped_admin import SuperuserOnlyAdmin
from lms.accounts.services import membership_grant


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
