"""``manage.py demo_data``: create the demo data (idempotent) and print the logins.

One company with an instructor, a company admin, three students and a station; the built-in
course "Shotcrete nozzleman — basic", with the three students enrolled. Running it again
changes nothing except the station's key, which is stored hashed and so is issued anew each
time to be printed; ``--station-key-file FILE`` also writes it into FILE (readable by its owner
only) for the demo station program that ``scripts/run.sh`` starts.
"""

import os
from pathlib import Path

from django.contrib.auth import get_user_model
from django.core.management.base import BaseCommand
from django.db import transaction

from lms.accounts.models import Organisation, Role
from lms.accounts.services import membership_grant, organisation_create, user_create
from lms.courses.services import builtin_course_install, enrollment_create
from lms.stations.models import Station
from lms.stations.services import station_key_rotate, station_register

DEMO_ADMIN = ("admin", "soe-demo-admin")
COMPANY = "Demo Tunnelling Ltd"
PEOPLE = (
    # username, password, role, first name, last name
    ("instructor", "soe-demo-instructor", Role.INSTRUCTOR, "Ingrid", "Berg"),
    ("company", "soe-demo-company", Role.COMPANY_ADMIN, "Carl", "Mendes"),
    ("student1", "soe-demo-student1", Role.STUDENT, "Ana", "Silva"),
    ("student2", "soe-demo-student2", Role.STUDENT, "Ben", "Okafor"),
    ("student3", "soe-demo-student3", Role.STUDENT, "Chen", "Li"),
)
STATION = "Training bay 1"


class Command(BaseCommand):
    help = "Create the demo data used by the README's run command and print the logins."

    def add_arguments(self, parser) -> None:
        parser.add_argument("--station-key-file", type=Path, metavar="FILE",
                            help="also write the demo station's new key into FILE (mode 600)")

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

        company = Organisation.objects.filter(name=COMPANY).first() or organisation_create(name=COMPANY)
        course = builtin_course_install()
        for login, secret, role, first, last in PEOPLE:
            person = User.objects.filter(username=login).first()
            if person is None:
                person = user_create(username=login, organisation=company, role=role, password=secret,
                                     first_name=first, last_name=last)
            else:
                membership_grant(user=person, organisation=company, role=role)
            if role == Role.STUDENT:
                enrollment_create(course=course, student=person)
        station = Station.objects.filter(organisation=company, name=STATION).first()
        if station is None:
            station, key = station_register(name=STATION, organisation=company)
        else:
            key = station_key_rotate(station=station)

        self.stdout.write("Demo logins:")
        self.stdout.write(f"  administrator  {username} / {password}")
        for login, secret, role, _, _ in PEOPLE:
            self.stdout.write(f"  {role.label.lower():13s}  {login} / {secret}")
        self.stdout.write(f"Company: {COMPANY}; course: {course.title} ({course.items.count()} assignments)")
        key_file = options.get("station_key_file")
        if key_file is not None:
            key_file.parent.mkdir(parents=True, exist_ok=True)
            descriptor = os.open(key_file, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            with os.fdopen(descriptor, "w") as handle:
                handle.write(key + "\n")
            os.chmod(key_file, 0o600)
            self.stdout.write(f"Station {STATION!r}: a new key is in {key_file}")
        else:
            self.stdout.write(f"Station {STATION!r} key (new on every run): {key}")
