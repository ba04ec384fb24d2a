"""Routes of the certificate pages: the public verification page, and the certificates."""

from django.urls import path

from lms.certification import views

app_name = "certification"

urlpatterns = [
    path("verify/", views.verify, name="verify"),
    path("verify/<str:code>", views.verify_code, name="verify_code"),
    path("certificates/", views.certificate_list, name="list"),
    path("certificates/<str:code>.pdf", views.certificate_pdf, name="pdf"),
    path("certificates/<str:code>/", views.certificate_detail, name="detail"),
    path("certificates/<str:code>/revoke/", views.certificate_revoke, name="revoke"),
    path("certificates/<str:code>/renew/", views.certificate_renew, name="renew"),
]
