"""Routes of Open Badges."""

from django.urls import path  # noqa: F401 (routes are added here)

app_name = "badges"

urlpatterns: list = []
