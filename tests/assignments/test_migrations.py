"""Migration 0002 closes the attempts that piled up before one open attempt per student and per
station became the rule, so that its constraints go on over existing data."""

from __future__ import annotations

from datetime import timedelta

import pytest
from django.db import connection
from django.db.migrations.executor import MigrationExecutor
from django.utils import timezone

from tests.lms.factories import two_companies

BEFORE = [("assignments", "0001_initial")]
AFTER = [("assignments", "0002_attempt_open_limits_and_expiry")]


@pytest.mark.django_db(transaction=True)
def test_piled_up_attempts_are_closed_before_the_constraints_go_on(settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path / "media"
    world = two_companies()
    executor = MigrationExecutor(connection)
    executor.migrate(BEFORE)
    old = executor.loader.project_state(BEFORE).apps
    Attempt = old.get_model("assignments", "Attempt")
    version_id = Attempt.objects.get(pk=world.a.attempt.pk).version_id
    now = timezone.now()
    piled = [Attempt.objects.create(student_id=world.a.student.pk, version_id=version_id,
                                    station_id=world.a.station.pk, status="launched") for _ in range(20)]
    stale = Attempt.objects.create(student_id=world.b.student.pk, version_id=version_id,
                                   station_id=world.b.station.pk, status="launched")
    Attempt.objects.filter(pk=stale.pk).update(launched_at=now - timedelta(hours=2))

    executor = MigrationExecutor(connection)
    try:
        executor.migrate(AFTER)
        new = executor.loader.project_state(AFTER).apps.get_model("assignments", "Attempt")
        statuses = dict(new.objects.filter(pk__in=[a.pk for a in piled]).values_list("pk", "status"))
        assert statuses.pop(piled[-1].pk) == "launched"                     # the newest stays open
        assert set(statuses.values()) == {"cancelled"}
        assert "one open attempt per student and per station" in new.objects.get(pk=piled[0].pk).note
        assert new.objects.get(pk=stale.pk).status == "expired"
    finally:
        # Leave the schema as the other tests expect it, with any later migrations applied.
        executor = MigrationExecutor(connection)
        executor.migrate(executor.loader.graph.leaf_nodes())
