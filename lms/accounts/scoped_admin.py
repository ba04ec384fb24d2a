"""Organisation scoping of every admin surface, in one place.

Instructors are staff without Django model permissions: what they may see and change in the
admin is decided by the role selectors, per object. A :class:`ScopedAdmin` says which rows the
user may see (:meth:`ScopedAdmin.visible`) and which they may change
(:meth:`ScopedAdmin.editable`); from these two answers it scopes every surface:

* **rows**: the list, and the change, delete and history pages; another organisation's row
  answers 404, exactly like a row that does not exist;
* **choices**: every foreign-key and many-to-many field of the form, of its inlines and of the
  list's editable columns offers only what the user may see, which also refuses a forged POST
  naming anything else (the field's "not one of the available choices" error, the same as for
  an id that does not exist). What a field offers is :func:`related_choices`: the field's entry
  in the admin's :attr:`~ScopedChoicesMixin.choices`, else the rows the related model's own
  scoped admin shows, else :data:`UNOWNED_CHOICES`; a model with none of these offers nothing
  but to superusers. An inline row's hidden id accepts only the parent's own rows;
* **list filters**: a filter on a relation lists only those choices; a filter on a field across
  a relation lists only the values of the rows shown;
* **actions**: an action declares the permissions it needs (a system check refuses one that
  does not); it is offered only where the user holds one of them, and an action that needs
  *change* or *delete* receives only the selected rows the user may change. "Delete selected"
  is therefore offered only where the user may delete something;
* **autocomplete**: ``/admin/autocomplete/`` answers from the related model's admin, so it lists
  only visible rows, and refuses (403) users a superuser-only admin does not admit.

A model owned by an organisation names its foreign key in
:attr:`ScopedAdmin.organisation_field`; the admin then requires an instructor to pick one of the
organisations they teach (blank is the shared catalogue, which only superusers own).
Admins of accounts, organisations and groups are :class:`SuperuserOnlyAdmin`: no Django model
permission opens them to anyone else. Inlines (:class:`ScopedInlineMixin`) follow the
permissions of their parent object.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar

from django import forms
from django.contrib import admin, messages
from django.contrib.admin.checks import ModelAdminChecks
from django.contrib.admin.utils import get_fields_from_path, unquote
from django.contrib.auth import get_user_model
from django.core import checks
from django.core.exceptions import FieldDoesNotExist, PermissionDenied
from django.db.models import Field, Model, QuerySet
from django.forms.models import BaseModelFormSet
from django.http import Http404, HttpRequest, HttpResponse

from lms.accounts.models import Organisation
from lms.accounts.selectors import (
    AnyUser,
    organisations_taught_by,
    people_visible_to,
    user_is_instructor,
)

NOT_TAUGHT = "Choose one of the organisations you teach."

Chooser = Callable[[AnyUser], QuerySet]

# What a field pointing at a model that no scoped admin shows offers (superusers: everything).
UNOWNED_CHOICES: dict[type[Model], Chooser] = {
    Organisation: organisations_taught_by,
    get_user_model(): people_visible_to,
}


def related_choices(admin_site: admin.AdminSite, request: HttpRequest, model: type[Model],
                    chooser: Chooser | None = None) -> QuerySet:
    """The rows of ``model`` that ``request.user`` may pick or filter by.

    chooser : the field's own rule, if its admin declares one; otherwise the rows the model's
              scoped admin shows the user, else the rule of :data:`UNOWNED_CHOICES`, else
              everything for a superuser and nothing for anyone else
    """
    if chooser is not None:
        return chooser(request.user)
    related_admin = admin_site._registry.get(model)
    if isinstance(related_admin, ScopedAdmin):
        return related_admin.visible(request)
    if model in UNOWNED_CHOICES:
        return UNOWNED_CHOICES[model](request.user)
    manager = model._default_manager
    return manager.all() if request.user.is_superuser else manager.none()


def _relation(model: type[Model], name: str) -> Field | None:
    """The forward foreign-key, one-to-one or many-to-many field ``name`` of ``model``, if any."""
    try:
        field = model._meta.get_field(name)
    except FieldDoesNotExist:
        return None
    if field.is_relation and not field.auto_created and (field.many_to_one or field.one_to_one
                                                           or field.many_to_many):
        return field
    return None


class ScopedChoicesMixin:
    """Form choices limited to what the user may see (a ModelAdmin's or an inline's).

    choices : field name -> the rows that field offers, for a field whose choices are not
              simply the rows its related model's admin shows (the students one may enrol,
              the quizzes one may add a question to)
    """

    choices: ClassVar[Mapping[str, Chooser]] = {}
    organisation_field: ClassVar[str | None] = None

    def related_choices(self, request: HttpRequest, model: type[Model], field_name: str | None = None) -> QuerySet:
        return related_choices(self.admin_site, request, model, self.choices.get(field_name or ""))

    def scoped_form(self, request: HttpRequest, form: type[forms.BaseForm]) -> type[forms.BaseForm]:
        """``form``, each of its model choice fields offering (and accepting) only what the user
        may see; the organisation field of an instructor's form required."""
        scoping = self
        owner_required = scoping.organisation_field if not request.user.is_superuser else None
        allowed: dict[str, QuerySet] = {}  # per field, built once per request

        def allowed_for(name: str, field: forms.ModelChoiceField, model: type[Model] | None) -> QuerySet:
            if name not in allowed:
                relation = _relation(model, name) if model is not None else None
                if relation is not None:
                    allowed[name] = scoping.related_choices(request, relation.related_model, name)
                else:  # a choice field the form declares for itself
                    allowed[name] = scoping.related_choices(request, field.queryset.model)
            return allowed[name]

        class ScopedForm(form):
            def __init__(self, *args: Any, **kwargs: Any) -> None:
                super().__init__(*args, **kwargs)
                model = getattr(getattr(self, "_meta", None), "model", None)
                for name, field in self.fields.items():
                    if not isinstance(field, forms.ModelChoiceField):
                        continue
                    if model is not None and name == model._meta.pk.name:
                        continue  # a formset row's id: the formset narrows it to its own rows
                    field.queryset = field.queryset.filter(pk__in=allowed_for(name, field, model).values("pk"))
                    if name == owner_required:
                        field.required = True
                        field.error_messages = {**field.error_messages, "required": NOT_TAUGHT,
                                                "invalid_choice": NOT_TAUGHT}

        ScopedForm.__name__ = ScopedForm.__qualname__ = form.__name__
        return ScopedForm

    def scoped_formset(self, request: HttpRequest, formset: type[BaseModelFormSet]) -> type[BaseModelFormSet]:
        """``formset`` with scoped forms, whose rows' hidden ids accept only the formset's own rows
        (Django's accept any row of the model, and quietly drop a foreign one)."""

        class ScopedFormSet(formset):
            def add_fields(self, form: forms.BaseForm, index: int | None) -> None:
                super().add_fields(form, index)
                pk = self.model._meta.pk.name
                if isinstance(form.fields.get(pk), forms.ModelChoiceField):
                    form.fields[pk].queryset = self.model._default_manager.filter(
                        pk__in=self.get_queryset().values("pk"))

        ScopedFormSet.form = self.scoped_form(request, formset.form)
        ScopedFormSet.__name__ = ScopedFormSet.__qualname__ = formset.__name__
        return ScopedFormSet


class ScopedRelatedFilter(admin.RelatedFieldListFilter):
    """A list filter on a relation offering only the related rows the user may see."""

    def field_choices(self, field, request: HttpRequest, model_admin: ScopedAdmin) -> list[tuple[Any, str]]:
        ordering = self.field_admin_ordering(field, request, model_admin)
        direct = self.field_path == field.name and field.model is model_admin.model
        allowed = model_admin.related_choices(request, field.related_model, field.name if direct else None)
        return field.get_choices(include_blank=False, ordering=ordering,
                                 limit_choices_to={"pk__in": allowed.values("pk")})


class ScopedValuesFilter(admin.AllValuesFieldListFilter):
    """A list filter on a field across a relation, listing only the values of the rows shown
    (Django's lists the values of every row of the related model)."""

    def __init__(self, field, request: HttpRequest, params, model, model_admin: ScopedAdmin, field_path: str) -> None:
        super().__init__(field, request, params, model, model_admin, field_path)
        self.lookup_choices = (model_admin.visible(request).order_by(field_path)
                               .values_list(field_path, flat=True).distinct())


def _editable_rows_only(action: Callable) -> Callable:
    """``action``, run only on the selected rows the user may change; the others are named."""

    @functools.wraps(action)
    def scoped(model_admin: ScopedAdmin, request: HttpRequest, queryset: QuerySet) -> HttpResponse | None:
        editable = queryset.filter(pk__in=model_admin.editable(request).values("pk"))
        left = queryset.count() - editable.count()
        if left:
            model_admin.message_user(request, f"{left} of the selected {model_admin.opts.verbose_name_plural} "
                                              "cannot be changed by you and were left as they are.",
                                     messages.WARNING)
        if not editable.exists():
            return None
        return action(model_admin, request, editable)

    return scoped


class ScopedAdminChecks(ModelAdminChecks):
    """Django's checks, and: every action of a scoped admin declares the permissions it needs."""

    def check(self, admin_obj: ScopedAdmin, **kwargs: Any) -> list[checks.CheckMessage]:
        errors = super().check(admin_obj, **kwargs)
        for action, name, _ in admin_obj._get_base_actions():
            if not getattr(action, "allowed_permissions", None):
                errors.append(checks.Error(
                    f"The action {name!r} declares no permissions.",
                    hint="Give it @admin.action(permissions=[...]) so that it is offered only where allowed.",
                    obj=admin_obj.__class__, id="soe.E001"))
        return errors


class ScopedAdmin(ScopedChoicesMixin, admin.ModelAdmin):
    """A ModelAdmin open to instructors, showing only the rows the selectors allow.

    organisation_field : the name of the model's foreign key to the organisation that owns a
                         row, or None for a model that is not owned that way
    """

    checks_class = ScopedAdminChecks

    def visible(self, request: HttpRequest) -> QuerySet:
        raise NotImplementedError

    def editable(self, request: HttpRequest) -> QuerySet:
        raise NotImplementedError

    def get_queryset(self, request: HttpRequest) -> QuerySet:
        return self.visible(request)

    def taught_organisations(self, request: HttpRequest) -> QuerySet[Organisation]:
        """The organisations the user works in here: those they teach (all for a superuser)."""
        return organisations_taught_by(request.user)

    # --- choices
    def get_form(self, request: HttpRequest, obj: Model | None = None, change: bool = False,
                 **kwargs: Any) -> type[forms.ModelForm]:
        return self.scoped_form(request, super().get_form(request, obj, change, **kwargs))

    def get_changelist_formset(self, request: HttpRequest, **kwargs: Any) -> type[BaseModelFormSet]:
        return self.scoped_formset(request, super().get_changelist_formset(request, **kwargs))

    # --- list filters
    def get_list_filter(self, request: HttpRequest) -> Sequence[Any]:
        """The list filters, each listing only what the user may see."""
        return [self._scoped_filter(item) for item in super().get_list_filter(request)]

    def _scoped_filter(self, item: Any) -> Any:
        if not isinstance(item, str):
            return item  # a filter class of its own answers for its choices
        path = get_fields_from_path(self.model, item)
        if path[-1].is_relation:
            return item, ScopedRelatedFilter
        if len(path) > 1:
            return item, ScopedValuesFilter
        return item

    # --- actions
    def get_actions(self, request: HttpRequest) -> dict[str, tuple[Callable, str, str]]:
        """The actions the user may run; those that change rows get only the user's own."""
        actions = super().get_actions(request)
        for name, (action, label, description) in actions.items():
            if {"change", "delete"} & set(getattr(action, "allowed_permissions", ())):
                actions[name] = (_editable_rows_only(action), label, description)
        return actions

    # --- permissions
    def _allowed(self, request: HttpRequest) -> bool:
        return request.user.is_active and request.user.is_staff and user_is_instructor(request.user)

    def has_module_permission(self, request: HttpRequest) -> bool:
        return self._allowed(request)

    def has_view_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        return self._allowed(request) and (obj is None or self.visible(request).filter(pk=obj.pk).exists())

    def has_add_permission(self, request: HttpRequest) -> bool:
        return self._allowed(request)

    def has_change_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        """Per row: the row is editable; for the model: some row is (so that a list of rows
        nobody may change offers no change actions and no "Delete selected")."""
        if not self._allowed(request):
            return False
        editable = self.editable(request)
        return editable.exists() if obj is None else editable.filter(pk=obj.pk).exists()

    def has_delete_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        return self.has_change_permission(request, obj)

    # --- pages of one row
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


class ScopedInlineMixin(ScopedChoicesMixin):
    """Inline rows follow their parent: visible with it, changeable when it is (on the add page,
    when the parent may be added); their choices are scoped like the parent's."""

    def _parent_admin(self) -> ScopedAdmin:
        return self.admin_site._registry[self.parent_model]

    def _parent_may_change(self, request: HttpRequest, obj: Model | None) -> bool:
        parent = self._parent_admin()
        return parent.has_add_permission(request) if obj is None else parent.has_change_permission(request, obj)

    def get_formset(self, request: HttpRequest, obj: Model | None = None, **kwargs: Any) -> type[BaseModelFormSet]:
        return self.scoped_formset(request, super().get_formset(request, obj, **kwargs))

    def has_view_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        return self._parent_admin().has_view_permission(request, obj)

    def has_add_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        return self._parent_may_change(request, obj)

    def has_change_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        return self._parent_may_change(request, obj)

    def has_delete_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        return self._parent_may_change(request, obj)


class SuperuserOnlyAdmin:
    """A ModelAdmin for superusers alone, whatever Django model permissions anyone else holds
    (accounts, organisations and groups span every organisation)."""

    def _superuser(self, request: HttpRequest) -> bool:
        return request.user.is_active and request.user.is_superuser

    def has_module_permission(self, request: HttpRequest) -> bool:
        return self._superuser(request)

    def has_view_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        return self._superuser(request)

    def has_add_permission(self, request: HttpRequest) -> bool:
        return self._superuser(request)

    def has_change_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        return self._superuser(request)

    def has_delete_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        return self._superuser(request)
