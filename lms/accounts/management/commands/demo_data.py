"""``manage.py demo_data``: create the demo accounts (idempotent) and print the logins."""

from django.contrib.auth import get_user_model
from django.core.management.base import BaseCommand
from django.db import transaction

DEMO_ADMIN = ("admin", "soe-demo-admin")


class Command(BaseCommand):
    help = "Create the demo data used by the README's run command and print the logins."

    @transaction.atomic
    def handle(self, *args, **options) -> None:
        User = get_user_model()
        username, password = DEMO_ADMIN
        user, created = User.objects.get_or_create(
            username=username, defaults={"is_staff": True, "is_superuser": True}
        )
        if created:
            user.set_password(password)
            user.save()
        self.stdout.write("Demo logins:")
        self.stdout.write(f"  administrator  {username} / {password}")
