"""Django settings of the SOE LMS, read from the environment.

Embedded defaults need nothing installed: SQLite under ``var/`` and the in-memory channel layer.
Production sets ``DATABASE_URL`` (PostgreSQL) and ``REDIS_URL`` (the Redis channel layer).

Environment variables:

``SECRET_KEY``            required when DEBUG is off (the server refuses to start without it)
``DEBUG``                 "1"/"true" for development; off by default
``DATABASE_URL``          e.g. ``postgres://soe@127.0.0.1:5432/soe``; default SQLite ``var/db.sqlite3``
``REDIS_URL``             e.g. ``redis://127.0.0.1:6379/0``; default the in-memory channel layer
``REDIS_PREFIX``          channel-layer key prefix (isolates deployments sharing one Redis)
``ALLOWED_HOSTS``         comma-separated host names
``CSRF_TRUSTED_ORIGINS``  comma-separated origins (``https://lms.example.com``)
``SECURE_SSL_REDIRECT``   "1" to redirect plain HTTP to HTTPS (behind a TLS proxy); off by default
``SOE_DATA_DIR``          where SQLite, uploads and caches live; default ``var/`` in the checkout
``SECURE_HSTS_PRELOAD``   "1" to ask browsers to preload HSTS (see docs/deploy.md first); off
``LOGIN_FAILURE_LIMIT``   failed logins (per username, and per address) before a lockout; 10
``LOGIN_COOLOFF_MINUTES`` how long a lockout lasts after the last failed try; 15
``SOE_JOBS_LEASE_S``      seconds a job worker holds a job between renewals (docs/jobs.md); 60
``SOE_JOBS_BACKOFF_S``    seconds before a failed job's second try, doubling after; 10
``SOE_JOBS_BACKOFF_MAX_S`` the longest wait between tries, seconds; 600
``SOE_PUBLIC_URL``        the address people reach SOE at, ``https://lms.example.com``; it names the
                          issuer of Open Badges (``did:web:lms.example.com``, docs/badges.md) and
                          starts the links made without a request (exports); default
                          ``http://127.0.0.1:8000``
``SOE_BADGES_ISSUER_NAME`` the organisation named as the issuer of Open Badges; ``SOE``
``SOE_BADGES_KEY_DIR``    where the badge signing keys' private halves live (back it up);
                          default ``badge-keys/`` in ``SOE_DATA_DIR``
``SOE_XAPI_IRI_BASE``     the base of SOE's xAPI IRIs (docs/xapi.md); default ``SOE_PUBLIC_URL``
``SOE_XAPI_LRS_ENDPOINT`` the learning record store's xAPI endpoint; blank: statements are kept only
``SOE_XAPI_LRS_KEY``      the LRS's basic-auth key (user name)
``SOE_XAPI_LRS_SECRET``   the LRS's basic-auth secret
``SOE_XAPI_ACTOR_EMAIL``  "1" to name people by their e-mail address in xAPI statements; off
``SOE_RECORDS_EXPORT_INLINE_MAX`` certificates an export streams at once; more run as a job; 500
"""

from __future__ import annotations

import os
from datetime import timedelta
from pathlib import Path

import dj_database_url
from django.core.exceptions import ImproperlyConfigured

from simulator.station.protocol import MAX_UPLOAD_BYTES as STATION_UPLOAD_MAX_BYTES

BASE_DIR = Path(__file__).resolve().parent.parent


def env_flag(name: str, default: bool = False) -> bool:
    """A boolean environment variable: 1/true/yes/on or 0/false/no/off (case-insensitive)."""
    value = os.environ.get(name)
    if value is None or value.strip() == "":
        return default
    lowered = value.strip().lower()
    if lowered in ("1", "true", "yes", "on"):
        return True
    if lowered in ("0", "false", "no", "off"):
        return False
    raise ImproperlyConfigured(f"{name} must be 1/true/yes/on or 0/false/no/off, not {value!r}")


def env_int(name: str, default: int, *, minimum: int = 1) -> int:
    """A whole-number environment variable of at least ``minimum``."""
    value = os.environ.get(name)
    if value is None or value.strip() == "":
        return default
    try:
        number = int(value)
    except ValueError:
        number = minimum - 1
    if number < minimum:
        raise ImproperlyConfigured(f"{name} must be a whole number of at least {minimum}, not {value!r}")
    return number


def env_list(name: str, default: list[str]) -> list[str]:
    """A comma-separated environment variable as a list (blank items dropped)."""
    value = os.environ.get(name)
    if value is None:
        return default
    return [item.strip() for item in value.split(",") if item.strip()]


DEBUG = env_flag("DEBUG", default=False)

SECRET_KEY = os.environ.get("SECRET_KEY", "")
if not SECRET_KEY:
    if not DEBUG:
        raise ImproperlyConfigured(
            "SECRET_KEY is not set. Set the SECRET_KEY environment variable to a long random "
            "string (for example: python -c 'import secrets; print(secrets.token_urlsafe(50))'), "
            "or set DEBUG=1 for local development."
        )
    SECRET_KEY = "insecure-development-key-do-not-use-in-production"
# The same bar as Django's deployment check (security.W009), but refused instead of warned.
SECRET_KEY_MIN_LENGTH = 50
SECRET_KEY_MIN_DISTINCT = 5
if not DEBUG and (len(SECRET_KEY) < SECRET_KEY_MIN_LENGTH or len(set(SECRET_KEY)) < SECRET_KEY_MIN_DISTINCT):
    raise ImproperlyConfigured(
        f"SECRET_KEY is too weak: it has {len(SECRET_KEY)} characters ({len(set(SECRET_KEY))} distinct); "
        f"with DEBUG off it needs at least {SECRET_KEY_MIN_LENGTH} characters and "
        f"{SECRET_KEY_MIN_DISTINCT} distinct ones. Generate one with: "
        "python -c 'import secrets; print(secrets.token_urlsafe(50))'"
    )

DATA_DIR = Path(os.environ.get("SOE_DATA_DIR", BASE_DIR / "var"))
DATA_DIR.mkdir(parents=True, exist_ok=True)

ALLOWED_HOSTS = env_list(
    "ALLOWED_HOSTS", ["localhost", "127.0.0.1", "[::1]"] if DEBUG else []
)
CSRF_TRUSTED_ORIGINS = env_list("CSRF_TRUSTED_ORIGINS", [])

INSTALLED_APPS = [
    "daphne",
    "django.contrib.admin",
    "django.contrib.auth",
    "django.contrib.contenttypes",
    "django.contrib.sessions",
    "django.contrib.messages",
    "django.contrib.staticfiles",
    "channels",
    "axes",
    "csp",
    "django_tasks",
    "django_tasks_db",
    "lms.accounts",
    "lms.jobs",
    "lms.stations",
    "lms.courses",
    "assignments",
    "lms.certification",
    "lms.xapi",
    "lms.badges",
    "lms.records",
    "lms.demo",
    "lms.ops",
]

MIDDLEWARE = [
    "django.middleware.security.SecurityMiddleware",
    "csp.middleware.CSPMiddleware",
    "lms.middleware.PermissionsPolicyMiddleware",
    "django.contrib.sessions.middleware.SessionMiddleware",
    # After the session, before anything that renders: the language of the request (the
    # browser's Accept-Language); lms.middleware.ProfileLanguageMiddleware overrides it with the
    # logged-in user's chosen language once the user is known.
    "django.middleware.locale.LocaleMiddleware",
    "django.middleware.common.CommonMiddleware",
    "django.middleware.csrf.CsrfViewMiddleware",
    "django.contrib.auth.middleware.AuthenticationMiddleware",
    "lms.middleware.ProfileLanguageMiddleware",
    "lms.middleware.PrivateCacheMiddleware",
    "django.contrib.messages.middleware.MessageMiddleware",
    "django.middleware.clickjacking.XFrameOptionsMiddleware",
    # Last, as django-axes requires: it turns a refused login into the lockout page.
    "axes.middleware.AxesMiddleware",
]

AUTHENTICATION_BACKENDS = [
    # First: refuses a locked-out username or address before any password is checked.
    "axes.backends.AxesStandaloneBackend",
    "django.contrib.auth.backends.ModelBackend",
]

ROOT_URLCONF = "lms.urls"
ASGI_APPLICATION = "lms.asgi.application"

TEMPLATES = [
    {
        "BACKEND": "django.template.backends.django.DjangoTemplates",
        "DIRS": [BASE_DIR / "templates"],
        "APP_DIRS": True,
        "OPTIONS": {
            "context_processors": [
                "django.template.context_processors.request",
                "django.contrib.auth.context_processors.auth",
                "django.contrib.messages.context_processors.messages",
            ],
        },
    },
]

DATABASES = {
    "default": dj_database_url.config(
        default=f"sqlite:///{DATA_DIR / 'db.sqlite3'}",
        conn_max_age=0,
    )
}
if DATABASES["default"]["ENGINE"] == "django.db.backends.sqlite3":
    # Several ASGI threads write at once (a station's upload while its socket records a
    # heartbeat): wait for the lock instead of failing at once. A transaction takes the write
    # lock when it begins: one that read first and wrote later could not wait for it (SQLite
    # answers "database is locked" at once rather than deadlock).
    DATABASES["default"].setdefault("OPTIONS", {}).update(timeout=20, transaction_mode="IMMEDIATE")

REDIS_URL = os.environ.get("REDIS_URL", "")
REDIS_SOCKET_TIMEOUT_S = 15.0
if REDIS_URL:
    CHANNEL_LAYERS = {
        "default": {
            "BACKEND": "channels_redis.core.RedisChannelLayer",
            "CONFIG": {
                # redis-py 8 gives up on a read after 5 s by default, as long as channels_redis's
                # blocking receive (BZPOPMIN, 5 s) waits on a quiet channel: every consumer
                # with nothing to hear for 5 s would crash. A read may take a little longer.
                "hosts": [{"address": REDIS_URL, "socket_timeout": REDIS_SOCKET_TIMEOUT_S}],
                "prefix": os.environ.get("REDIS_PREFIX", "soe"),
                # channels_redis's own defaults, written out because the live link is designed
                # around them (lms/live/): a channel holds at most 100 messages, and a message
                # to a full one is dropped without a word; a message waits at most 60 s; a group
                # forgets a member after a day, so the consumers join their groups again every
                # hour (lms.live.groups). Nothing graded or stored goes through the layer.
                "capacity": 100,
                "expiry": 60,
                "group_expiry": 86400,
            },
        }
    }
else:
    CHANNEL_LAYERS = {"default": {"BACKEND": "channels.layers.InMemoryChannelLayer"}}

AUTH_PASSWORD_VALIDATORS = [
    {"NAME": "django.contrib.auth.password_validation.UserAttributeSimilarityValidator"},
    {"NAME": "django.contrib.auth.password_validation.MinimumLengthValidator"},
    {"NAME": "django.contrib.auth.password_validation.CommonPasswordValidator"},
    {"NAME": "django.contrib.auth.password_validation.NumericPasswordValidator"},
]

LANGUAGE_CODE = "en"
# The languages of every page, e-mail and PDF (docs/languages.md); a user's profile chooses one,
# or else the browser's Accept-Language does. The catalogues live in locale/.
LANGUAGES = [("en", "English"), ("sv", "Svenska")]
LOCALE_PATHS = [BASE_DIR / "locale"]
TIME_ZONE = "UTC"
USE_I18N = True
USE_TZ = True

STATIC_URL = "/static/"
STATICFILES_DIRS = [BASE_DIR / "static"]
STATIC_ROOT = DATA_DIR / "static"
MEDIA_URL = "/media/"
MEDIA_ROOT = DATA_DIR / "media"

DEFAULT_AUTO_FIELD = "django.db.models.BigAutoField"
LOGIN_URL = "login"
LOGIN_REDIRECT_URL = "home"
LOGOUT_REDIRECT_URL = "home"

# Secure by default: everything below is relaxed only in development.
SESSION_COOKIE_HTTPONLY = True
SESSION_COOKIE_SAMESITE = "Lax"
CSRF_COOKIE_SAMESITE = "Lax"
X_FRAME_OPTIONS = "DENY"
SECURE_CONTENT_TYPE_NOSNIFF = True
SECURE_REFERRER_POLICY = "same-origin"
if not DEBUG:
    SESSION_COOKIE_SECURE = True
    CSRF_COOKIE_SECURE = True
    # TLS ends at nginx, which sets X-Forwarded-Proto; HSTS is sent on HTTPS responses only.
    SECURE_PROXY_SSL_HEADER = ("HTTP_X_FORWARDED_PROTO", "https")
    SECURE_HSTS_SECONDS = 31_536_000
    SECURE_HSTS_INCLUDE_SUBDOMAINS = True
    # Preloading is hard to undo (docs/deploy.md): only on request.
    SECURE_HSTS_PRELOAD = env_flag("SECURE_HSTS_PRELOAD", default=False)
    if not SECURE_HSTS_PRELOAD:
        # check --deploy warns of it; leaving preload off is the default on purpose.
        SILENCED_SYSTEM_CHECKS = ["security.W021"]
    SECURE_SSL_REDIRECT = env_flag("SECURE_SSL_REDIRECT", default=False)
    SECURE_REDIRECT_EXEMPT = [r"^healthz$"]

# Login throttling (django-axes): every login form that goes through Django's authenticate()
# (/login/, /admin/login/) counts failures per username and, apart, per client address; at the
# limit both are refused until the cool-off has passed since the last failure. A success resets
# the count of that username from that address only (lms.throttling). Lockouts are logged
# (logger "axes", WARNING). An instructor unlocks the students they teach, and a superuser
# anyone, in the admin (Axes > Access attempts: deleting the row; lms/accounts/admin.py scopes
# it), or a superuser with ``manage.py axes_reset_username NAME`` / ``axes_reset_ip ADDR``.
# The client address is REMOTE_ADDR, which daphne's --proxy-headers sets from nginx's
# X-Forwarded-For (deploy/).
AXES_FAILURE_LIMIT = env_int("LOGIN_FAILURE_LIMIT", 10)
AXES_COOLOFF_TIME = timedelta(minutes=env_int("LOGIN_COOLOFF_MINUTES", 15))
AXES_LOCKOUT_PARAMETERS = ["username", "ip_address"]
AXES_RESET_ON_SUCCESS = True
AXES_HANDLER = "lms.throttling.LoginAttemptHandler"
AXES_LOCKOUT_CALLABLE = "lms.views.login_locked_out"
# The log names who was locked out and from where, so that an administrator can act on it;
# passwords are never logged (axes always masks them).
AXES_SENSITIVE_PARAMETERS: list[str] = []
# The admin of these records is SOE's own, scoped (lms/accounts/admin.py), not axes' open one.
AXES_ENABLE_ADMIN = False

# Content-Security-Policy (django-csp): everything from this origin only, no inline script,
# no inline style, no plugins, no framing. The one inline block any page has is the <style>
# of Django's admin change list without actions (admin/change_list.html); its hash lets that
# exact block through and nothing else (tests/lms/test_security.py recomputes it).
ADMIN_CHANGE_LIST_STYLE_HASH = "'sha256-blvLUW3UscWqsXGByNOqdBboM+ShWAuugp2mC/wbafU='"
CONTENT_SECURITY_POLICY = {
    "DIRECTIVES": {
        "default-src": ["'none'"],
        "script-src": ["'self'"],
        "style-src": ["'self'", ADMIN_CHANGE_LIST_STYLE_HASH],
        "img-src": ["'self'"],
        "font-src": ["'self'"],
        "connect-src": ["'self'"],
        "manifest-src": ["'self'"],
        "form-action": ["'self'"],
        "base-uri": ["'none'"],
        "object-src": ["'none'"],
        "frame-ancestors": ["'none'"],
    }
}

# Permissions-Policy (lms.middleware): no page uses any of these browser features.
PERMISSIONS_POLICY: dict[str, list[str]] = {
    feature: []
    for feature in (
        "accelerometer", "autoplay", "camera", "display-capture", "geolocation",
        "gyroscope", "hid", "magnetometer", "microphone", "midi", "payment", "serial", "usb",
        "xr-spatial-tracking",
    )
}

# Request size: lms.asgi refuses a larger body with 413 before Django reads it (nginx's
# client_max_body_size in deploy/nginx.conf matches). The largest upload is an enrolment CSV of
# at most 1 MB (lms.courses.services.CSV_MAX_BYTES); the rest is room for the form around it.
REQUEST_BODY_MAX_BYTES = 2_000_000
# A station's result upload (session log, thickness field and map) may be larger: up to the
# protocol's limit, plus the multipart framing.
REQUEST_BODY_PATH_MAX_BYTES = {"/station-api/": STATION_UPLOAD_MAX_BYTES + 64 * 1024}
# Form fields other than files may be 1 MB in all (Django answers 400 above it); an uploaded
# file up to 1 MB is kept in memory, a larger one spooled to a temporary file.
DATA_UPLOAD_MAX_MEMORY_SIZE = 1_000_000
FILE_UPLOAD_MAX_MEMORY_SIZE = 1_000_000

# The station link (lms.live.station): how often a station sends its heartbeat, seconds. Each
# one also re-checks the station's key and its launches, so it bounds how long a lost
# notification can delay them; PRESENCE_TIMEOUT (lms.stations.models) allows three missed.
STATION_HEARTBEAT_S = int(os.environ.get("STATION_HEARTBEAT_S", "15"))

LOGGING = {
    "version": 1,
    "disable_existing_loggers": False,
    "formatters": {"plain": {"format": "%(asctime)s %(levelname)s %(name)s: %(message)s"}},
    "handlers": {"console": {"class": "logging.StreamHandler", "formatter": "plain"}},
    "root": {"handlers": ["console"], "level": os.environ.get("LOG_LEVEL", "INFO")},
    "loggers": {"django.db.backends": {"level": "WARNING"}},
}

# Jobs (docs/jobs.md): django-tasks' database backend, so a worker needs nothing but the
# database; `manage.py jobs_worker` runs them.
TASKS = {"default": {"BACKEND": "django_tasks_db.DatabaseBackend"}}
# A worker holds a job for JOBS_LEASE_S seconds and renews the lease while it runs; a job whose
# lease has run out lost its worker and is queued again. A try that failed waits
# JOBS_BACKOFF_S × 2^(tries − 1) seconds, at most JOBS_BACKOFF_MAX_S, before the next.
JOBS_LEASE_S = env_int("SOE_JOBS_LEASE_S", 60)
JOBS_BACKOFF_S = env_int("SOE_JOBS_BACKOFF_S", 10)
JOBS_BACKOFF_MAX_S = env_int("SOE_JOBS_BACKOFF_MAX_S", 600)

# Open Badges (docs/badges.md): credentials are issued by did:web:<host of SOE_PUBLIC_URL> and
# signed with the Ed25519 keys whose private halves are files in BADGES_KEY_DIR (mode 0600).
SOE_PUBLIC_URL = os.environ.get("SOE_PUBLIC_URL", "http://127.0.0.1:8000").rstrip("/")
BADGES_ISSUER_NAME = os.environ.get("SOE_BADGES_ISSUER_NAME", "SOE")
BADGES_KEY_DIR = Path(os.environ.get("SOE_BADGES_KEY_DIR", DATA_DIR / "badge-keys"))
# xAPI (docs/xapi.md): statements for verified attempts and certificates, kept in an outbox and
# delivered to the LRS at XAPI_LRS_ENDPOINT when one is set. The IRI base names SOE's activities
# and extensions for good: change it and the same attempt gets new statement ids.
XAPI_IRI_BASE = (os.environ.get("SOE_XAPI_IRI_BASE", "").strip() or SOE_PUBLIC_URL).rstrip("/")
XAPI_LRS_ENDPOINT = os.environ.get("SOE_XAPI_LRS_ENDPOINT", "").strip().rstrip("/")
XAPI_LRS_KEY = os.environ.get("SOE_XAPI_LRS_KEY", "")
XAPI_LRS_SECRET = os.environ.get("SOE_XAPI_LRS_SECRET", "")
XAPI_ACTOR_EMAIL = env_flag("SOE_XAPI_ACTOR_EMAIL", default=False)
# Records exports (docs/records.md): up to this many certificates stream back at once; a
# larger export is made by a job and downloaded when ready.
RECORDS_EXPORT_INLINE_MAX = env_int("SOE_RECORDS_EXPORT_INLINE_MAX", 500)
