"""Certification: certificates earned by completing a course, and their public verification."""
from django.apps import AppConfig


class CertificationConfig(AppConfig):
    name = "lms.certification"
    label = "certification"
    verbose_name = "Certification"

    def ready(self) -> None:
        from lms.certification import receivers  # noqa: F401  (connects the completion checks)
