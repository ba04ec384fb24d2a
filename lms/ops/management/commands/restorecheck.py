"""``manage.py restorecheck``: check that a restored backup is whole (docs/deploy.md).

Run on the restored database and data folder (``deploy/restore-drill.sh`` does): the database
is PostgreSQL with every migration applied, every file a record names is under MEDIA_ROOT, and
the current badge signing key's private half is in BADGES_KEY_DIR. One line per check; exit
status 1 when any failed.
"""

from __future__ import annotations

from django.core.management.base import BaseCommand, CommandError

from lms.ops.checks import restore_findings


class Command(BaseCommand):
    help = "Check a restored backup: database migrated, every recorded file present, badge key present."

    def handle(self, *args, **options) -> None:
        failures = 0
        for finding in restore_findings():
            failures += not finding.ok
            self.stdout.write(finding.line())
        if failures:
            raise CommandError(f"restorecheck: {failures} check(s) failed", returncode=1)
        self.stdout.write("restorecheck: the restored backup is whole")
