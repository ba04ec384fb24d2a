"""Routes of Open Badges: a certificate's credential, the DID document, the status list, the check.

The check is at ``verify/credential/`` with its slash: ``verify/<code>`` belongs to the code
verification page, which is routed first.
"""

from django.urls import path

from lms.badges import views

app_name = "badges"

urlpatterns = [
    path("certificates/<str:code>/credential.json", views.certificate_credential_download, name="credential"),
    path(".well-known/did.json", views.did_json, name="did"),
    path("badges/status/<int:number>", views.status_list, name="status_list"),
    path("verify/credential/", views.credential_check, name="check"),
]
