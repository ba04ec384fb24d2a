"""The certification job: check a student's courses for completion and issue what is earned.

``certification.check`` with subject ``student:<id>`` runs
:func:`lms.certification.services.certificates_check_for`. It is idempotent: a second run finds
the certificates already held and issues nothing, so a retried or repeated job is harmless.
"""

from __future__ import annotations

from django.contrib.auth import get_user_model
from django.utils.translation import gettext_lazy

from lms.certification.services import certificates_check_for
from lms.jobs.registry import JobContext, JobFailed, job_kind

SUBJECT_PREFIX = "student:"


@job_kind("certification.check", title=gettext_lazy("Check course completion"))
def certification_check(context: JobContext) -> dict | None:
    """Issue the certificates the student named by ``context.subject`` has earned; returns
    ``{"issued": [code, ...]}`` (empty when nothing new was complete)."""
    subject = context.subject or ""
    identifier = subject.removeprefix(SUBJECT_PREFIX)
    if not subject.startswith(SUBJECT_PREFIX) or not identifier.isdigit():
        raise JobFailed(f"The subject must be {SUBJECT_PREFIX}<id>, not {subject!r}.")
    student = get_user_model().objects.filter(pk=int(identifier)).first()
    if student is None:
        raise JobFailed(f"There is no user {identifier}.")
    return {"issued": [certificate.code for certificate in certificates_check_for(student=student)]}
