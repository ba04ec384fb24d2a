"""Routes of the attempt pages and the instructor's monitor."""

from django.urls import path

from assignments import monitor, views

app_name = "assignments"

urlpatterns = [
    path("results/", views.result_list, name="results"),
    path("attempts/<int:attempt_id>/", views.attempt_detail, name="attempt_detail"),
    path("attempts/<int:attempt_id>/thickness-map.png", views.attempt_thickness_map, name="thickness_map"),
    path("attempts/<int:attempt_id>/override/", views.attempt_override, name="attempt_override"),
    path("attempts/<int:attempt_id>/report.pdf", views.attempt_report, name="attempt_report"),
    path("attempts/<int:attempt_id>/comment/", views.attempt_comment, name="attempt_comment"),
    path("attempts/<int:attempt_id>/cancel/", views.attempt_cancel, name="attempt_cancel"),
    path("monitor/", monitor.monitor, name="monitor"),
    path("monitor/attempts/<int:attempt_id>/end/", monitor.monitor_attempt_end, name="monitor_attempt_end"),
    path("environments/<slug:name>/preview.png", views.environment_preview, name="environment_preview"),
]
