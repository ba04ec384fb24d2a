"""Every registered admin × every role × an object of one's own organisation and of another.

The table walks ``admin.site._registry``, so a new admin is covered as soon as it is
registered (and fails :func:`test_every_registered_admin_is_in_the_table` until it has its row).
For each admin and role it checks what the user would notice: the list (own rows shown, foreign
rows not), the list filters and every page (no name of another organisation anywhere in the
HTML), the form choices (no foreign option, also behind autocomplete widgets that render only
the selected option), the change, delete and history pages (200 own, 404 foreign, 403 where the
role may not), the actions offered, the autocomplete endpoint, and forged POSTs naming a foreign
object (refused, nothing in the database changed). The world is built once for the module.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import pytest
from axes.models import AccessAttempt, AccessFailureLog, AccessLog
from django import forms
from django.apps import apps
from django.contrib import admin
from django.contrib.auth import get_user_model
from django.contrib.auth.models import Group
from django.db import transaction
from django.db.models import Model
from django.forms.widgets import CheckboxInput
from django.test import override_settings
from django.urls import reverse

from assignments.models import Assignment, Attempt, GradeOverride
from assignments.services import result_override
from lms.accounts.models import Organisation
from lms.certification.codes import code_new
from lms.certification.models import Certificate
from lms.courses.models import Course, Enrollment, Question, Quiz
from lms.jobs.jobs import PING
from lms.jobs.models import Job
from lms.jobs.services import job_enqueue
from lms.stations.models import Station
from tests.lms.factories import Company, World, two_companies

User = get_user_model()


@dataclass(frozen=True)
class Row:
    """What an admin holds and what an instructor may do with their own organisation's rows.

    of : the object of this model that belongs to a company
    superuser_only : the admin is for superusers (instructors get 403, not a scoped view)
    """

    of: Callable[[Company], Model]
    superuser_only: bool = False
    addable: bool = True
    changeable: bool = True
    deletable: bool = True


TABLE: dict[type[Model], Row] = {
    Organisation: Row(lambda c: c.organisation, superuser_only=True),
    User: Row(lambda c: c.student, superuser_only=True),
    Group: Row(lambda c: Group.objects.get(name=f"Group of {c.organisation.name}"), superuser_only=True),
    Course: Row(lambda c: c.course),
    Enrollment: Row(lambda c: c.course.enrollments.get(student=c.student)),
    Quiz: Row(lambda c: c.quiz),
    Question: Row(lambda c: c.quiz.questions.order_by("position").first()),
    Station: Row(lambda c: c.station),
    Assignment: Row(lambda c: c.assignment),
    Attempt: Row(lambda c: c.attempt, addable=False, changeable=False, deletable=False),
    GradeOverride: Row(lambda c: c.attempt.result.overrides.get(), addable=False, changeable=False,
                       deletable=False),
    Certificate: Row(lambda c: Certificate.objects.get(holder=c.student), addable=False, changeable=False,
                     deletable=False),
    AccessAttempt: Row(lambda c: AccessAttempt.objects.get(username=c.student.username), addable=False,
                       changeable=False),
    AccessLog: Row(lambda c: AccessLog.objects.get(username=c.student.username), superuser_only=True,
                   addable=False, changeable=False),
    AccessFailureLog: Row(lambda c: AccessFailureLog.objects.get(username=c.student.username),
                          superuser_only=True, addable=False, changeable=False),
    Job: Row(lambda c: Job.objects.get(kind=PING, subject=f"attempt:{c.attempt.pk}"), superuser_only=True, addable=False,
             changeable=False),
}

# role -> the company whose objects are its own (the superuser's "own" is company A's)
ROLES = {"superuser": "a", "instructor_a": "a", "admin_a": "a", "student_a": "a", "instructor_b": "b"}
NOT_STAFF = {"admin_a", "student_a"}


def markers(company: Company) -> re.Pattern:
    """Every name of ``company`` that can appear on a page: another organisation never sees one."""
    letter = company.organisation.name[-1]
    names = [company.organisation.name, company.station.name, company.assignment.title, company.quiz.title,
             company.course.title, f"Dent{letter}", *(f"{role}_{letter.lower()}" for role in
                                                       ("student", "instructor", "admin"))]
    return re.compile("|".join(rf"\b{re.escape(name)}\b" for name in names))


@pytest.fixture(scope="module")
def shared(django_db_setup, django_db_blocker, tmp_path_factory) -> Iterator[World]:
    """Two companies, each with one object of every registered model; rolled back at the end."""
    with django_db_blocker.unblock(), override_settings(MEDIA_ROOT=tmp_path_factory.mktemp("media")):
        with transaction.atomic():
            world = two_companies()
            for company in (world.a, world.b):
                Group.objects.create(name=f"Group of {company.organisation.name}")
                result_override(result=company.attempt.result, by=company.instructor, passed=False,
                                reason="the replay showed a boom collision")
                Certificate.objects.create(holder=company.student, organisation=company.organisation,
                                           course=company.course, course_title=company.course.title,
                                           course_version="v00000000", valid_until="2030-01-01", code=code_new())
                login = {"username": company.student.username, "ip_address": "192.0.2.7",
                         "user_agent": "Firefox", "http_accept": "text/html", "path_info": "/login/"}
                AccessAttempt.objects.create(**login, get_data="", post_data="", failures_since_start=10)
                AccessLog.objects.create(**login)
                AccessFailureLog.objects.create(**login, locked_out=True)
                job_enqueue(kind=PING, subject=f"attempt:{company.attempt.pk}")
            yield world
            transaction.set_rollback(True)


@pytest.fixture
def world(shared, db) -> World:
    return shared


def user_of(world: World, role: str):
    if role == "superuser":
        return world.superuser
    name, letter = role.split("_")
    return getattr(getattr(world, letter), name)


def companies(world: World, role: str) -> tuple[Company, Company]:
    own = ROLES[role]
    return (world.a, world.b) if own == "a" else (world.b, world.a)


def url(model: type[Model], view: str, obj: Model | None = None) -> str:
    name = f"admin:{model._meta.app_label}_{model._meta.model_name}_{view}"
    return reverse(name, args=[obj.pk] if obj is not None else [])


def snapshot(model_admin: admin.ModelAdmin, obj: Model) -> tuple:
    """The object's row and the rows of its inlines, as stored."""
    model = type(obj)
    row = model._default_manager.filter(pk=obj.pk).values().first()
    children = []
    for inline in model_admin.inlines:
        fk = next(f for f in inline.model._meta.fields if f.is_relation and f.related_model is model)
        children.append(list(inline.model._default_manager.filter(**{fk.name: obj}).order_by("pk").values()))
    return row, children


def post_value(bound: forms.BoundField) -> Any:
    """What a browser posts for ``bound`` as the form shows it (None: nothing, an unticked box)."""
    value = bound.value()
    if isinstance(bound.field.widget, CheckboxInput):
        return "on" if value else None
    if isinstance(value, (list, tuple)):
        return [str(item) for item in value]
    return "" if value is None else str(value)


def form_data(response) -> dict[str, Any]:
    """The change form exactly as shown, inlines included, ready to post back."""
    data: dict[str, Any] = {}
    forms_ = [response.context["adminform"].form]
    for inline in response.context["inline_admin_formsets"]:
        forms_ += [inline.formset.management_form, *inline.formset.forms]
    for form in forms_:
        for bound in form:
            value = post_value(bound)
            if value is not None:
                data[bound.html_name] = value
    return data


def choice_fields(response) -> Iterator[tuple[str, forms.ModelChoiceField, forms.BaseForm]]:
    """Every model choice field of the admin form and of its inline forms (blank rows too)."""
    forms_ = [response.context["adminform"].form]
    for inline in response.context["inline_admin_formsets"]:
        forms_ += [*inline.formset.forms, inline.formset.empty_form]
    for form in forms_:
        for name, field in form.fields.items():
            if isinstance(field, forms.ModelChoiceField):
                yield name, field, form


def foreign_value(form: forms.BaseForm, name: str, foreign_parent: Model) -> str:
    """The value the field holds on the other company's counterpart object."""
    model = form._meta.model
    if isinstance(foreign_parent, model):
        counterpart = foreign_parent
    else:
        fk = next(f for f in model._meta.fields if f.is_relation and isinstance(foreign_parent, f.related_model))
        counterpart = model._default_manager.filter(**{fk.name: foreign_parent}).first()
    value = getattr(counterpart, model._meta.get_field(name).attname) if counterpart is not None else None
    assert value is not None, f"the other company has no {model.__name__}.{name} to forge with"
    return str(value)


def autocomplete_sources(model: type[Model]) -> list[tuple[type[Model], str]]:
    """Every foreign key or many-to-many field of any model that points at ``model``."""
    return [(source, field.name) for source in apps.get_models() for field in source._meta.get_fields()
            if (field.many_to_one or field.many_to_many) and not field.auto_created
            and field.related_model is model]


CASES = [pytest.param(model, role, id=f"{model._meta.label}-{role}")
         for model in admin.site._registry for role in ROLES]


def test_every_registered_admin_is_in_the_table():
    assert set(admin.site._registry) == set(TABLE)


@pytest.mark.parametrize(("model", "role"), CASES)
def test_admin_matrix(client, world, model, role):
    row, model_admin = TABLE[model], admin.site._registry[model]
    own_company, foreign_company = companies(world, role)
    own, foreign = row.of(own_company), row.of(foreign_company)
    client.force_login(user_of(world, role))
    pages = {"changelist": url(model, "changelist"), "add": url(model, "add")}
    for view in ("change", "delete", "history"):
        pages[f"{view} own"], pages[f"{view} foreign"] = url(model, view, own), url(model, view, foreign)

    if role in NOT_STAFF:  # the admin sends them to its login page, for every page
        for page in pages.values():
            response = client.get(page)
            assert response.status_code == 302 and response["Location"].startswith(reverse("admin:login"))
        return
    if role != "superuser" and row.superuser_only:
        assert {name: client.get(page).status_code for name, page in pages.items()} == dict.fromkeys(pages, 403)
        before = snapshot(model_admin, own)
        assert client.post(pages["change own"], {}).status_code == 403
        assert snapshot(model_admin, own) == before
        check_autocomplete(client, model, role, foreign_company, allowed=False)
        return

    foreign_visible = role == "superuser"
    expected = {"changelist": 200, "add": 200 if row.addable else 403,
                "change own": 200, "delete own": 200 if row.deletable else 403, "history own": 200,
                "change foreign": 200, "delete foreign": 200 if row.deletable else 403, "history foreign": 200}
    if not foreign_visible:
        expected.update({"change foreign": 404, "delete foreign": 404, "history foreign": 404})
    responses = {name: client.get(page) for name, page in pages.items()}
    assert {name: response.status_code for name, response in responses.items()} == expected

    shown = {obj.pk for obj in responses["changelist"].context["cl"].result_list}
    assert own.pk in shown and (foreign.pk in shown) == foreign_visible
    action_form = responses["changelist"].context["action_form"]  # None: no action at all
    offered = [name for name, _ in action_form.fields["action"].choices if name] if action_form else []
    assert ("delete_selected" in offered) == row.deletable
    if foreign_visible:
        return

    foreign_names = markers(foreign_company)
    for name, response in responses.items():
        if response.status_code == 200:
            found = foreign_names.findall(response.content.decode())
            assert not found, f"{name} shows {found}"
    for page in ("add", "change own"):
        if responses[page].status_code == 200 and "adminform" in responses[page].context:
            for name, field, _ in choice_fields(responses[page]):
                labels = [str(obj) for obj in field.queryset]
                assert not [label for label in labels if foreign_names.search(label)], f"{page}: {name}"

    check_forged_changes(client, model_admin, row, own, foreign, responses["change own"], pages)
    check_forged_actions(client, model_admin, foreign, pages["changelist"], offered)
    check_autocomplete(client, model, role, foreign_company, allowed=True)


def check_forged_changes(client, model_admin, row: Row, own: Model, foreign: Model, change_page, pages) -> None:
    """A POST naming a foreign object in any choice field is refused; nothing is stored."""
    before_own, before_foreign = snapshot(model_admin, own), snapshot(model_admin, foreign)
    assert client.post(pages["change foreign"], {}).status_code == 404
    assert snapshot(model_admin, foreign) == before_foreign
    if not row.changeable:
        assert client.post(pages["change own"], {}).status_code == 403
        assert snapshot(model_admin, own) == before_own
        return
    data = form_data(change_page)
    forged = [(form, name, foreign_value(form, name, foreign)) for name, _, form in choice_fields(change_page)
              if form.prefix is None or not form.prefix.endswith("__prefix__")]
    assert forged, "a changeable admin with no choice field: nothing to forge"
    count = type(own)._default_manager.count()
    for form, name, value in forged:
        html_name = form.add_prefix(name)
        response = client.post(pages["change own"], {**data, html_name: value})
        assert response.status_code == 200, f"{html_name}={value} was accepted"
        assert snapshot(model_admin, own) == before_own
        if form.prefix is None:
            assert name in response.context["adminform"].form.errors
            response = client.post(pages["add"], {**add_form(data), name: value})
            assert response.status_code == 200 and name in response.context["adminform"].form.errors
            assert type(own)._default_manager.count() == count
    # The same form, posted back unchanged, is accepted: the refusals above were for the forgery.
    response = client.post(pages["change own"], data)
    assert response.status_code == 302, response.context["adminform"].form.errors if response.context else ""


def add_form(data: dict[str, Any]) -> dict[str, Any]:
    """The change form's own fields as an add form's, with every inline empty."""
    fields = {key: value for key, value in data.items() if "-" not in key}
    for key in data:
        if key.endswith("-TOTAL_FORMS") or key.endswith("-INITIAL_FORMS"):
            fields[key] = "0"
    return fields


def check_forged_actions(client, model_admin, foreign: Model, changelist: str, offered: list[str]) -> None:
    """Every action offered, run on a foreign row's id, leaves it as it was."""
    before, count = snapshot(model_admin, foreign), type(foreign)._default_manager.count()
    for action in offered:
        client.post(changelist, {"action": action, "_selected_action": [foreign.pk], "index": "0", "post": "yes"})
        assert snapshot(model_admin, foreign) == before, action
        assert type(foreign)._default_manager.count() == count, action


def check_autocomplete(client, model: type[Model], role: str, foreign_company: Company, *, allowed: bool) -> None:
    """The autocomplete endpoint, asked from every field pointing at ``model``, names nothing foreign."""
    foreign_names = markers(foreign_company)
    for source, field in autocomplete_sources(model):
        response = client.get(reverse("admin:autocomplete"), {
            "app_label": source._meta.app_label, "model_name": source._meta.model_name, "field_name": field,
            "term": ""})
        if not allowed:
            assert response.status_code == 403, (source, field)
            continue
        assert response.status_code in (200, 404), (source, field)  # 404: no search fields, no autocomplete
        if response.status_code == 200:
            texts = [result["text"] for result in response.json()["results"]]
            assert texts and not [text for text in texts if foreign_names.search(text)], (role, source, field)
