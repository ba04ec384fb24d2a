"""Background jobs: a visible record per job on top of django-tasks' database queue."""
from django.apps import AppConfig
from django.utils.module_loading import autodiscover_modules


class JobsConfig(AppConfig):
    name = "lms.jobs"
    label = "jobs"
    verbose_name = "Jobs"

    def ready(self) -> None:
        # Each app registers its job kinds in its module jobs.py (lms/jobs/registry.py).
        autodiscover_modules("jobs")
