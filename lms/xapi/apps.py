"""xAPI 1.0.3: statements for verified attempts and certificates, delivered to a learning record store."""
from django.apps import AppConfig


class XapiConfig(AppConfig):
    name = "lms.xapi"
    label = "xapi"
    verbose_name = "xAPI"

    def ready(self) -> None:
        from lms.xapi import receivers  # noqa: F401  (connects the statement queueing)
