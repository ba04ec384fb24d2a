#!/usr/bin/env bash
# Set up and run the whole test suite: ruff, the import contracts, then pytest once on the
# embedded defaults (SQLite, in-memory channel layer), and again against PostgreSQL and Redis
# when they answer on 127.0.0.1.
# Extra arguments go to pytest. Fails when a test fails or when no test ran.
source "$(dirname "$0")/setup.sh"
soe_setup "test"
soe_apt xvfb Xvfb
soe_apt nginx nginx; soe_apt logrotate logrotate  # tests/deploy: the production shape
soe_apt postgresql-client pg_dump  # tests/deploy: backups, in the PostgreSQL + Redis pass
soe_apt chromium chromium  # the browser tests drive it (tests/e2e/browser.py)
# the catalogue tests compile each .po to compare it with its committed .mo
soe_apt gettext msgfmt

echo "== ruff"
ruff check .
echo "== import contracts (docs/architecture.md)"
lint-imports --no-cache
exec python scripts/run_tests.py "$@"
