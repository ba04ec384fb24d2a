"""Bulk enrolment from a CSV file: good rows are applied, bad rows refused with the reason,
and a file that is not an enrolment CSV changes nothing."""

from __future__ import annotations

import pytest
from django.contrib.auth import get_user_model
from django.core.exceptions import ValidationError

from lms.accounts.models import Membership, Role
from lms.courses.models import Enrollment
from lms.courses.services import enrollment_bulk_from_csv

pytestmark = pytest.mark.django_db


def enrol(world, text: str | bytes):
    data = text.encode("utf-8") if isinstance(text, str) else text
    return enrollment_bulk_from_csv(course=world.a.course, organisation=world.a.organisation, data=data,
                                    by=world.a.instructor)


def test_good_and_bad_rows(world):
    report = enrol(world, "\ufeffUsername,Email,First_Name,Last_Name\n"
                          "newbie,newbie@example.com,Nora,Newbie\n"    # 2: new account
                          "student_a,,,\n"                             # 3: already enrolled
                          ",nobody@example.com,,\n"                    # 4: no username
                          "bademail,not-an-address,,\n"                # 5: bad e-mail
                          "student_b,,,\n"                             # 6: another company's student
                          "instructor_a,,,\n"                          # 7: not a student
                          "newbie,,,\n"                                # 8: twice in the file
                          "bad name!,,,\n"                             # 9: not a valid username
                          "\n"
                          "second,,Sam,Second\n")                      # 11: new account
    outcomes = {(row.line, row.username): (row.outcome, row.detail) for row in report.rows}
    assert outcomes[(2, "newbie")] == ("enrolled", "account created")
    assert outcomes[(3, "student_a")] == ("already enrolled", "")
    assert outcomes[(4, "")] == ("refused", "the username is missing")
    assert outcomes[(5, "bademail")][0] == "refused" and "not an e-mail address" in outcomes[(5, "bademail")][1]
    assert outcomes[(6, "student_b")] == ("refused", "this username belongs to an account outside Company A")
    assert outcomes[(7, "instructor_a")] == ("refused", "not a student: the account's role here is instructor")
    assert outcomes[(8, "newbie")] == ("refused", "the username is already on line 2")
    assert outcomes[(9, "bad name!")][0] == "refused" and "username" in outcomes[(9, "bad name!")][1].lower()
    assert outcomes[(11, "second")][0] == "enrolled"
    assert len(report.enrolled) == 2 and len(report.already) == 1 and len(report.refused) == 6

    User = get_user_model()
    newbie = User.objects.get(username="newbie")
    assert newbie.check_password(report.rows[0].password) and newbie.first_name == "Nora"
    assert Membership.objects.get(user=newbie).role == Role.STUDENT
    assert Membership.objects.get(user=newbie).organisation == world.a.organisation
    enrolled = set(Enrollment.objects.filter(course=world.a.course).values_list("student__username", flat=True))
    assert enrolled == {"student_a", "newbie", "second"}
    assert not Enrollment.objects.filter(course=world.a.course, student=world.b.student).exists()
    assert not User.objects.filter(username__in=["bademail", "bad name!"]).exists()


@pytest.mark.parametrize(("data", "message"), [
    (b"email\nx@example.com\n", "at least 'username'"),
    (b"username,phone\nbob,123\n", "Unknown column(s) phone"),
    ("username\nj\u00f6rg\n".encode("latin-1"), "not UTF-8"),
    (b"", "at least 'username'"),
    (b"username\n" + b"x" * 1_000_001, "larger than"),
])
def test_a_file_that_is_not_an_enrolment_csv_changes_nothing(world, data, message):
    before = (Enrollment.objects.count(), get_user_model().objects.count())
    with pytest.raises(ValidationError, match=message.replace("(", r"\(").replace(")", r"\)")):
        enrol(world, data)
    assert (Enrollment.objects.count(), get_user_model().objects.count()) == before
