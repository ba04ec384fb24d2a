"""Admin classes whose rows are scoped by organisation, for instructors.

Instructors are staff without Django model permissions: what they may see and change in the
admin is decided by the role selectors, per object. A subclass says which rows the user may see
(:meth:`ScopedAdmin.visible`) and which they may change (:meth:`ScopedAdmin.editable`); rows of
another organisation answer 404, exactly like rows that do not exist. Inlines follow the
permissions of their parent object.
"""

from __future__ import annotations

from django.contrib import admin
from django.contrib.admin.utils import unquote
from django.core.exceptions import PermissionDenied
from django.db.models import Model, QuerySet
from django.http import Http404, HttpRequest, HttpResponse

from lms.accounts.selectors import user_is_instructor


class ScopedAdmin(admin.ModelAdmin):
    """A ModelAdmin open to instructors, showing only the rows the selectors allow."""

    def visible(self, request: HttpRequest) -> QuerySet:
        raise NotImplementedError

    def editable(self, request: HttpRequest) -> QuerySet:
        raise NotImplementedError

    def get_queryset(self, request: HttpRequest) -> QuerySet:
        return self.visible(request)

    def _allowed(self, request: HttpRequest) -> bool:
        return request.user.is_active and request.user.is_staff and user_is_instructor(request.user)

    def has_module_permission(self, request: HttpRequest) -> bool:
        return self._allowed(request)

    def has_view_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        return self._allowed(request) and (obj is None or self.visible(request).filter(pk=obj.pk).exists())

    def has_add_permission(self, request: HttpRequest) -> bool:
        return self._allowed(request)

    def has_change_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        return self._allowed(request) and (obj is None or self.editable(request).filter(pk=obj.pk).exists())

    def has_delete_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        return self.has_change_permission(request, obj)

    def _visible_or_404(self, request: HttpRequest, object_id: str) -> None:
        """403 for the wrong role, 404 for another organisation's object (or none at all)."""
        if not self._allowed(request):
            raise PermissionDenied("Instructors only.")
        if self.get_object(request, unquote(object_id)) is None:
            raise Http404("No such object.")

    def change_view(self, request: HttpRequest, object_id: str, form_url: str = "",
                    extra_context: dict | None = None) -> HttpResponse:
        self._visible_or_404(request, object_id)
        return super().change_view(request, object_id, form_url, extra_context)

    def delete_view(self, request: HttpRequest, object_id: str, extra_context: dict | None = None) -> HttpResponse:
        self._visible_or_404(request, object_id)
        return super().delete_view(request, object_id, extra_context)

    def history_view(self, request: HttpRequest, object_id: str, extra_context: dict | None = None) -> HttpResponse:
        self._visible_or_404(request, object_id)
        return super().history_view(request, object_id, extra_context)


class ScopedInlineMixin:
    """Inline rows follow their parent: visible with it, changeable when it is."""

    def _parent_admin(self, request: HttpRequest) -> ScopedAdmin:
        return self.admin_site._registry[self.parent_model]

    def has_view_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        return self._parent_admin(request).has_view_permission(request, obj)

    def has_add_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        return self._parent_admin(request).has_change_permission(request, obj)

    def has_change_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        return self._parent_admin(request).has_change_permission(request, obj)

    def has_delete_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        return self._parent_admin(request).has_change_permission(request, obj)
