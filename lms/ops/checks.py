"""The checks of a deployment (``manage.py deploycheck``, docs/deploy.md): settings, the
database, Redis, the job workers, the static files and Django's own ``check --deploy``.

Each check yields :class:`Finding`\\ s, one per thing found wrong (or one saying all is well);
a finding that is not ``ok`` says what to do about it.
"""

from __future__ import annotations

import hashlib
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlsplit

from asgiref.sync import async_to_sync
from django.apps import apps
from django.conf import settings
from django.contrib.staticfiles.finders import get_finders
from django.core import checks as django_checks
from django.core.exceptions import ImproperlyConfigured
from django.core.files.storage import default_storage
from django.db import DatabaseError, connection, models
from django.db.migrations.executor import MigrationExecutor
from django.utils import timezone

from lms.badges.models import SigningKey
from lms.badges.services import signing_key_private
from lms.health import channel_layer_check
from lms.jobs.jobs import PING
from lms.jobs.models import Job, JobStatus
from lms.jobs.services import job_enqueue

#: the job the worker check asks for, again on every run (one row in the jobs list)
WORKER_CHECK_SUBJECT = "deploycheck"
#: what collectstatic leaves out (its default ignore patterns)
STATIC_IGNORE_PATTERNS = ["CVS", ".*", "*~"]


@dataclass(frozen=True)
class Finding:
    area: str
    ok: bool
    message: str

    def line(self) -> str:
        return f"{'ok  ' if self.ok else 'FAIL'} {self.area}: {self.message}"


def check_settings() -> Iterator[Finding]:
    """DEBUG off, the host names set, and the origins and public address on HTTPS."""
    area = "settings"
    bad = 0
    if settings.DEBUG:
        bad += 1
        yield Finding(area, False, "DEBUG is on: set DEBUG=0 (it shows tracebacks and settings to visitors)")
    if not settings.ALLOWED_HOSTS or "*" in settings.ALLOWED_HOSTS:
        bad += 1
        yield Finding(area, False, f"ALLOWED_HOSTS is {','.join(settings.ALLOWED_HOSTS) or 'empty'}: "
                                   "set it to the host name people reach SOE at")
    plain = [origin for origin in settings.CSRF_TRUSTED_ORIGINS if not origin.startswith("https://")]
    if not settings.CSRF_TRUSTED_ORIGINS or plain:
        bad += 1
        yield Finding(area, False, "CSRF_TRUSTED_ORIGINS must list the site's https:// origin "
                                   f"(it is {','.join(settings.CSRF_TRUSTED_ORIGINS) or 'empty'})")
    public = urlsplit(settings.SOE_PUBLIC_URL)
    if public.scheme != "https" or public.hostname not in settings.ALLOWED_HOSTS:
        bad += 1
        yield Finding(area, False, f"SOE_PUBLIC_URL is {settings.SOE_PUBLIC_URL}: set it to https://<a host of "
                                   "ALLOWED_HOSTS> (it names the badge issuer and starts the links of exports)")
    media = Path(settings.MEDIA_ROOT)
    media.mkdir(parents=True, exist_ok=True)
    if not os.access(media, os.W_OK):
        bad += 1
        yield Finding(area, False, f"{media} (uploaded logs and fields) is not writable by this user")
    if not bad:
        yield Finding(area, True, f"production settings for {', '.join(settings.ALLOWED_HOSTS)}")


def check_database() -> Iterator[Finding]:
    """PostgreSQL, answering, with every migration applied."""
    area = "database"
    if connection.vendor != "postgresql":
        yield Finding(area, False, f"the database is {connection.vendor}, which serves one process only: "
                                   "set DATABASE_URL=postgres://...")
        return
    try:
        with connection.cursor() as cursor:
            cursor.execute("SELECT 1")
        executor = MigrationExecutor(connection)
        plan = executor.migration_plan(executor.loader.graph.leaf_nodes())
    except DatabaseError as error:
        yield Finding(area, False, f"PostgreSQL does not answer ({str(error).strip().splitlines()[0]}): "
                                   "check DATABASE_URL and that the server runs")
        return
    if plan:
        first = plan[0][0]
        yield Finding(area, False, f"{len(plan)} migration(s) not applied (first {first.app_label}."
                                   f"{first.name}): run manage.py migrate")
        return
    yield Finding(area, True, f"PostgreSQL {connection.settings_dict['NAME']}, every migration applied")


def check_redis() -> Iterator[Finding]:
    """The Redis channel layer, a message sent and received back."""
    area = "redis"
    if not os.environ.get("REDIS_URL"):
        yield Finding(area, False, "REDIS_URL is not set: the in-memory channel layer links no two processes, "
                                   "so live frames would not reach pages served by another daphne")
        return
    result = async_to_sync(channel_layer_check)()
    if not result["ok"]:
        yield Finding(area, False, f"the channel layer does not answer ({result.get('error', 'no reply')}): "
                                   "check REDIS_URL and that Redis runs")
        return
    yield Finding(area, True, "the channel layer carried a message")


def check_workers(timeout_s: float) -> Iterator[Finding]:
    """A job worker runs: the check's ping job is queued and done within ``timeout_s``."""
    area = "workers"
    started = timezone.now()
    try:
        job = job_enqueue(kind=PING, subject=WORKER_CHECK_SUBJECT, again=True)
        deadline = time.monotonic() + timeout_s
        while True:
            job.refresh_from_db()
            if job.status == JobStatus.DONE and job.finished_at and job.finished_at >= started:
                worker = (job.outcome or {}).get("worker", "a worker")
                yield Finding(area, True, f"{worker} ran a job in {(job.finished_at - started).total_seconds():.1f} s")
                return
            if job.status == JobStatus.FAILED:
                yield Finding(area, False, f"the worker check job failed: {job.error}")
                return
            if time.monotonic() > deadline:
                yield Finding(area, False, f"no job worker ran the check job within {timeout_s:g} s: start one "
                                           "(systemctl start soe-worker@1) and look at its log")
                return
            time.sleep(0.2)
    except (DatabaseError, Job.DoesNotExist) as error:
        yield Finding(area, False, f"could not queue the check job ({error})")


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def check_static() -> Iterator[Finding]:
    """Every static file collected under STATIC_ROOT, as it is in the checkout."""
    area = "static"
    root = Path(settings.STATIC_ROOT)
    stale: list[str] = []
    count = 0
    for finder in get_finders():
        for name, storage in finder.list(STATIC_IGNORE_PATTERNS):
            prefix = getattr(storage, "prefix", None) or ""
            relative = f"{prefix}/{name}" if prefix else name
            count += 1
            collected = root / relative
            if not collected.is_file() or _digest(collected) != _digest(Path(storage.path(name))):
                stale.append(relative)
    if stale:
        yield Finding(area, False, f"{len(stale)} of {count} static files missing or out of date under {root} "
                                   f"(first {stale[0]}): run manage.py collectstatic --no-input")
        return
    yield Finding(area, True, f"{count} files collected under {root}")


def check_deploy() -> Iterator[Finding]:
    """Django's deployment checks (``manage.py check --deploy``): every warning and error."""
    area = "check --deploy"
    messages = [m for m in django_checks.run_checks(include_deployment_checks=True)
                if m.level >= django_checks.WARNING and not m.is_silenced()]
    for message in messages:
        yield Finding(area, False, f"{message.id}: {message.msg}")
    if not messages:
        yield Finding(area, True, "no issues")


def deploy_findings(*, workers: bool = True, worker_timeout_s: float = 15.0) -> Iterator[Finding]:
    """Every check, in the order an operator fixes them; the workers are checked only when the
    database works (their check goes through it)."""
    yield from check_settings()
    database = list(check_database())
    yield from database
    yield from check_redis()
    if workers:
        if all(finding.ok for finding in database):
            yield from check_workers(worker_timeout_s)
        else:
            yield Finding("workers", False, "not checked: the database is not ready")
    yield from check_static()
    yield from check_deploy()


def check_files() -> Iterator[Finding]:
    """Every file a record names (session logs, thickness fields and maps, reports, exports)
    is under MEDIA_ROOT."""
    area = "files"
    missing: list[str] = []
    count = 0
    for model in apps.get_models():
        for field in model._meta.get_fields():
            if not isinstance(field, models.FileField):
                continue
            names = model._default_manager.exclude(**{field.name: ""}).values_list(field.name, flat=True)
            for name in names.iterator():
                count += 1
                if not default_storage.exists(name):
                    missing.append(name)
    if missing:
        yield Finding(area, False, f"{len(missing)} of the {count} files the records name are missing under "
                                   f"{settings.MEDIA_ROOT} (first {missing[0]})")
        return
    yield Finding(area, True, f"all {count} files the records name are under {settings.MEDIA_ROOT}")


def check_badge_keys() -> Iterator[Finding]:
    """The current badge signing key's private half is in BADGES_KEY_DIR and matches."""
    area = "badge keys"
    current = SigningKey.objects.filter(current=True).first()
    if current is None:
        yield Finding(area, True, "no signing key yet (the first certificate makes one)")
        return
    try:
        signing_key_private(current)
    except ImproperlyConfigured as error:
        yield Finding(area, False, str(error))
        return
    yield Finding(area, True, f"the private half of {current.kid} is in {settings.BADGES_KEY_DIR}")


def restore_findings() -> Iterator[Finding]:
    """What a restored deployment needs beyond its settings: the database at the code's
    migrations, the files its records name, and the badge signing key."""
    database = list(check_database())
    yield from database
    if all(finding.ok for finding in database):
        yield from check_files()
        yield from check_badge_keys()


__all__ = ["Finding", "deploy_findings", "restore_findings"]
