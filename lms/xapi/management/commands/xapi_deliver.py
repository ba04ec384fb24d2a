"""``manage.py xapi_deliver``: send the unsent xAPI statements to the configured LRS now."""

from __future__ import annotations

from django.core.management.base import BaseCommand, CommandError

from lms.xapi.services import XapiDeliveryError, xapi_deliver


class Command(BaseCommand):
    help = "Send the unsent xAPI statements to the configured LRS now (docs/xapi.md)."

    def handle(self, *args, **options) -> None:
        try:
            delivery = xapi_deliver()
        except (ValueError, XapiDeliveryError) as error:
            raise CommandError(str(error)) from error
        self.stdout.write(f"Sent {delivery.sent}, refused {delivery.refused}, unsent {delivery.unsent}.")
