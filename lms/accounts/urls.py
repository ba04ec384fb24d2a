"""Routes of the account pages: one's language, changing one's password."""

from django.contrib.auth import views as auth_views
from django.urls import path, reverse_lazy

from lms.accounts import views

app_name = "accounts"

urlpatterns = [
    path("", views.account, name="account"),
    path("password/", auth_views.PasswordChangeView.as_view(
        template_name="registration/password_change.html", success_url=reverse_lazy("accounts:password_done")),
        name="password_change"),
    path("password/done/", auth_views.PasswordChangeDoneView.as_view(
        template_name="registration/password_changed.html"), name="password_done"),
]
