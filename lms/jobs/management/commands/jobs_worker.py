"""``manage.py jobs_worker``: run background jobs (docs/jobs.md).

The worker is django-tasks-db's own (its ``Worker``: it takes the next due task row with
``SELECT … FOR UPDATE SKIP LOCKED`` and runs it), in the main thread; beside it a thread calls
:func:`lms.jobs.services.jobs_recover` at start and every JOBS_LEASE_S / 3 seconds, which
queues again the jobs of workers that died. Run as many workers as there are cores to spare,
on any machines that reach the database. SIGTERM or Ctrl-C lets the running job finish and
then stops; a second one stops at once (the job is then taken over when its lease expires).

Options: ``--interval S`` seconds between looks when the queue is empty (default 1),
``--max-tasks N`` stop after N tasks, ``--batch`` stop when no task is due,
``--worker-id ID`` the name in the logs and on each job (default host-pid),
``--no-startup-delay`` start at once (else a random wait under a second, so that workers
started together do not poll together).

Test failpoint: ``SOE_JOBS_FAILPOINT=hang-after-claim`` in the environment makes the worker
sleep for ever right after it has claimed a job (lms/jobs/tasks.py), so that a test can kill it
mid-job (SIGKILL) and check that another worker completes the job once.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time

from django.conf import settings
from django.core.management.base import BaseCommand
from django.db import connection
from django_tasks import DEFAULT_TASK_BACKEND_ALIAS, DEFAULT_TASK_QUEUE_NAME
from django_tasks_db.management.commands.db_worker import (
    Worker,
    valid_interval,
    valid_max_tasks,
    validate_worker_id,
)

from lms.jobs.services import jobs_recover

log = logging.getLogger("lms.jobs.worker")


def default_worker_id() -> str:
    return f"{socket.gethostname()[:50]}-{os.getpid()}"


class Command(BaseCommand):
    help = "Run background jobs (verification, reports, certificates) until stopped."

    def add_arguments(self, parser) -> None:
        parser.add_argument("--interval", type=valid_interval, default=1.0, metavar="S",
                            help="seconds between looks at an empty queue (default 1)")
        parser.add_argument("--max-tasks", type=valid_max_tasks, default=None, metavar="N",
                            help="stop after running N tasks")
        parser.add_argument("--batch", action="store_true", help="stop when no task is due")
        parser.add_argument("--worker-id", type=validate_worker_id, default=None, metavar="ID",
                            help="this worker's name, unique among the workers (default host-pid)")
        parser.add_argument("--no-startup-delay", action="store_false", dest="startup_delay",
                            help="start at once, without a random wait under a second")

    def handle(self, *, interval: float, max_tasks: int | None, batch: bool, worker_id: str | None,
               startup_delay: bool, **options) -> None:
        worker_id = worker_id or default_worker_id()
        worker = Worker(queue_names=[DEFAULT_TASK_QUEUE_NAME], interval=interval, batch=batch,
                        backend_name=DEFAULT_TASK_BACKEND_ALIAS, startup_delay=startup_delay and not batch,
                        max_tasks=max_tasks, worker_id=worker_id, excluded_queue_names=[])
        log.info("worker %s: started (lease %d s)", worker_id, settings.JOBS_LEASE_S)
        recover()
        if not batch:
            threading.Thread(target=recover_forever, name="jobs-recover", daemon=True).start()
        worker.configure_signals()
        worker.run()
        log.info("worker %s: stopped", worker_id)


def recover() -> None:
    try:
        if touched := jobs_recover():
            log.warning("recovered %d job(s) left by stopped workers or without a task", touched)
    except Exception:  # the database may be away for a moment; the next round tries again
        log.exception("recovering jobs failed")
    finally:
        connection.close()


def recover_forever() -> None:
    while True:
        time.sleep(settings.JOBS_LEASE_S / 3)
        recover()
