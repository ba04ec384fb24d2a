"""At most one open attempt per student and per station, and launched attempts that expire.

Before the one-open-attempt constraints go on, the attempts that would break them are closed:
launched attempts older than the launch expiry expire, and of the open attempts left only the
newest of each student and of each station stays open; the others are cancelled, saying why.
"""

from datetime import timedelta

import django.db.models.deletion
from django.conf import settings
from django.db import migrations, models
from django.utils import timezone

# The launch expiry when this migration was written (assignments.models.LAUNCH_EXPIRY); a
# migration keeps its own copy so that changing the constant later does not change history.
LAUNCH_EXPIRY = timedelta(minutes=15)
OPEN = ("launched", "running")


def close_surplus_open_attempts(apps, schema_editor) -> None:
    Attempt = apps.get_model("assignments", "Attempt")
    now = timezone.now()
    Attempt.objects.filter(status="launched", launched_at__lt=now - LAUNCH_EXPIRY).update(
        status="expired", closed_at=now,
        note=f"Not started at the station within {LAUNCH_EXPIRY.seconds // 60} minutes of its launch.")
    for holder in ("student_id", "station_id"):
        kept: set[int] = set()
        for attempt in Attempt.objects.filter(status__in=OPEN).order_by("-launched_at", "-pk"):
            key = getattr(attempt, holder)
            if key is None:
                continue
            if key not in kept:
                kept.add(key)
                continue
            attempt.status = "cancelled"
            attempt.closed_at = now
            attempt.note = ("Cancelled when one open attempt per student and per station became the rule: "
                            "a later attempt was open.")
            attempt.save(update_fields=["status", "closed_at", "note"])


class Migration(migrations.Migration):

    dependencies = [
        ('assignments', '0001_initial'),
        ('stations', '0001_initial'),
        migrations.swappable_dependency(settings.AUTH_USER_MODEL),
    ]

    operations = [
        migrations.RemoveConstraint(
            model_name='attempt',
            name='attempt_status_known',
        ),
        migrations.AddField(
            model_name='attempt',
            name='cancelled_by',
            field=models.ForeignKey(blank=True, null=True, on_delete=django.db.models.deletion.PROTECT, related_name='+', to=settings.AUTH_USER_MODEL),
        ),
        migrations.AddField(
            model_name='attempt',
            name='closed_at',
            field=models.DateTimeField(blank=True, help_text='When it was cancelled or expired.', null=True),
        ),
        migrations.AlterField(
            model_name='attempt',
            name='note',
            field=models.TextField(blank=True, help_text='Why it was rejected, cancelled or expired.'),
        ),
        migrations.AlterField(
            model_name='attempt',
            name='status',
            field=models.CharField(choices=[('launched', 'Launched'), ('running', 'Running'), ('finished', 'Finished, awaiting verification'), ('verified', 'Verified'), ('rejected', 'Rejected'), ('cancelled', 'Cancelled'), ('expired', 'Expired (never started)')], default='launched', max_length=10),
        ),
        migrations.AddIndex(
            model_name='attempt',
            index=models.Index(fields=['status', 'launched_at'], name='attempt_status_launched'),
        ),
        migrations.AddConstraint(
            model_name='attempt',
            constraint=models.CheckConstraint(condition=models.Q(('status__in', ['launched', 'running', 'finished', 'verified', 'rejected', 'cancelled', 'expired'])), name='attempt_status_known'),
        ),
        migrations.AddConstraint(
            model_name='attempt',
            constraint=models.CheckConstraint(condition=models.Q(('closed_at__isnull', True), models.Q(('status__in', ['cancelled', 'expired']), ('closed_at__gte', models.F('launched_at'))), _connector='OR'), name='attempt_closed_only_when_cancelled_or_expired'),
        ),
        migrations.AddConstraint(
            model_name='attempt',
            constraint=models.CheckConstraint(condition=models.Q(('cancelled_by__isnull', True), ('status', 'cancelled'), _connector='OR'), name='attempt_cancelled_by_only_when_cancelled'),
        ),
        migrations.RunPython(close_surplus_open_attempts, migrations.RunPython.noop),
        migrations.AddConstraint(
            model_name='attempt',
            constraint=models.UniqueConstraint(condition=models.Q(('status__in', ('launched', 'running'))), fields=('student',), name='attempt_one_open_per_student'),
        ),
        migrations.AddConstraint(
            model_name='attempt',
            constraint=models.UniqueConstraint(condition=models.Q(('status__in', ('launched', 'running'))), fields=('station',), name='attempt_one_open_per_station'),
        ),
    ]
