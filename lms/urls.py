"""URL routes of the LMS."""

from django.contrib import admin
from django.contrib.auth import views as auth_views
from django.urls import include, path
from django.views.i18n import JavaScriptCatalog

from lms import views

urlpatterns = [
    path("", views.home, name="home"),
    path("healthz", views.healthz, name="healthz"),
    # The words of the pages' scripts in the request's language (gettext() in static/js/).
    path("jsi18n/", JavaScriptCatalog.as_view(), name="javascript-catalog"),
    path("login/", auth_views.LoginView.as_view(), name="login"),
    path("logout/", auth_views.LogoutView.as_view(), name="logout"),
    path("admin/", admin.site.urls),
    path("", include("lms.courses.urls")),
    path("", include("assignments.urls")),
    path("", include("lms.certification.urls")),
    path("", include("lms.records.urls")),
    path("", include("lms.xapi.urls")),
    path("", include("lms.badges.urls")),
    path("account/", include("lms.accounts.urls")),
    path("station-api/", include("lms.live.urls")),
]
