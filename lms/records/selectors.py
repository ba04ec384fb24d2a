"""Reads of training records: which certificates a viewer may list and export, filtered.

One place decides the scope: :func:`records_organisations`. Everything else — the records
page, every export format, the export job and ``manage.py export_records`` — asks
:func:`records_for`, which never returns a certificate outside it. The rules: a company admin
sees the certificates issued in the organisations they administer, an instructor those of the
organisations they teach, a superuser (and :data:`SYSTEM`, the viewer of scheduled exports)
every one; a student none here (their own are on /certificates/). A filter naming another
organisation's id, course or person narrows within the scope and so yields nothing.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from datetime import date, timedelta
from typing import Any

from django.contrib.auth import get_user_model
from django.db.models import QuerySet
from django.utils import timezone

from lms.accounts.models import Organisation, Role
from lms.accounts.selectors import AnyUser, organisations_with_role
from lms.certification.models import Certificate, CertificateStatus
from lms.certification.selectors import status_filter
from lms.courses.models import Course
from lms.records.models import Export

EXPIRING_WITHIN_DAYS = 90


class SystemViewer:
    """The viewer of exports run from the command line (``manage.py export_records``): whoever
    may run the server's commands may read every organisation's records."""

    is_authenticated = True
    is_superuser = True

    def __repr__(self) -> str:
        return "SYSTEM"


SYSTEM = SystemViewer()
Viewer = AnyUser | SystemViewer


@dataclass(frozen=True)
class RecordFilter:
    """What a records list or export is narrowed to; an empty field narrows nothing.

    issued_from, issued_to : the first and last day of issue (inclusive, the server's dates)
    status                 : a ``CertificateStatus`` value, or "" for any
    """

    organisation_ids: tuple[int, ...] = ()
    course_id: int | None = None
    status: str = ""
    issued_from: date | None = None
    issued_to: date | None = None
    person_id: int | None = None

    def to_json(self) -> dict[str, Any]:
        return {"organisation_ids": list(self.organisation_ids), "course_id": self.course_id,
                "status": self.status, "person_id": self.person_id,
                "issued_from": self.issued_from.isoformat() if self.issued_from else None,
                "issued_to": self.issued_to.isoformat() if self.issued_to else None}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> RecordFilter:
        def day(value: str | None) -> date | None:
            return date.fromisoformat(value) if value else None

        return cls(organisation_ids=tuple(int(pk) for pk in data.get("organisation_ids") or ()),
                   course_id=data.get("course_id"), status=data.get("status") or "",
                   issued_from=day(data.get("issued_from")), issued_to=day(data.get("issued_to")),
                   person_id=data.get("person_id"))


def _sees_all(viewer: Viewer) -> bool:
    return viewer is SYSTEM or bool(viewer.is_authenticated and viewer.is_superuser)


def records_organisations(viewer: Viewer) -> QuerySet[Organisation]:
    """The organisations whose records ``viewer`` may list and export."""
    if _sees_all(viewer):
        return Organisation.objects.all()
    return organisations_with_role(viewer, Role.INSTRUCTOR, Role.COMPANY_ADMIN)


def records_viewable_by(viewer: Viewer) -> bool:
    """Whether ``viewer`` has a records page at all (instructors, company admins, superusers)."""
    return _sees_all(viewer) or records_organisations(viewer).exists()


def _in_scope(viewer: Viewer) -> QuerySet[Certificate]:
    if _sees_all(viewer):
        return Certificate.objects.all()
    return Certificate.objects.filter(organisation__in=records_organisations(viewer))


def records_for(viewer: Viewer, record_filter: RecordFilter, *, today: date | None = None
                ) -> QuerySet[Certificate]:
    """The certificates ``viewer`` may see that ``record_filter`` keeps, by organisation,
    holder's name and course, with their holder, organisation and course loaded."""
    today = today or timezone.localdate()
    queryset = _in_scope(viewer)
    if record_filter.organisation_ids:
        queryset = queryset.filter(organisation_id__in=record_filter.organisation_ids)
    if record_filter.course_id is not None:
        queryset = queryset.filter(course_id=record_filter.course_id)
    if record_filter.person_id is not None:
        queryset = queryset.filter(holder_id=record_filter.person_id)
    if record_filter.status:
        queryset = queryset.filter(status_filter(CertificateStatus(record_filter.status), today))
    if record_filter.issued_from is not None:
        queryset = queryset.filter(issued_at__date__gte=record_filter.issued_from)
    if record_filter.issued_to is not None:
        queryset = queryset.filter(issued_at__date__lte=record_filter.issued_to)
    return (queryset.select_related("holder", "organisation", "course")
            .order_by("organisation__name", "holder__last_name", "holder__first_name", "holder__username",
                      "course_title", "-issued_at", "pk"))


def records_expiring(viewer: Viewer, record_filter: RecordFilter, *, within_days: int = EXPIRING_WITHIN_DAYS,
                     today: date | None = None) -> QuerySet[Certificate]:
    """The valid certificates among ``records_for(viewer, record_filter)`` (whatever status it
    asks for) whose last valid day is within ``within_days`` from ``today``, soonest first."""
    today = today or timezone.localdate()
    valid = dataclasses.replace(record_filter, status=CertificateStatus.VALID.value)
    return (records_for(viewer, valid, today=today)
            .filter(valid_until__lte=today + timedelta(days=within_days)).order_by("valid_until", "pk"))


def records_courses(viewer: Viewer) -> QuerySet[Course]:
    """The courses of the certificates ``viewer`` may see: the filter's course choices."""
    return Course.objects.filter(pk__in=_in_scope(viewer).values("course_id")).order_by("title", "pk")


def records_people(viewer: Viewer) -> QuerySet:
    """The holders of the certificates ``viewer`` may see: the filter's person choices."""
    return (get_user_model().objects.filter(pk__in=_in_scope(viewer).values("holder_id"))
            .order_by("last_name", "first_name", "username"))


def exports_of(user: AnyUser) -> QuerySet[Export]:
    """The exports ``user`` asked for, newest first (nobody sees another's)."""
    if not user.is_authenticated:
        return Export.objects.none()
    return Export.objects.filter(requested_by=user)


def export_for_requester(user: AnyUser, export_id: int) -> Export | None:
    """The export ``export_id`` if ``user`` asked for it; None for every other, as for none."""
    return exports_of(user).filter(pk=export_id).first()
