"""Bulk enrolment from a CSV file: a preview says what each row would do and writes nothing; the
confirmation carries out exactly that plan; a name outside the organisation reads the same
whether another organisation holds it or nobody does; a file that is not an enrolment CSV
changes nothing."""

from __future__ import annotations

import re

import pytest
from django.contrib.auth import get_user_model
from django.core.exceptions import ValidationError
from django.core.files.uploadedfile import SimpleUploadedFile
from django.urls import reverse

from lms.accounts.models import Membership, Role
from lms.accounts.services import user_create
from lms.courses.models import Enrollment
from lms.courses.services import (
    CsvAction,
    EnrolmentPlanChanged,
    enrollment_create,
    enrollment_csv_apply,
    enrollment_csv_plan,
)
from tests.lms.factories import person

pytestmark = pytest.mark.django_db

User = get_user_model()


def counts() -> tuple[int, int, int]:
    return User.objects.count(), Membership.objects.count(), Enrollment.objects.count()


def plan(world, text: str | bytes):
    data = text.encode("utf-8") if isinstance(text, str) else text
    return enrollment_csv_plan(course=world.a.course, organisation=world.a.organisation, data=data)


def apply(world, text: str, digest: str):
    return enrollment_csv_apply(course=world.a.course, organisation=world.a.organisation,
                                data=text.encode(), digest=digest, by=world.a.instructor)


MIXED = ("\ufeffUsername,Email,First_Name,Last_Name\n"
         "newbie,newbie@example.com,Nora,Newbie\n"    # 2: a new account
         "student_a,,,\n"                             # 3: already enrolled
         ",nobody@example.com,,\n"                    # 4: no username
         "bademail,not-an-address,,\n"                # 5: bad e-mail
         "student_b,,,\n"                             # 6: another company's student: a new account here
         "instructor_a,,,\n"                          # 7: not a student
         "newbie,,,\n"                                # 8: twice in the file
         "bad name!,,,\n"                             # 9: not a valid username
         "\n"
         "pupil_a,,Sam,Second\n")                     # 11: an existing student, not yet enrolled


def test_the_plan_says_what_each_row_would_do_and_writes_nothing(world):
    person("pupil_a", world.a.organisation, Role.STUDENT)
    before = counts()
    made = plan(world, MIXED)
    assert counts() == before
    rows = {row.line: (row.username, row.action, row.account, row.detail) for row in made.rows}
    assert rows[2] == ("newbie", CsvAction.CREATE, "newbie@company-a", "")
    assert rows[3] == ("student_a", CsvAction.ALREADY, "student_a", "")
    assert rows[4] == ("", CsvAction.REFUSE, "", "the username is missing")
    assert rows[5][1] == CsvAction.REFUSE and "not an e-mail address" in rows[5][3]
    assert rows[6] == ("student_b", CsvAction.CREATE, "student_b@company-a", "")
    assert rows[7] == ("instructor_a", CsvAction.REFUSE, "",
                       "not a student: the account's role in Company A is instructor")
    assert rows[8] == ("newbie", CsvAction.REFUSE, "", "the username is already on line 2")
    assert rows[9][1] == CsvAction.REFUSE and "cannot be a username" in rows[9][3]
    assert rows[11] == ("pupil_a", CsvAction.ENROL, "pupil_a", "")
    assert (len(made.enrol), len(made.create), len(made.already), len(made.refused)) == (1, 2, 1, 5)


def test_a_name_held_by_another_organisation_reads_like_a_name_nobody_holds(world):
    assert User.objects.filter(username="student_b").exists()
    assert not User.objects.filter(username="nobody_b").exists()
    held, free = (plan(world, f"username\n{name}\n").rows[0] for name in ("student_b", "nobody_b"))
    assert (held.action, held.account, held.detail) == (CsvAction.CREATE, "student_b@company-a", "")
    assert (free.action, free.account.replace("nobody_b", "student_b"), free.detail) == (
        held.action, held.account, held.detail)


def test_the_pages_read_the_same_for_a_name_held_elsewhere_and_a_free_one(client, world):
    client.force_login(world.a.instructor)
    url = reverse("admin:courses_course_enrol_csv", args=[world.a.course.pk])
    pages = []
    for name in ("student_b", "nobody_b"):
        upload = SimpleUploadedFile("class.csv", f"username\n{name}\n".encode())
        preview = client.post(url, {"organisation": world.a.organisation.pk, "file": upload})
        done = client.post(url, {"plan": preview.context["plan"].digest, "confirm": "Confirm"})
        secrets = [preview.context["plan"].digest, *(password for _, password in done.context["report"].created),
                   *re.findall(r'name="csrfmiddlewaretoken" value="([^"]+)"', preview.content.decode())]
        texts = []
        for response in (preview, done):
            html = response.content.decode().split('id="content-main"')[1].replace(name, "NAME")
            for secret in secrets:
                html = html.replace(secret, "SECRET")
            texts.append(html)
        pages.append(texts)
    assert pages[0] == pages[1]
    assert "create a new student account in Company A" in pages[0][0]
    # Company B's student is untouched; the new account is Company A's own.
    assert not Membership.objects.filter(user=world.b.student, organisation=world.a.organisation).exists()
    assert not Enrollment.objects.filter(student=world.b.student, course=world.a.course).exists()
    created = User.objects.get(username="student_b@company-a")
    assert Membership.objects.get(user=created).organisation == world.a.organisation
    assert Enrollment.objects.filter(student=created, course=world.a.course).exists()


def test_confirming_carries_out_exactly_the_plan(world):
    person("pupil_a", world.a.organisation, Role.STUDENT)
    made = plan(world, MIXED)
    before_users = set(User.objects.values_list("username", flat=True))
    report = apply(world, MIXED, made.digest)
    assert report.plan == made
    assert set(User.objects.values_list("username", flat=True)) - before_users == {
        "newbie@company-a", "student_b@company-a"}
    newbie = User.objects.get(username="newbie@company-a")
    password = dict((row.line, password) for row, password in report.created)[2]
    assert newbie.check_password(password) and newbie.first_name == "Nora" and newbie.email == "newbie@example.com"
    assert Membership.objects.get(user=newbie).role == Role.STUDENT
    enrolled = set(Enrollment.objects.filter(course=world.a.course).values_list("student__username", flat=True))
    assert enrolled == {"student_a", "pupil_a", "newbie@company-a", "student_b@company-a"}
    assert Enrollment.objects.get(course=world.a.course, student=newbie).enrolled_by == world.a.instructor


def test_the_same_file_again_finds_the_accounts_it_created(world):
    text = "username\nnewbie\n"
    apply(world, text, plan(world, text).digest)
    again = plan(world, text).rows[0]
    assert (again.action, again.account) == (CsvAction.ALREADY, "newbie@company-a")
    Enrollment.objects.filter(student__username="newbie@company-a").delete()
    assert plan(world, text).rows[0].action == CsvAction.ENROL
    assert plan(world, "username\nnewbie\nnewbie@company-a\n").rows[1].detail == "the same student as line 2"


def test_a_plan_that_no_longer_holds_is_refused_and_nothing_is_done(world):
    text = "username\nnewbie\nstudent_a\n"
    shown = plan(world, text)
    user_create(username="newbie@company-a", organisation=world.a.organisation, role=Role.STUDENT)
    before = counts()
    with pytest.raises(EnrolmentPlanChanged) as changed:
        apply(world, text, shown.digest)
    assert counts() == before
    assert changed.value.plan.rows[0].action == CsvAction.ENROL  # what it would do now


def test_the_one_name_that_shows_it_is_in_use(world):
    # Only a superuser, by hand, can give an account outside Company A a name qualified by it.
    person("ghost@company-a", world.b.organisation, Role.STUDENT)
    row = plan(world, "username\nghost\n").rows[0]
    assert (row.action, row.detail) == (CsvAction.REFUSE, "the name 'ghost@company-a' is in use")


@pytest.mark.parametrize(("data", "message"), [
    (b"email\nx@example.com\n", "at least 'username'"),
    (b"username,phone\nbob,123\n", "Unknown column(s) phone"),
    ("username\nj\u00f6rg\n".encode("latin-1"), "not UTF-8"),
    (b"", "at least 'username'"),
    (b"username\n" + b"x" * 1_000_001, "larger than"),
])
def test_a_file_that_is_not_an_enrolment_csv_changes_nothing(world, data, message):
    before = counts()
    with pytest.raises(ValidationError, match=message.replace("(", r"\(").replace(")", r"\)")):
        plan(world, data)
    assert counts() == before


class TestThePage:
    """The admin page: upload and preview, then confirm."""

    @pytest.fixture
    def page(self, client, world):
        client.force_login(world.a.instructor)
        return reverse("admin:courses_course_enrol_csv", args=[world.a.course.pk])

    def preview(self, client, world, page, text: str):
        upload = SimpleUploadedFile("class.csv", text.encode())
        return client.post(page, {"organisation": world.a.organisation.pk, "file": upload})

    def test_the_preview_creates_no_account_and_enrols_nobody(self, client, world, page):
        person("pupil_a", world.a.organisation, Role.STUDENT)
        before = counts()
        response = self.preview(client, world, page, "username\nnewbie\npupil_a\n")
        html = response.content.decode()
        assert response.status_code == 200 and counts() == before
        assert "Preview: nothing has been done yet" in html
        assert "1 to enrol, 1 new account to create and enrol, 0 already enrolled, 0 refused" in html
        assert "newbie@company-a" in html and 'value="Confirm: enrol 1 and create 1 account"' in html

    def test_confirming_shows_the_passwords_once(self, client, world, page):
        preview = self.preview(client, world, page, "username\nnewbie\n")
        response = client.post(page, {"plan": preview.context["plan"].digest, "confirm": "Confirm"})
        password = dict((row.account, pw) for row, pw in response.context["report"].created)["newbie@company-a"]
        assert f"<code>{password}</code>" in response.content.decode()
        assert User.objects.get(username="newbie@company-a").check_password(password)
        again = client.post(page, {"plan": preview.context["plan"].digest, "confirm": "Confirm"})
        assert password not in again.content.decode()  # the preview is used up
        assert "no longer the current one" in again.content.decode()
        assert User.objects.filter(username__startswith="newbie").count() == 1

    def test_a_confirmation_that_names_another_plan_does_nothing(self, client, world, page):
        self.preview(client, world, page, "username\nnewbie\n")
        before = counts()
        response = client.post(page, {"plan": "0" * 64, "confirm": "Confirm"})
        assert "no longer the current one" in response.content.decode() and counts() == before
        response = client.post(page, {"plan": "not a digest", "confirm": "Confirm"})
        assert "no longer the current one" in response.content.decode() and counts() == before

    def test_a_confirmation_without_a_preview_of_this_course_does_nothing(self, client, world, page):
        other = reverse("admin:courses_course_enrol_csv", args=[world.a.course.pk])
        preview = self.preview(client, world, page, "username\nnewbie\n")
        from tests.lms.factories import course

        second = course("Course A2", world.a.organisation, [world.a.assignment])
        before = counts()
        response = client.post(reverse("admin:courses_course_enrol_csv", args=[second.pk]),
                               {"plan": preview.context["plan"].digest, "confirm": "Confirm"})
        assert "no longer the current one" in response.content.decode() and counts() == before
        client.force_login(world.superuser)  # another user's session holds no preview
        response = client.post(other, {"plan": preview.context["plan"].digest, "confirm": "Confirm"})
        assert "no longer the current one" in response.content.decode() and counts() == before

    def test_what_changed_since_the_preview_is_shown_before_anything_is_done(self, client, world, page):
        preview = self.preview(client, world, page, "username\nnewbie\nstudent_a\n")
        Enrollment.objects.filter(course=world.a.course, student=world.a.student).delete()
        before = counts()
        response = client.post(page, {"plan": preview.context["plan"].digest, "confirm": "Confirm"})
        html = response.content.decode()
        assert counts() == before and "Something changed since the preview" in html
        assert "1 to enrol, 1 new account to create" in html
        response = client.post(page, {"plan": response.context["plan"].digest, "confirm": "Confirm"})
        assert "1 enrolled, 1 account created" in response.content.decode()
        assert Enrollment.objects.filter(course=world.a.course, student=world.a.student).exists()

    def test_an_organisation_not_taught_is_refused(self, client, world, page):
        upload = SimpleUploadedFile("class.csv", b"username\nnewbie\n")
        response = client.post(page, {"organisation": world.b.organisation.pk, "file": upload})
        assert "organisation" in response.context["form"].errors and response.context["plan"] is None
        assert not self.preview_pending(client, world)

    @staticmethod
    def preview_pending(client, world) -> bool:
        return f"enrol_csv:{world.a.course.pk}" in client.session

    def test_an_enrolment_made_elsewhere_meanwhile_is_not_made_twice(self, client, world, page):
        newcomer = person("pupil_a", world.a.organisation, Role.STUDENT)
        preview = self.preview(client, world, page, "username\npupil_a\n")
        enrollment_create(course=world.a.course, student=newcomer)
        response = client.post(page, {"plan": preview.context["plan"].digest, "confirm": "Confirm"})
        assert "Something changed since the preview" in response.content.decode()
        assert Enrollment.objects.filter(course=world.a.course, student=newcomer).count() == 1
