"""The export job: ``records.export`` with subject ``export:<id>`` writes that export's file.

It is idempotent: an export already written is left as it is, so a repeated run is harmless.
"""

from __future__ import annotations

from django.utils.translation import gettext_lazy

from lms.jobs.registry import JobContext, JobFailed, job_kind
from lms.records.models import Export
from lms.records.services import JOB_KIND, export_make

SUBJECT_PREFIX = "export:"


@job_kind(JOB_KIND, title=gettext_lazy("Records export"))
def records_export(context: JobContext) -> dict | None:
    """Write the export named by ``context.subject``; returns ``{"rows": n}``."""
    identifier = context.subject.removeprefix(SUBJECT_PREFIX)
    if not context.subject.startswith(SUBJECT_PREFIX) or not identifier.isdigit():
        raise JobFailed(f"The subject must be {SUBJECT_PREFIX}<id>, not {context.subject!r}.")
    export = Export.objects.select_related("requested_by").filter(pk=int(identifier)).first()
    if export is None:
        raise JobFailed(f"There is no export {identifier} (it may have been deleted).")

    def progress(done: int, total: int) -> None:
        context.progress(done / total if total else 1.0, f"{done} of {total} certificates")

    export = export_make(export=export, progress=progress)
    return {"rows": export.rows}
