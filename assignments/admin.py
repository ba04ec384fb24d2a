"""The admin where instructors author assignments, and read attempts and the grade audit trail.

Requirements and ending conditions are edited inline, with the metrics of
:mod:`simulator.metrics` offered with their units and every threshold checked by
:mod:`simulator.rules` (an impossible value is refused with the reason). Actions publish,
unpublish and duplicate. What an instructor sees is scoped to the organisations they teach plus
the shared catalogue, which they can read and duplicate but not change.
"""

from __future__ import annotations

from django.contrib import admin, messages
from django.core.exceptions import ValidationError
from django.db.models import Count, Prefetch, Q, QuerySet
from django.http import HttpRequest
from django.urls import reverse
from django.utils.html import format_html, format_html_join

from assignments import services
from assignments.forms import AssignmentAdminForm, RuleRowFormSet
from assignments.models import (
    Assignment,
    AssignmentVersion,
    Attempt,
    EndingCondition,
    GradeOverride,
    Requirement,
)
from assignments.scenario_columns import GOOD_POSE_COLUMN_NAMES, SETTINGS_COLUMN_NAMES
from assignments.selectors import assignments_of, attempts_of_students
from assignments.wording import ending_sentence, requirement_sentence
from lms.accounts.scoped_admin import ScopedAdmin, ScopedInlineMixin
from lms.accounts.selectors import students_visible_to


class RequirementInline(ScopedInlineMixin, admin.TabularInline):
    model = Requirement
    formset = RuleRowFormSet
    extra = 1
    fields = ["position", "metric", "op", "value", "region", "weight"]


class EndingConditionInline(ScopedInlineMixin, admin.TabularInline):
    model = EndingCondition
    formset = RuleRowFormSet
    extra = 1
    fields = ["position", "metric", "op", "value", "region"]


def _settings_with_preview() -> list[str]:
    """The scenario's settings columns, with the environment's preview right under it."""
    fields = list(SETTINGS_COLUMN_NAMES)
    fields.insert(fields.index("environment") + 1, "environment_preview")
    return fields


@admin.register(Assignment)
class AssignmentAdmin(ScopedAdmin):
    organisation_field = "organisation"
    form = AssignmentAdminForm
    list_display = ["title", "organisation", "environment", "published", "version_count", "updated_at"]
    list_filter = ["published", "organisation"]
    search_fields = ["title", "goal"]
    actions = ["publish", "unpublish", "duplicate"]
    inlines = [RequirementInline, EndingConditionInline]
    readonly_fields = ["environment_preview", "rules_in_words", "versions_summary"]
    fieldsets = [
        (None, {"fields": ["title", "organisation", "goal", "published"]}),
        ("Scenario", {"fields": _settings_with_preview()}),
        ("Good technique", {"fields": list(GOOD_POSE_COLUMN_NAMES)}),
        ("As the student reads it", {"fields": ["rules_in_words", "versions_summary"]}),
    ]

    def visible(self, request: HttpRequest) -> QuerySet:
        if request.user.is_superuser:
            return Assignment.objects.all()
        return assignments_of(self.taught_organisations(request), catalogue=True)

    def editable(self, request: HttpRequest) -> QuerySet:
        if request.user.is_superuser:
            return Assignment.objects.all()
        return assignments_of(self.taught_organisations(request), catalogue=False)

    def get_queryset(self, request: HttpRequest) -> QuerySet:
        # A catalogue assignment's versions are run by every organisation: count only the
        # attempts of the students this user may see.
        yours = Q(attempts__student__in=students_visible_to(request.user))
        versions = AssignmentVersion.objects.annotate(n=Count("attempts", filter=yours)).order_by("-number")
        return (super().get_queryset(request).annotate(_versions=Count("versions"))
                .order_by(*Assignment._meta.ordering)  # a grouped query keeps no default order
                .prefetch_related(Prefetch("versions", queryset=versions, to_attr="versions_seen")))

    def save_model(self, request: HttpRequest, obj: Assignment, form, change: bool) -> None:
        if not change:
            obj.created_by = request.user
        super().save_model(request, obj, form, change)

    def save_related(self, request: HttpRequest, form, formsets, change: bool) -> None:
        super().save_related(request, form, formsets, change)
        assignment = form.instance
        if assignment.published:
            try:
                services.assignment_publish(assignment=assignment)
            except ValidationError as error:
                services.assignment_unpublish(assignment=assignment)
                self.message_user(request, f"Saved but not published: {' '.join(error.messages)}",
                                  messages.ERROR)

    @admin.display(description="versions", ordering="_versions")
    def version_count(self, obj: Assignment) -> int:
        return obj._versions

    @admin.display(description="preview")
    def environment_preview(self, obj: Assignment) -> str:
        if not obj.environment:
            return "—"
        url = reverse("assignments:environment_preview", args=[obj.environment])
        return format_html('<img src="{}" alt="Preview of environment {}: the view down the tunnel and its regions" width="600" loading="lazy">',
                           url, obj.environment)

    @admin.display(description="rules")
    def rules_in_words(self, obj: Assignment) -> str:
        if obj.pk is None:
            return "—"
        lines = [requirement_sentence(r.metric, r.op, r.value, r.region or None) for r in obj.requirements.all()]
        lines += [ending_sentence(c.metric, c.op, c.value, c.region or None) for c in obj.ending_conditions.all()]
        if obj.time_limit_s:
            lines.append(f"Ends after {obj.time_limit_s:g} s")
        if not lines:
            return "—"
        return format_html("<ul>{}</ul>", format_html_join("", "<li>{}</li>", ((line,) for line in lines)))

    @admin.display(description="frozen versions (attempts of your students)")
    def versions_summary(self, obj: Assignment) -> str:
        if obj.pk is None:
            return "—"
        versions = obj.versions_seen[:5]
        if not versions:
            return "none yet (a version is frozen when it is published or launched)"
        return ", ".join(f"v{v.number} ({v.n} attempts)" for v in versions)

    @admin.action(description="Publish the selected assignments", permissions=["change"])
    def publish(self, request: HttpRequest, queryset: QuerySet) -> None:
        done = 0
        for assignment in queryset:
            try:
                services.assignment_publish(assignment=assignment)
                done += 1
            except ValidationError as error:
                self.message_user(request, f"{assignment}: {' '.join(error.messages)}", messages.ERROR)
        self.message_user(request, f"Published {done} assignment(s).")

    @admin.action(description="Unpublish the selected assignments", permissions=["change"])
    def unpublish(self, request: HttpRequest, queryset: QuerySet) -> None:
        for assignment in queryset:
            services.assignment_unpublish(assignment=assignment)
        self.message_user(request, f"Unpublished {queryset.count()} assignment(s).")

    @admin.action(description="Duplicate the selected assignments", permissions=["add"])
    def duplicate(self, request: HttpRequest, queryset: QuerySet) -> None:
        editable = set(self.editable(request).values_list("pk", flat=True))
        home = self.taught_organisations(request).first() if not request.user.is_superuser else None
        for assignment in queryset:
            owner = assignment.organisation if assignment.pk in editable else home
            if owner is None and not request.user.is_superuser:
                self.message_user(request, "You teach no organisation to own the copies.", messages.ERROR)
                return
            copy = services.assignment_duplicate(assignment=assignment, organisation=owner, by=request.user)
            self.message_user(request, format_html('Created <a href="{}">{}</a> (unpublished).',
                                                   reverse("admin:assignments_assignment_change", args=[copy.pk]),
                                                   copy.title))


@admin.register(Attempt)
class AttemptAdmin(ScopedAdmin):
    """Attempts are written by the stations and the grader: read-only here, reviewed on the
    instructor's attempt page."""

    list_display = ["pk", "student", "assignment", "status", "launched_at", "grade", "verification", "review"]
    list_filter = ["status"]
    search_fields = ["student__username", "version__assignment__title"]

    def visible(self, request: HttpRequest) -> QuerySet:
        return attempts_of_students(students_visible_to(request.user))

    def editable(self, request: HttpRequest) -> QuerySet:
        return Attempt.objects.none()

    def has_add_permission(self, request: HttpRequest) -> bool:
        return False

    @admin.display(description="assignment")
    def assignment(self, obj: Attempt) -> str:
        return f"{obj.version.assignment} v{obj.version.number}"

    @admin.display(description="grade")
    def grade(self, obj: Attempt) -> str:
        result = getattr(obj, "result", None)
        if result is None:
            return "—"
        return f"{result.final_score:.0f} {'passed' if result.final_passed else 'not passed'}"

    @admin.display(description="verification")
    def verification(self, obj: Attempt) -> str:
        found = getattr(getattr(obj, "result", None), "verification", None)
        return "—" if found is None else found.summary

    @admin.display(description="review")
    def review(self, obj: Attempt) -> str:
        return format_html('<a href="{}">Review</a>', reverse("assignments:attempt_detail", args=[obj.pk]))


@admin.register(GradeOverride)
class GradeOverrideAdmin(ScopedAdmin):
    """The audit trail of grade changes: read-only, never deleted."""

    list_display = ["at", "by", "attempt", "previous", "new", "reason"]
    search_fields = ["reason", "by__username", "result__attempt__student__username"]

    def visible(self, request: HttpRequest) -> QuerySet:
        return (GradeOverride.objects.filter(result__attempt__student__in=students_visible_to(request.user))
                .select_related("by", "result__attempt__version__assignment", "result__attempt__student"))

    def editable(self, request: HttpRequest) -> QuerySet:
        return GradeOverride.objects.none()

    def has_add_permission(self, request: HttpRequest) -> bool:
        return False

    @admin.display(description="attempt")
    def attempt(self, obj: GradeOverride) -> str:
        return str(obj.result.attempt)

    @admin.display(description="was")
    def previous(self, obj: GradeOverride) -> str:
        return f"{obj.previous_score:.0f} {'passed' if obj.previous_passed else 'not passed'}"

    @admin.display(description="now")
    def new(self, obj: GradeOverride) -> str:
        return f"{obj.score:.0f} {'passed' if obj.passed else 'not passed'}"
