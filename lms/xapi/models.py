"""The xAPI outbox: every statement SOE made, kept, and whether the LRS has it.

One :class:`XapiStatement` per statement id (unique in the database), so queueing the same
attempt twice keeps one row per statement. A row is *unsent* until the LRS accepted it
(``sent_at``), or *refused* when the LRS rejected it as invalid (``refused_at``; it stays, with the
LRS's answer in ``last_error``, and is not offered again). Rows are never
deleted by delivery: they are also what ``manage.py xapi_export`` writes.
"""

from __future__ import annotations

from django.db import models
from django.db.models import Q


class XapiStatement(models.Model):
    """One xAPI statement in the outbox.

    source       : the record it was made from, ``attempt:<id>`` or ``certificate:<id>``
    organisation : whose record it is (the station's or the holder's), for the export
    tries        : delivery passes that offered it to the LRS
    """

    statement_id = models.UUIDField(unique=True, editable=False)
    statement = models.JSONField()
    source = models.CharField(max_length=40, db_index=True)
    organisation = models.ForeignKey("accounts.Organisation", on_delete=models.SET_NULL, null=True, blank=True,
                                     related_name="+")
    created_at = models.DateTimeField(auto_now_add=True)
    sent_at = models.DateTimeField(null=True, blank=True)
    refused_at = models.DateTimeField(null=True, blank=True)
    tries = models.PositiveIntegerField(default=0)
    last_tried_at = models.DateTimeField(null=True, blank=True)
    last_error = models.TextField(blank=True)

    class Meta:
        ordering = ["created_at", "pk"]
        verbose_name = "xAPI statement"
        indexes = [models.Index(fields=["sent_at", "refused_at"], name="xapi_statement_unsent")]
        constraints = [
            models.CheckConstraint(condition=Q(sent_at__isnull=True) | Q(refused_at__isnull=True),
                                   name="xapi_statement_sent_or_refused_not_both"),
        ]

    def __str__(self) -> str:
        verb = (self.statement.get("verb") or {}).get("display", {}).get("en-US", "?")
        return f"{self.source} {verb} ({self.statement_id})"
