"""Two completion checks at the same moment issue one certificate (PostgreSQL).

Both checks find the course complete and no certificate, and both insert; the partial unique
constraint on the one current certificate per holder and course lets one insert in, and the
other check returns that certificate. SQLite cannot run this race: it lets one writing
transaction in at a time, so the second check begins only after the first has committed.
"""

from __future__ import annotations

import threading

import pytest
from django.db import connection, connections

from lms.certification import services
from lms.certification.models import Certificate
from lms.certification.services import certificate_issue_if_complete
from tests.lms.certification_helpers import complete
from tests.lms.factories import two_companies

pytestmark = [
    pytest.mark.django_db(transaction=True),
    pytest.mark.skipif(connection.vendor != "postgresql",
                       reason="SQLite serialises writing transactions: two checks cannot overlap there"),
]


def test_two_checks_at_the_same_moment_issue_one_certificate(settings, tmp_path, monkeypatch):
    settings.MEDIA_ROOT = tmp_path / "media"
    # (The results below queue course checks as jobs; no worker runs them here: the two checks
    # below are the only ones.)
    world = two_companies()
    complete(world.a)
    assert not Certificate.objects.exists()
    # The worst moment, every time: each check has looked for a current certificate (and found
    # none) before either inserts.
    looked = threading.Barrier(2, timeout=30)
    first_look = threading.local()
    real_lookup = services.current_certificate

    def lookup_then_wait_for_the_other(student, course):
        found = real_lookup(student, course)
        if not getattr(first_look, "done", False):
            first_look.done = True
            looked.wait()
        return found

    monkeypatch.setattr(services, "current_certificate", lookup_then_wait_for_the_other)
    answers: list = []
    errors: list = []

    def check() -> None:
        try:
            answers.append(certificate_issue_if_complete(student=world.a.student, course=world.a.course))
        except Exception as error:  # reported below, on the test's thread
            errors.append(error)
        finally:
            connections.close_all()

    threads = [threading.Thread(target=check) for _ in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=60)
    assert errors == []
    assert len(answers) == 2 and None not in answers
    assert Certificate.objects.filter(holder=world.a.student).count() == 1
    assert answers[0].pk == answers[1].pk == Certificate.objects.get().pk
