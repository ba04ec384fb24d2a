"""Routes of Training records: the records page, its exports, an export's download."""

from django.urls import path

from lms.records import views

app_name = "records"

urlpatterns = [
    path("records/", views.records_page, name="page"),
    path("records/export", views.records_export, name="export"),
    path("records/exports/<int:export_id>/download", views.export_download, name="download"),
]
