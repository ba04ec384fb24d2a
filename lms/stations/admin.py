"""Register stations in the admin: the key is shown once, on registration or rotation."""

from __future__ import annotations

from django import forms
from django.contrib import admin, messages
from django.db.models import QuerySet
from django.http import HttpRequest
from django.utils.html import format_html

from lms.accounts.scoped_admin import ScopedAdmin
from lms.stations import selectors, services
from lms.stations.models import Station

KEY_NOTICE = ('Station key of {}: <code>{}</code> — copy it into the station now '
              '(python -m simulator station --key-file FILE); it is stored hashed and never shown again.')


class StationForm(forms.ModelForm):
    class Meta:
        model = Station
        fields = ["name", "organisation"]


@admin.register(Station)
class StationAdmin(ScopedAdmin):
    organisation_field = "organisation"
    form = StationForm
    list_display = ["name", "organisation", "presence", "last_seen_at", "software_version", "key_prefix"]
    list_filter = ["online", "organisation"]
    search_fields = ["name"]
    readonly_fields = ["online", "last_seen_at", "software_version", "build", "revoked_at", "key_prefix",
                       "created_at"]
    actions = ["rotate_keys", "revoke"]

    @admin.display(description="presence")
    def presence(self, station: Station) -> str:
        if station.revoked_at is not None:
            return "revoked"
        return "online" if station.is_online else "offline"

    def visible(self, request: HttpRequest) -> QuerySet:
        return selectors.stations_managed_by(request.user)

    def editable(self, request: HttpRequest) -> QuerySet:
        return selectors.stations_managed_by(request.user)

    def get_fields(self, request: HttpRequest, obj: Station | None = None) -> list[str]:
        return ["name", "organisation"] if obj is None else ["name", "organisation", *self.readonly_fields]

    def save_model(self, request: HttpRequest, obj: Station, form, change: bool) -> None:
        if change:
            super().save_model(request, obj, form, change)
            return
        station, key = services.station_register(name=obj.name, organisation=obj.organisation)
        obj.pk = station.pk
        obj.refresh_from_db()
        obj._state.adding = False
        self.message_user(request, format_html(KEY_NOTICE, station.name, key), messages.WARNING)

    @admin.action(description="Give the selected stations new keys (the old ones stop working)",
                  permissions=["change"])
    def rotate_keys(self, request: HttpRequest, queryset: QuerySet) -> None:
        for station in queryset:
            key = services.station_key_rotate(station=station)
            self.message_user(request, format_html(KEY_NOTICE, station.name, key), messages.WARNING)

    @admin.action(description="Revoke the selected stations (their keys stop working; a new key brings one back)",
                  permissions=["change"])
    def revoke(self, request: HttpRequest, queryset: QuerySet) -> None:
        for station in queryset:
            services.station_revoke(station=station)
        self.message_user(request, f"Revoked {len(queryset)} station(s): their sockets are closed and their "
                                   "keys refused until they are given new ones.", messages.SUCCESS)
