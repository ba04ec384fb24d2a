"""``manage.py attempts_expire``: expire launched attempts their stations never started, and
close running ones lost with their station (revoked, or silent for hours).

The pages expire them too, whenever they read attempts; a scheduler (cron, a systemd timer)
runs this so that a station is freed even while nobody opens a page.
"""

from django.core.management.base import BaseCommand

from assignments.models import LAUNCH_EXPIRY
from assignments.services import attempts_close_lost, attempts_expire


class Command(BaseCommand):
    help = (f"Expire launched attempts not started within {int(LAUNCH_EXPIRY.total_seconds() // 60)} "
            "minutes (for a scheduler; the pages do it as they read attempts).")

    def handle(self, *args, **options) -> None:
        lost = attempts_close_lost()
        count = attempts_expire()
        self.stdout.write(f"{count} launched attempt{'' if count == 1 else 's'} expired.")
        if lost:
            self.stdout.write(f"{lost} running attempt{'' if lost == 1 else 's'} closed: lost with their station.")
