"""Jobs in the admin: what ran, how far it got, why it failed; failed ones can be tried again.

Jobs hold no organisation's data beyond a subject's id, so this is a plain admin that Django's
model permissions open: superusers, and staff given "view job" (instructors are staff without
model permissions: it is closed to them). Nobody adds or edits a job here; "Retry failed jobs"
needs the change permission.

django-tasks-db's own admin of its task rows is taken off: the job list is the one to read,
and its rows are the queue's plumbing (lms/jobs/tasks.py).
"""

from __future__ import annotations

from django.contrib import admin, messages
from django.db.models import QuerySet
from django.http import HttpRequest
from django_tasks_db.models import DBTaskResult

from lms.jobs import services
from lms.jobs.models import Job

admin.site.unregister(DBTaskResult)


@admin.register(Job)
class JobAdmin(admin.ModelAdmin):
    list_display = ["kind", "subject", "status", "tries", "progress_percent", "error", "updated_at"]
    list_filter = ["kind", "status"]
    search_fields = ["subject"]
    actions = ["retry_failed"]
    fields = ["kind", "subject", "status", "tries", "max_tries", "again", "progress", "progress_text",
              "error", "error_detail", "outcome", "worker", "lease_until", "run_after", "created_at",
              "started_at", "finished_at", "updated_at", "task_id"]
    readonly_fields = fields

    @admin.display(description="progress", ordering="progress")
    def progress_percent(self, job: Job) -> str:
        return f"{job.progress:.0%}"

    def has_add_permission(self, request: HttpRequest) -> bool:
        return False

    @admin.action(description="Retry failed jobs", permissions=["change"])
    def retry_failed(self, request: HttpRequest, queryset: QuerySet[Job]) -> None:
        retried = skipped = 0
        for job in queryset:
            try:
                services.job_retry(job=job)
                retried += 1
            except ValueError:  # it had not failed (or no longer has: retried meanwhile)
                skipped += 1
        self.message_user(request, f"{retried} failed job(s) queued again."
                          + (f" {skipped} that had not failed left as they are." if skipped else ""),
                          messages.SUCCESS if retried else messages.WARNING)
