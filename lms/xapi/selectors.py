"""Reading the xAPI outbox: what is still to send, and what an export holds."""

from __future__ import annotations

from django.db.models import QuerySet

from lms.accounts.models import Organisation
from lms.xapi.models import XapiStatement


def xapi_statements_unsent() -> QuerySet[XapiStatement]:
    """The statements the LRS has not accepted yet, oldest first (refused ones left out)."""
    return XapiStatement.objects.filter(sent_at__isnull=True, refused_at__isnull=True).order_by("pk")


def xapi_statements_for_export(*, organisation: Organisation | None = None) -> QuerySet[XapiStatement]:
    """Every statement kept, oldest first; only ``organisation``'s when given."""
    statements = XapiStatement.objects.order_by("pk")
    if organisation is not None:
        statements = statements.filter(organisation=organisation)
    return statements
