"""Routes of the stations' HTTP side (:mod:`lms.live.api`)."""

from django.urls import path

from lms.live import api

app_name = "station_api"

urlpatterns = [
    path("attempts/<int:attempt_id>/result", api.result_upload, name="result_upload"),
    path("environments/<str:content_hash>.npz", api.environment_download, name="environment"),
]
