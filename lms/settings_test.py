"""Settings for the test suite: the production settings, with a throwaway key and fast hashing.

Login throttling (django-axes) is off here, because Django's test ``Client.login()`` calls
``authenticate()`` without a request, which axes refuses; the throttling tests
(``tests/lms/test_security.py``) turn it on with the production configuration.

The database and the channel layer still come from ``DATABASE_URL`` and ``REDIS_URL``, so the
same suite runs on the embedded defaults and on PostgreSQL + Redis.
"""

import os

os.environ.setdefault("SECRET_KEY", "test-only-secret-key-not-for-production-0123456789abcdef")

from lms.settings import *  # noqa: E402,F403

PASSWORD_HASHERS = ["django.contrib.auth.hashers.MD5PasswordHasher"]

ALLOWED_HOSTS = ["localhost", "127.0.0.1", "testserver"]

AXES_ENABLED = False
