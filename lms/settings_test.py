"""Settings for the test suite: the production settings, with a throwaway key and fast hashing.

The database and the channel layer still come from ``DATABASE_URL`` and ``REDIS_URL``, so the
same suite runs on the embedded defaults and on PostgreSQL + Redis.
"""

import os

os.environ.setdefault("SECRET_KEY", "test-only-secret-key-not-for-production-0123456789abcdef")

from lms.settings import *  # noqa: E402,F403

PASSWORD_HASHERS = ["django.contrib.auth.hashers.MD5PasswordHasher"]

ALLOWED_HOSTS = ["localhost", "127.0.0.1", "testserver"]
