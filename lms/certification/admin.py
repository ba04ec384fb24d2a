"""Certificates in the admin: a read-only record, scoped like the certificate pages.

Instructors see the certificates issued in the organisations they teach (superusers all);
nobody adds, changes or deletes one here. Revoking and renewing are done on the certificate's
page (``/certificates/<code>/``), which asks for the reason and keeps who and when.
"""

from __future__ import annotations

from django.contrib import admin
from django.db.models import Model, QuerySet
from django.http import HttpRequest
from django.urls import reverse
from django.utils.html import format_html

from lms.accounts.scoped_admin import ScopedAdmin
from lms.certification import selectors
from lms.certification.models import Certificate
from lms.certification.wording import status_words


@admin.register(Certificate)
class CertificateAdmin(ScopedAdmin):
    list_display = ["code", "holder", "course_title", "organisation", "issued_at", "valid_until", "state"]
    list_filter = ["organisation", "course"]
    search_fields = ["code", "holder__username", "holder__last_name", "course_title"]
    date_hierarchy = "issued_at"
    fields = ["code", "page", "holder", "organisation", "course", "course_title", "course_version", "issued_at",
              "valid_until", "state", "passed", "revoked_at", "revoked_by", "revoke_reason", "superseded_at",
              "superseded_by", "created_at"]
    readonly_fields = fields

    @admin.display(description="status")
    def state(self, certificate: Certificate) -> str:
        return status_words(certificate)

    @admin.display(description="page")
    def page(self, certificate: Certificate) -> str:
        return format_html('<a href="{}">Revoke or renew on its page</a>',
                           reverse("certification:detail", args=[certificate.code]))

    def visible(self, request: HttpRequest) -> QuerySet:
        return selectors.certificates_managed_by(request.user)

    def editable(self, request: HttpRequest) -> QuerySet:
        return Certificate.objects.none()

    def has_add_permission(self, request: HttpRequest) -> bool:
        return False

    def has_delete_permission(self, request: HttpRequest, obj: Model | None = None) -> bool:
        return False
