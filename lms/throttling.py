"""Login throttling: django-axes' database handler, with a narrower reset on success.

Stock axes, locking out per username and per address, forgives on a successful login every
failure of that username *and every failure from that address*. Anyone with one account could
then guess another person's password without end: nine guesses, one login of their own, nine
more. Here a successful login forgives only what it proves was a typo: the failures of that
username from that address.
"""

from __future__ import annotations

from typing import Any

from axes.handlers.database import AxesDatabaseHandler
from axes.helpers import get_client_username
from axes.models import AccessAttempt
from django.http import HttpRequest


class LoginAttemptHandler(AxesDatabaseHandler):
    """``AXES_HANDLER``: axes' database handler; success resets one username at one address."""

    def reset_user_attempts(self, request: HttpRequest, credentials: dict[str, Any] | None = None) -> int:
        """Delete the failures of the username that just logged in, from its address."""
        count, _ = AccessAttempt.objects.filter(
            username=get_client_username(request, credentials), ip_address=request.axes_ip_address
        ).delete()
        return count
