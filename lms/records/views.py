"""The records page, its exports and the download of an export made by a job.

For instructors and company admins (and superusers): anyone else who is logged in gets 403.
The filter is a GET form whose choices are the viewer's own (:mod:`lms.records.forms`); an id
outside them is a 400 with the form's error and no rows. Exports are asked for with POST (they
may start a job) and carry the same filter: up to ``RECORDS_EXPORT_INLINE_MAX`` certificates
stream back at once, more become a job whose file only its requester can download.
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Iterable

from asgiref.sync import sync_to_async
from django.conf import settings
from django.contrib import messages
from django.contrib.auth.decorators import login_required
from django.core.exceptions import PermissionDenied
from django.core.handlers.asgi import ASGIRequest
from django.core.paginator import Paginator
from django.http import FileResponse, Http404, HttpRequest, HttpResponse, StreamingHttpResponse
from django.shortcuts import redirect, render
from django.urls import reverse
from django.utils.http import urlencode
from django.utils.translation import gettext as _
from django.views.decorators.http import require_GET, require_POST

from lms.jobs.models import Job
from lms.records import selectors
from lms.records.exports import FORMATS, export_chunks
from lms.records.forms import FILTER_FIELDS, ExportForm, RecordFilterForm
from lms.records.models import ExportFormat
from lms.records.selectors import RecordFilter, records_expiring, records_for
from lms.records.services import JOB_KIND, export_filename, export_request

PAGE_SIZE = 50
EXPORTS_LISTED = 20


def _viewer_or_refused(request: HttpRequest):
    if not selectors.records_viewable_by(request.user):
        raise PermissionDenied("The records page is for instructors and company admins.")
    return request.user


def _filter_query(form: RecordFilterForm) -> list[tuple[str, str]]:
    """The filter's fields as submitted, to carry into pagination links and export buttons."""
    return [(name, form.data.get(name)) for name in FILTER_FIELDS if form.data.get(name)]


@login_required
@require_GET
def records_page(request: HttpRequest) -> HttpResponse:
    """The records: the filter, the expiring list, the table, the exports."""
    viewer = _viewer_or_refused(request)
    form = RecordFilterForm(viewer, request.GET)
    exports = list(selectors.exports_of(viewer)[:EXPORTS_LISTED])
    jobs = {job.subject: job for job in Job.objects.filter(kind=JOB_KIND, subject__in=[e.subject for e in exports])}
    context = {"form": form, "exports": [(export, [jobs[export.subject]] if export.subject in jobs else [])
                           for export in exports],
               "exports_active": any(job.active for job in jobs.values()),
               "formats": ExportFormat.choices, "inline_max": settings.RECORDS_EXPORT_INLINE_MAX}
    if not form.is_valid():
        return render(request, "records/records.html", context, status=400)
    record_filter = form.record_filter()
    query = _filter_query(form)
    context.update(
        page=Paginator(records_for(viewer, record_filter), PAGE_SIZE).get_page(request.GET.get("page")),
        expiring=records_expiring(viewer, record_filter)[:PAGE_SIZE],
        filter_query=query, page_query=urlencode(query),
    )
    return render(request, "records/records.html", context)


def _verify_url_for(request: HttpRequest):
    def verify_url(certificate) -> str:
        return request.build_absolute_uri(reverse("certification:verify_code", args=[certificate.code]))

    return verify_url


async def _async_chunks(chunks: Iterable[bytes]) -> AsyncIterator[bytes]:
    """The chunks, each made in the sync thread (they read the database). Under ASGI a sync
    iterator would be read whole into memory before the first byte is sent."""
    iterator, end = iter(chunks), object()
    pull = sync_to_async(next, thread_sensitive=True)
    while (chunk := await pull(iterator, end)) is not end:
        yield chunk


@login_required
@require_POST
def records_export(request: HttpRequest) -> HttpResponse:
    """The export of what the filter shows, in the format asked for: streamed, or as a job."""
    viewer = _viewer_or_refused(request)
    form = ExportForm(viewer, request.POST)
    if not form.is_valid():
        errors = "; ".join(f"{name}: {' '.join(messages_)}" for name, messages_ in form.errors.items())
        return HttpResponse(f"The export's filter is not valid: {errors}", status=400, content_type="text/plain")
    record_filter: RecordFilter = form.record_filter()
    export_format = form.cleaned_data["format"]
    include_reports = form.cleaned_data["include_reports"]
    queryset = records_for(viewer, record_filter)
    back = reverse("records:page") + (f"?{urlencode(_filter_query(form))}" if _filter_query(form) else "")
    if queryset.count() > settings.RECORDS_EXPORT_INLINE_MAX:
        export = export_request(requested_by=viewer, record_filter=record_filter, export_format=export_format,
                                include_reports=include_reports)
        messages.success(request, _("The export %(file)s is being made; it will be listed below "
                                    "with a download link when it is ready.") % {"file": export.filename})
        return redirect(back + "#exports")
    chunks = export_chunks(export_format, queryset, include_reports=include_reports,
                           verify_url_for=_verify_url_for(request))
    response = StreamingHttpResponse(_async_chunks(chunks) if isinstance(request, ASGIRequest) else chunks,
                                     content_type=FORMATS[export_format].content_type)
    filename = export_filename(viewer, record_filter, export_format)
    response["Content-Disposition"] = f'attachment; filename="{filename}"'
    return response


@login_required
@require_GET
def export_download(request: HttpRequest, export_id: int) -> HttpResponse:
    """An export's file, for the one who asked for it (404 for anyone else, and until it is ready)."""
    export = selectors.export_for_requester(request.user, export_id)
    if export is None or not export.ready:
        raise Http404("No such export among yours, or it is not ready yet.")
    return FileResponse(export.file.open("rb"), as_attachment=True, filename=export.filename,
                        content_type=FORMATS[export.format].content_type)
