"""The tries of a quiz, read-only, inline on the quiz's admin page.

Every try is kept for the instructor: who, which course, practice or final, when it started and
was submitted, the score and the topics missed. A catalogue quiz is shared by every
organisation, so the rows are those of the students the user may see
(``lms.accounts.selectors.students_visible_to``), never another company's.
"""

from __future__ import annotations

from django.contrib import admin
from django.db.models import QuerySet
from django.http import HttpRequest

from lms.accounts.selectors import students_visible_to
from lms.courses.models import QuizAttempt


class QuizAttemptInline(admin.TabularInline):
    model = QuizAttempt
    verbose_name = "try"
    verbose_name_plural = "tries (newest first)"
    extra = 0
    can_delete = False
    fields = ["student", "course", "kind", "started_at", "submitted_at", "score", "passed", "missed"]
    readonly_fields = fields

    def get_queryset(self, request: HttpRequest) -> QuerySet:
        # Not the inline's default, which asks has_view_permission without the quiz; the inline
        # itself is shown only with a quiz the user may see.
        return (QuizAttempt.objects.filter(student__in=students_visible_to(request.user))
                .select_related("student", "course").order_by("-started_at", "-pk"))

    @admin.display(description="score")
    def score(self, obj: QuizAttempt) -> str:
        return "—" if obj.score_pct is None else f"{obj.score_pct:.0f} % ({obj.correct}/{obj.total})"

    @admin.display(description="topics missed")
    def missed(self, obj: QuizAttempt) -> str:
        return "; ".join(f"{m['topic']} ({m['wrong']}/{m['asked']})" for m in obj.topics_missed) or "—"

    def has_view_permission(self, request: HttpRequest, obj=None) -> bool:
        # Not on the add page (a new quiz has no tries), else with the quiz.
        return obj is not None and self.admin_site._registry[self.parent_model].has_view_permission(request, obj)

    def has_add_permission(self, request: HttpRequest, obj=None) -> bool:
        return False

    def has_change_permission(self, request: HttpRequest, obj=None) -> bool:
        return False

    def has_delete_permission(self, request: HttpRequest, obj=None) -> bool:
        return False
