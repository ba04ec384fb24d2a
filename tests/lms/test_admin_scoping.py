"""The organisation scoping every admin shares (``ScopedAdmin.organisation_field``): an
instructor is offered only the organisations they teach, a forged POST naming another
company's organisation (or none, the shared catalogue) is refused by every admin, the list
filter shows only their organisations, and superusers keep the whole choice."""

from __future__ import annotations

import pytest
from django import forms
from django.contrib.admin import AdminSite
from django.urls import reverse

from assignments.models import Assignment
from lms.accounts.models import Organisation
from lms.accounts.scoped_admin import NOT_TAUGHT, ScopedAdmin
from lms.courses.models import Course, Quiz
from lms.stations.models import Station
from tests.lms.test_admin_authoring import assignment_form

pytestmark = pytest.mark.django_db

FORGED = "Forged"


def _course(world, organisation) -> dict:
    return {"title": FORGED, "organisation": organisation, "description": "", "quiz": "",
            "quiz_min_score_pct": "", "quiz_max_tries": "3", "quiz_cooldown_hours": "24",
            "certificate_validity_months": "24", "items-TOTAL_FORMS": "0", "items-INITIAL_FORMS": "0"}


def _quiz(world, organisation) -> dict:
    return {"title": FORGED, "organisation": organisation, "description": "", "pass_mark_pct": "75",
            "questions-TOTAL_FORMS": "0", "questions-INITIAL_FORMS": "0"}


def _station(world, organisation) -> dict:
    return {"name": FORGED, "organisation": organisation}


def _assignment(world, organisation) -> dict:
    return assignment_form(world, title=FORGED, organisation=organisation)


ADD_FORMS = [
    pytest.param("admin:courses_course_add", _course, lambda: Course.objects.filter(title=FORGED), id="course"),
    pytest.param("admin:courses_quiz_add", _quiz, lambda: Quiz.objects.filter(title=FORGED), id="quiz"),
    pytest.param("admin:stations_station_add", _station, lambda: Station.objects.filter(name=FORGED), id="station"),
    pytest.param("admin:assignments_assignment_add", _assignment,
                 lambda: Assignment.objects.filter(title=FORGED), id="assignment"),
]


@pytest.mark.parametrize(("url", "data", "made"), ADD_FORMS)
def test_every_admin_refuses_a_forged_organisation(client, world, url, data, made):
    client.force_login(world.a.instructor)
    for foreign in (world.b.organisation.pk, ""):  # another company's, and the shared catalogue
        response = client.post(reverse(url), data(world, foreign))
        assert response.status_code == 200  # the form again, with the error on the field
        assert "organisation" in response.context["adminform"].form.errors
        assert not made().exists()
    response = client.post(reverse(url), data(world, world.a.organisation.pk))
    assert response.status_code == 302, response.content.decode()[:3000]
    assert made().get().organisation == world.a.organisation


@pytest.mark.parametrize(("url", "data", "made"), ADD_FORMS[:2])
def test_a_superuser_still_adds_to_any_organisation_or_the_catalogue(client, world, url, data, made):
    client.force_login(world.superuser)
    assert client.post(reverse(url), data(world, world.b.organisation.pk)).status_code == 302
    made().update(title="first")
    assert client.post(reverse(url), data(world, "")).status_code == 302
    assert made().get().organisation is None


def test_an_instructor_cannot_move_their_object_to_another_organisation(client, world):
    client.force_login(world.a.instructor)
    response = client.post(reverse("admin:stations_station_change", args=[world.a.station.pk]),
                           {"name": world.a.station.name, "organisation": world.b.organisation.pk})
    assert response.status_code == 200
    world.a.station.refresh_from_db()
    assert world.a.station.organisation == world.a.organisation


@pytest.mark.parametrize("url", ["admin:assignments_assignment_changelist", "admin:courses_course_changelist"])
def test_the_list_filter_offers_only_the_organisations_taught(client, world, url):
    mine = f"organisation__id__exact={world.a.organisation.pk}"
    theirs = f"organisation__id__exact={world.b.organisation.pk}"
    client.force_login(world.a.instructor)
    page = client.get(reverse(url)).content.decode()
    assert mine in page and theirs not in page and "Company B" not in page
    page = client.get(reverse(url) + "?" + theirs).content.decode()
    assert "Wall B" not in page and "Course B" not in page  # filtering does not widen the scope
    client.force_login(world.superuser)
    page = client.get(reverse(url)).content.decode()
    assert mine in page and theirs in page


class _AnyOrganisationForm(forms.ModelForm):
    """A form that declares its own organisation field, offering every organisation."""

    organisation = forms.ModelChoiceField(Organisation.objects.all())

    class Meta:
        model = Station
        fields = ["name", "organisation"]


class _DeclaredFieldAdmin(ScopedAdmin):
    organisation_field = "organisation"
    form = _AnyOrganisationForm

    def visible(self, request):
        return Station.objects.all()

    def editable(self, request):
        return Station.objects.all()


def test_the_check_holds_where_the_form_offers_every_organisation(rf, world):
    request = rf.get("/")
    request.user = world.a.instructor
    form_class = _DeclaredFieldAdmin(Station, AdminSite()).get_form(request)
    form = form_class(data={"name": FORGED, "organisation": world.b.organisation.pk})
    assert not form.is_valid() and form.errors["organisation"] == [NOT_TAUGHT]
    assert form_class(data={"name": FORGED, "organisation": world.a.organisation.pk}).is_valid()
    request.user = world.superuser
    form_class = _DeclaredFieldAdmin(Station, AdminSite()).get_form(request)
    assert form_class(data={"name": FORGED, "organisation": world.b.organisation.pk}).is_valid()
