"""Operating a deployment: the checks an operator runs after installing or upgrading
(``manage.py deploycheck``, docs/deploy.md)."""
from django.apps import AppConfig


class OpsConfig(AppConfig):
    name = "lms.ops"
    label = "ops"
    verbose_name = "Operations"
