"""Routes of xAPI."""

from django.urls import path  # noqa: F401 (routes are added here)

app_name = "xapi"

urlpatterns: list = []
