"""The organisation scoping every admin shares (``lms.accounts.scoped_admin``): an instructor
is offered only the organisations they teach, and in every other choice only what they may see;
a forged POST naming another company's object (or no organisation, the shared catalogue) is
refused; list filters, actions and the admins of accounts show nothing of another company, and
superusers keep the whole choice. ``test_admin_matrix`` walks every admin; these are the faults
one by one."""

from __future__ import annotations

import pytest
from django import forms
from django.contrib import admin
from django.contrib.admin import AdminSite
from django.contrib.auth.models import Permission
from django.core import checks
from django.urls import reverse

from assignments.models import Assignment, Attempt
from assignments.services import result_override
from lms.accounts.models import Organisation, Role
from lms.accounts.scoped_admin import NOT_TAUGHT, ScopedAdmin
from lms.accounts.services import membership_grant
from lms.courses.models import Course, Enrollment, Quiz
from lms.stations.models import Station
from tests.lms.factories import course
from tests.lms.test_admin_authoring import assignment_form, inline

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


def test_the_enrolment_filter_lists_only_the_courses_one_teaches(client, world):
    catalogue = course("Catalogue course", None, [world.a.assignment])
    client.force_login(world.a.instructor)
    page = client.get(reverse("admin:courses_enrollment_changelist")).content.decode()
    assert f"course__id__exact={world.a.course.pk}" in page and f"course__id__exact={catalogue.pk}" in page
    assert f"course__id__exact={world.b.course.pk}" not in page and "Course B" not in page
    page = client.get(reverse("admin:courses_question_changelist")).content.decode()
    assert "Theory A" in page and "Theory B" not in page


def test_who_enrolled_a_student_is_recorded_not_chosen(client, world):
    enrolment = Enrollment.objects.get(course=world.a.course, student=world.a.student)
    client.force_login(world.a.instructor)
    url = reverse("admin:courses_enrollment_change", args=[enrolment.pk])
    page = client.get(url).content.decode()
    assert 'name="enrolled_by"' not in page and "instructor_b" not in page and "root" not in page
    response = client.post(url, {"course": world.a.course.pk, "student": world.a.student.pk,
                                 "enrolled_by": world.b.instructor.pk})
    assert response.status_code == 302
    enrolment.refresh_from_db()
    assert enrolment.enrolled_by is None  # as the factory enrolled them: the forged value is ignored
    response = client.post(reverse("admin:courses_enrollment_add"), {
        "course": world.a.course.pk, "student": world.b.student.pk})
    assert response.status_code == 200 and "student" in response.context["adminform"].form.errors
    assert not Enrollment.objects.filter(course=world.a.course, student=world.b.student).exists()


def test_students_seen_as_company_admin_are_not_the_instructors_to_enrol(client, world):
    # instructor_a also administers Company B: they see its students, but teach only Company A.
    membership_grant(user=world.a.instructor, organisation=world.b.organisation, role=Role.COMPANY_ADMIN)
    shared = course("Shared course", None, [world.a.assignment])
    theirs = Enrollment.objects.create(course=shared, student=world.b.student)
    client.force_login(world.a.instructor)
    page = client.get(reverse("admin:courses_enrollment_add")).content.decode()
    assert "student_a" in page and "student_b" not in page
    assert client.get(reverse("admin:courses_enrollment_change", args=[theirs.pk])).status_code == 200
    assert client.get(reverse("admin:courses_enrollment_delete", args=[theirs.pk])).status_code == 403
    client.post(reverse("admin:courses_enrollment_changelist"),
                {"action": "delete_selected", "_selected_action": [theirs.pk], "post": "yes"})
    assert Enrollment.objects.filter(pk=theirs.pk).exists()


@pytest.mark.parametrize("url", ["admin:assignments_attempt_changelist", "admin:assignments_gradeoverride_changelist"])
def test_delete_selected_is_not_offered_where_nothing_may_be_deleted(client, world, url):
    result_override(result=world.a.attempt.result, by=world.a.instructor, passed=False, reason="boom collision")
    client.force_login(world.a.instructor)
    page = client.get(reverse(url)).content.decode()
    assert "student_a" in page  # the row is listed
    assert "delete_selected" not in page and 'name="action"' not in page
    client.post(reverse("admin:assignments_attempt_changelist"),
                {"action": "delete_selected", "_selected_action": [world.a.attempt.pk], "post": "yes"})
    assert Attempt.objects.filter(pk=world.a.attempt.pk).exists()


def test_an_action_on_a_mixed_selection_changes_only_what_is_ones_own(client, world):
    catalogue = course("Catalogue course", None, [world.a.assignment])
    Course.objects.filter(pk=world.a.course.pk).update(published=False)
    client.force_login(world.a.instructor)
    response = client.post(reverse("admin:courses_course_changelist"), {
        "action": "publish", "_selected_action": [catalogue.pk, world.a.course.pk]}, follow=True)
    page = response.content.decode()
    assert "1 of the selected courses cannot be changed by you" in page and "Published 1 course(s)." in page
    assert Course.objects.get(pk=world.a.course.pk).published
    catalogue.refresh_from_db()
    assert catalogue.published  # as it was
    client.post(reverse("admin:courses_course_changelist"),
                {"action": "unpublish", "_selected_action": [catalogue.pk]})
    catalogue.refresh_from_db()
    assert catalogue.published


def test_a_course_row_of_another_course_is_refused_not_dropped(client, world):
    client.force_login(world.a.instructor)
    item, foreign = world.a.course.items.get(), world.b.course.items.get()
    data = {"title": world.a.course.title, "organisation": world.a.organisation.pk, "description": "",
            "quiz": world.a.quiz.pk, "quiz_min_score_pct": "", "certificate_validity_months": "36",
            "published": "on", **inline("items", [{"id": foreign.pk, "course": world.a.course.pk,
                                                   "position": "1", "assignment": item.assignment_id,
                                                   "required": "on", "passes_required": "3"}], initial=1)}
    response = client.post(reverse("admin:courses_course_change", args=[world.a.course.pk]), data)
    assert response.status_code == 200  # the form again, with the error on the row
    assert response.context["inline_admin_formsets"][0].formset.errors[0]["id"]
    foreign.refresh_from_db()
    item.refresh_from_db()
    assert (foreign.course_id, foreign.passes_required, item.passes_required) == (world.b.course.pk, 1, 1)


def test_the_admins_of_accounts_are_for_superusers_whatever_permissions_are_given(client, world):
    world.a.instructor.user_permissions.add(*Permission.objects.filter(
        codename__in=["view_user", "change_user", "view_organisation", "view_group"]))
    client.force_login(world.a.instructor)
    for url in ("admin:auth_user_changelist", "admin:accounts_organisation_changelist", "admin:auth_group_changelist"):
        assert client.get(reverse(url)).status_code == 403
    assert client.get(reverse("admin:auth_user_change", args=[world.b.student.pk])).status_code == 403
    response = client.get(reverse("admin:autocomplete"), {"app_label": "courses", "model_name": "enrollment",
                                                          "field_name": "student", "term": "student"})
    assert response.status_code == 403


def test_the_course_autocomplete_lists_only_the_courses_one_sees(client, world):
    client.force_login(world.a.instructor)
    response = client.get(reverse("admin:autocomplete"), {"app_label": "courses", "model_name": "enrollment",
                                                          "field_name": "course", "term": "Course"})
    assert [result["text"] for result in response.json()["results"]] == ["Course A"]


class _AttemptsAdmin(ScopedAdmin):
    """Attempts with every field in the form, one of them pointing at a model nobody scopes."""

    fields = ["student", "version", "station"]
    list_filter = ["station", "station__name", "version__assignment__organisation"]

    def visible(self, request):
        return Attempt.objects.all()

    def editable(self, request):
        return Attempt.objects.all()


def test_a_choice_nobody_scopes_offers_nothing_but_to_superusers(rf, world):
    site = AdminSite()
    site.register(Station, type("Stations", (ScopedAdmin,), {
        "visible": lambda self, request: Station.objects.filter(organisation__in=self.taught_organisations(request)),
        "editable": lambda self, request: Station.objects.none()}))
    request = rf.get("/")
    request.user = world.a.instructor
    form = _AttemptsAdmin(Attempt, site).get_form(request)()
    assert not form.fields["version"].queryset.exists()  # AssignmentVersion: no rule, no choice
    assert list(form.fields["station"].queryset) == [world.a.station]
    assert set(form.fields["student"].queryset) == {world.a.student, world.a.instructor, world.a.admin}
    request.user = world.superuser
    form = _AttemptsAdmin(Attempt, site).get_form(request)()
    assert form.fields["version"].queryset.count() == 2


def test_filters_across_a_relation_list_only_the_values_of_the_rows_shown(rf, world):
    site = AdminSite()
    site.register(Station, type("Stations", (ScopedAdmin,), {
        "visible": lambda self, request: Station.objects.filter(organisation__in=self.taught_organisations(request)),
        "editable": lambda self, request: Station.objects.none()}))
    request = rf.get("/")
    request.user = world.a.instructor
    model_admin = type("Attempts", (_AttemptsAdmin,), {
        "visible": lambda self, request: Attempt.objects.filter(student=world.a.student)})(Attempt, site)
    station, name, organisation = model_admin.get_changelist_instance(request).filter_specs
    assert [label for _, label in station.lookup_choices] == [str(world.a.station)]
    assert list(name.lookup_choices) == ["Station A"]  # Django's own filter lists "Station B" too
    assert [label for _, label in organisation.lookup_choices] == ["Company A"]


def test_an_action_that_declares_no_permissions_fails_the_checks(world):
    def archive(modeladmin, request, queryset):
        """An action that forgot to say what it needs."""

    class Careless(ScopedAdmin):
        actions = [archive]

    errors = Careless(Station, admin.site).check()
    assert [error.id for error in errors if isinstance(error, checks.Error)] == ["soe.E001"]
    assert not [error for model_admin in admin.site._registry.values() for error in model_admin.check()
                if error.id == "soe.E001"]
