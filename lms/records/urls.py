"""Routes of Training records."""

from django.urls import path  # noqa: F401 (routes are added here)

app_name = "records"

urlpatterns: list = []
