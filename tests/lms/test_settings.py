"""Settings come from the environment and are secure when DEBUG is off."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# what `secrets.token_urlsafe(50)` gives, as scripts/run.sh makes it
GOOD_KEY = "kJ3v0x9QeR7pT2mW5sY8uB1nC4fH6gL0aZ-dE_iO3rU7tX2wV9yK5jN8bM1qP4sA6"
# what the settings read from the environment: cleared for each run, then set by the test
SETTINGS_VARIABLES = ("SECRET_KEY", "DEBUG", "DJANGO_SETTINGS_MODULE", "LOGIN_FAILURE_LIMIT",
                      "LOGIN_COOLOFF_MINUTES", "SECURE_HSTS_PRELOAD")


def settings_in_subprocess(env: dict[str, str], expression: str) -> subprocess.CompletedProcess:
    clean = {k: v for k, v in os.environ.items() if k not in SETTINGS_VARIABLES}
    code = (
        "import os; os.environ['DJANGO_SETTINGS_MODULE'] = 'lms.settings';"
        "import django; django.setup(); from django.conf import settings;"
        f"print({expression})"
    )
    return subprocess.run(
        [sys.executable, "-c", code], env={**clean, **env}, cwd=ROOT, capture_output=True, text=True, timeout=60
    )


def test_missing_secret_key_refuses_to_start_with_a_clear_message():
    result = settings_in_subprocess({"DEBUG": "0"}, "settings.SECRET_KEY")
    assert result.returncode != 0
    assert "SECRET_KEY is not set" in result.stderr


def test_production_settings_are_secure():
    result = settings_in_subprocess(
        {"DEBUG": "0", "SECRET_KEY": GOOD_KEY, "ALLOWED_HOSTS": "lms.example.com, stations.example.com"},
        "settings.SESSION_COOKIE_SECURE, settings.CSRF_COOKIE_SECURE, settings.SECURE_HSTS_SECONDS,"
        " settings.ALLOWED_HOSTS, settings.DEBUG",
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "True True 31536000 ['lms.example.com', 'stations.example.com'] False"


@pytest.mark.parametrize("key, why", [
    ("k", "1 characters (1 distinct)"),
    ("change-me-to-a-long-random-string", "33 characters"),
    ("ab" * 30, "60 characters (2 distinct)"),
])
def test_a_weak_secret_key_refuses_to_start_with_debug_off(key, why):
    result = settings_in_subprocess({"DEBUG": "0", "SECRET_KEY": key}, "settings.SECRET_KEY")
    assert result.returncode != 0
    assert "ImproperlyConfigured: SECRET_KEY is too weak" in result.stderr
    assert why in result.stderr and "at least 50 characters" in result.stderr
    if len(key) > 1:
        assert key not in result.stderr  # the key itself is never printed


def test_a_short_secret_key_is_allowed_in_development():
    result = settings_in_subprocess({"DEBUG": "1", "SECRET_KEY": "k"}, "settings.DEBUG")
    assert result.returncode == 0, result.stderr


def test_login_throttling_is_on_in_production():
    result = settings_in_subprocess(
        {"DEBUG": "0", "SECRET_KEY": GOOD_KEY},
        "settings.AXES_ENABLED, settings.AXES_FAILURE_LIMIT, settings.AXES_COOLOFF_TIME,"
        " settings.AXES_LOCKOUT_PARAMETERS, settings.AXES_RESET_ON_SUCCESS,"
        " settings.MIDDLEWARE[-1], settings.AUTHENTICATION_BACKENDS[0]",
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == (
        "True 10 0:15:00 ['username', 'ip_address'] True axes.middleware.AxesMiddleware"
        " axes.backends.AxesStandaloneBackend"
    )


def test_login_limits_come_from_the_environment():
    result = settings_in_subprocess(
        {"DEBUG": "0", "SECRET_KEY": GOOD_KEY, "LOGIN_FAILURE_LIMIT": "25", "LOGIN_COOLOFF_MINUTES": "5"},
        "settings.AXES_FAILURE_LIMIT, settings.AXES_COOLOFF_TIME",
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "25 0:05:00"
    bad = settings_in_subprocess({"DEBUG": "1", "LOGIN_FAILURE_LIMIT": "0"}, "settings.AXES_FAILURE_LIMIT")
    assert bad.returncode != 0
    assert "LOGIN_FAILURE_LIMIT must be a whole number of at least 1, not '0'" in bad.stderr


def test_csp_and_the_body_limit_are_on_in_production_and_hsts_preload_only_on_request():
    expression = ("'csp.middleware.CSPMiddleware' in settings.MIDDLEWARE, settings.REQUEST_BODY_MAX_BYTES,"
                  " settings.SECURE_HSTS_PRELOAD")
    result = settings_in_subprocess({"DEBUG": "0", "SECRET_KEY": GOOD_KEY}, expression)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "True 2000000 False"
    asked = settings_in_subprocess({"DEBUG": "0", "SECRET_KEY": GOOD_KEY, "SECURE_HSTS_PRELOAD": "1"}, expression)
    assert asked.stdout.strip() == "True 2000000 True", asked.stderr


def test_debug_flag_must_be_a_boolean_word():
    result = settings_in_subprocess({"DEBUG": "maybe", "SECRET_KEY": GOOD_KEY}, "settings.DEBUG")
    assert result.returncode != 0
    assert "DEBUG must be" in result.stderr


def test_database_and_redis_come_from_the_environment():
    result = settings_in_subprocess(
        {
            "DEBUG": "1",
            "DATABASE_URL": "postgres://soe:pw@db.internal:5433/soe",
            "REDIS_URL": "redis://cache.internal:6380/2",
        },
        "settings.DATABASES['default']['ENGINE'], settings.DATABASES['default']['HOST'],"
        " settings.CHANNEL_LAYERS['default']['BACKEND']",
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == [
        "django.db.backends.postgresql",
        "db.internal",
        "channels_redis.core.RedisChannelLayer",
    ]
