"""``manage.py records_prune``: delete the records exports older than seven days, and their files."""

from __future__ import annotations

from django.core.management.base import BaseCommand

from lms.records.services import exports_prune


class Command(BaseCommand):
    help = "Delete the records exports (and their files) asked for more than seven days ago."

    def handle(self, *args, **options) -> None:
        count = exports_prune()
        self.stdout.write(f"{count} export{'s' if count != 1 else ''} deleted.")
