"""``manage.py deploycheck``: check a deployment (docs/deploy.md).

Checks the settings, the database (PostgreSQL, migrations applied), Redis (a message through
the channel layer), the job workers (one runs a ping job within ``--worker-timeout`` seconds,
default 15), the static files (collected and current) and Django's ``check --deploy``. Prints
one line per check, ``ok`` or ``FAIL`` with what to do, and exits with status 1 when any failed.
``--no-workers`` leaves the workers out (before they are started, in an upgrade).
"""

from __future__ import annotations

from django.core.management.base import BaseCommand, CommandError

from lms.ops.checks import deploy_findings


class Command(BaseCommand):
    help = "Check settings, database, Redis, job workers, static files and check --deploy; exit 1 on a failure."
    requires_system_checks: list[str] = []  # check --deploy is one of its own checks, reported line by line

    def add_arguments(self, parser) -> None:
        parser.add_argument("--worker-timeout", type=float, default=15.0, metavar="S",
                            help="seconds to wait for a job worker to run the check job (default 15)")
        parser.add_argument("--no-workers", action="store_false", dest="workers",
                            help="do not check the job workers")

    def handle(self, *, worker_timeout: float, workers: bool, **options) -> None:
        if worker_timeout <= 0:
            raise CommandError(f"--worker-timeout must be positive, not {worker_timeout:g}")
        failures = 0
        for finding in deploy_findings(workers=workers, worker_timeout_s=worker_timeout):
            failures += not finding.ok
            self.stdout.write(finding.line())
            self.stdout.flush()
        if failures:
            raise CommandError(f"deploycheck: {failures} check(s) failed", returncode=1)
        self.stdout.write("deploycheck: every check passed")
