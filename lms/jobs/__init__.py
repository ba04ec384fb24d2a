"""Background jobs: a visible record per job on top of django-tasks' database queue."""
