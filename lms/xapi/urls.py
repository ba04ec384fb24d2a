"""Routes of xAPI: the extension IRIs (docs/xapi.md)."""

from django.urls import path

from lms.xapi import views

app_name = "xapi"

urlpatterns = [
    path("xapi/extensions/<slug:name>", views.extension_detail, name="extension"),
]
