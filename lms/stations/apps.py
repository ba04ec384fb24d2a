from django.apps import AppConfig


class StationsConfig(AppConfig):
    name = "lms.stations"
    label = "stations"
    verbose_name = "Stations"
