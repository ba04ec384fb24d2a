"""``manage.py badges_rotate_key``: a new signing key for Open Badges; the old one stays published."""

from __future__ import annotations

from django.conf import settings
from django.core.management.base import BaseCommand

from lms.badges.issuer import verification_method_id
from lms.badges.services import badges_key_rotate


class Command(BaseCommand):
    help = ("Make a new current signing key for Open Badges and retire the current one. The retired key "
            "stays in the DID document, so credentials it signed still verify. Back up the key folder after.")

    def handle(self, *args, **options) -> None:
        key = badges_key_rotate()
        self.stdout.write(f"New signing key {verification_method_id(key)}; its private half is in "
                          f"{settings.BADGES_KEY_DIR}. Back up that folder.")
