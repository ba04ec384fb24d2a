"""Admin classes whose rows are scoped by organisation, for instructors.

Instructors are staff without Django model permissions: what they may see and change in the
admin is decided by the role selectors, per object. A subclass says which rows the user may see
(:meth:`ScopedAdmin.visible`) and which they may change (:meth:`ScopedAdmin.editable`); rows of
another organisation answer 404, exactly like rows that do not exist. Inlines follow the
permissions of their parent object.

A model owned by an organisation names its foreign key in
:attr:`ScopedAdmin.organisation_field`; the admin then offers an instructor only the
organisations they teach, in the form and in the list filter, and refuses a saved form whose
organisation is not one of them (a forged POST) or is blank (the shared catalogue, which only
superusers own).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from django import forms
from django.contrib import admin
from django.contrib.admin.utils import unquote
from django.core.exceptions import PermissionDenied
from django.db.models import ForeignKey, Model, QuerySet
from django.http import Http404, HttpRequest, HttpResponse

from lms.accounts.models import Organisation
from lms.accounts.selectors import organisations_taught_by, user_is_instructor

NOT_TAUGHT = "Choose one of the organisations you teach."


class TaughtOrganisationFilter(admin.RelatedFieldListFilter):
    """A list's organisation filter that offers only the organisations the user teaches."""

    def field_choices(self, field, request: HttpRequest, model_admin: ScopedAdmin) -> list[tuple[Any, str]]:
        ordering = self.field_admin_ordering(field, request, model_admin)
        taught = model_admin.taught_organisations(request).values("pk")
        return field.get_choices(include_blank=False, ordering=ordering, limit_choices_to={"pk__in": taught})


def _organisation_checked(form: type[forms.ModelForm], field: str,
                          taught: QuerySet[Organisation]) -> type[forms.ModelForm]:
    """``form``, refusing an organisation outside ``taught`` (or none) in ``field``."""

    class OrganisationCheckedForm(form):
        def clean(self) -> dict[str, Any]:
            cleaned = super().clean()
            # The field's own choices already refuse a foreign id; this holds even for a form
            # that declares the field itself, and never repeats an error the field gave.
            if field in self.fields and not self.has_error(field):
                organisation = cleaned.get(field)
                if organisation is None or not taught.filter(pk=organisation.pk).exists():
                    self.add_error(field, NOT_TAUGHT)
            return cleaned

    OrganisationCheckedForm.__name__ = form.__name__
    return OrganisationCheckedForm


class ScopedAdmin(admin.ModelAdmin):
    """A ModelAdmin open to instructors, showing only the rows the selectors allow.

    organisation_field : the name of the model's foreign key to the organisation that owns a
                         row, or None for a model that is not owned that way
    """

    organisation_field: str | None = None

    def visible(self, request: HttpRequest) -> QuerySet:
        raise NotImplementedError

    def editable(self, request: HttpRequest) -> QuerySet:
        raise NotImplementedError

    def get_queryset(self, request: HttpRequest) -> QuerySet:
        return self.visible(request)

    def taught_organisations(self, request: HttpRequest) -> QuerySet[Organisation]:
        """The organisations the user works in here: those they teach (all for a superuser)."""
        return organisations_taught_by(request.user)

    def formfield_for_foreignkey(self, db_field: ForeignKey, request: HttpRequest, **kwargs: Any):
        """Instructors pick one of the organisations they teach; only superusers leave it blank."""
        if db_field.name == self.organisation_field and not request.user.is_superuser:
            kwargs["queryset"] = self.taught_organisations(request)
            kwargs["required"] = True
        return super().formfield_for_foreignkey(db_field, request, **kwargs)

    def get_list_filter(self, request: HttpRequest) -> Sequence[Any]:
        """The list filters, the organisation's offering only the organisations the user teaches."""
        return [(name, TaughtOrganisationFilter) if name == self.organisation_field else name
                for name in super().get_list_filter(request)]

    def get_form(self, request: HttpRequest, obj: Model | None = None, change: bool = False,
                 **kwargs: Any) -> type[forms.ModelForm]:
        """The change form; for an instructor, it refuses an organisation they do not teach."""
        form = super().get_form(request, obj, change, **kwargs)
        if self.organisation_field is None or request.user.is_superuser:
            return form
        return _organisation_checked(form, self.organisation_field, self.taught_organisations(request))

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
