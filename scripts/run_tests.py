"""Run the test suite on the embedded defaults, then on PostgreSQL + Redis if they answer.

The second run uses a throwaway PostgreSQL database (pytest-django creates ``test_<name>``
and drops it; a leftover is dropped here too) and a channel-layer prefix of its own in Redis.
``SOE_EXPECT_BACKENDS`` tells the backend tests which backends they must find, so a silent
fallback to SQLite or the in-memory layer fails the run. The tests of ``FIRST_RUN_ONLY`` (the
browser test) do not depend on the backends and run in the first run only. Exit status: non-zero
when any run fails or when the first collects no test (pytest's exit status 5).
"""

from __future__ import annotations

import os
import secrets
import socket
import subprocess
import sys

POSTGRES = ("127.0.0.1", 5432)
REDIS = ("127.0.0.1", 6379)
# Tests that run in the first run only. The browser test starts its own server on a SQLite file
# of its own and the in-memory channel layer, whichever run it is in: a second run would only
# repeat it, minutes long.
FIRST_RUN_ONLY = ("tests/e2e/test_browser.py",)
# pytest's exit status when it ran no test.
NO_TESTS = 5


def answers(address: tuple[str, int]) -> bool:
    try:
        with socket.create_connection(address, timeout=1.0):
            return True
    except OSError:
        return False


def pytest(env: dict[str, str], args: list[str], label: str) -> int:
    print(f"== pytest on {label}", flush=True)
    return subprocess.call([sys.executable, "-m", "pytest", *args], env=env)


def drop_database(name: str) -> None:
    import psycopg

    with psycopg.connect(
        host=POSTGRES[0], port=POSTGRES[1], user="postgres", dbname="postgres", autocommit=True
    ) as connection:
        connection.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def main(args: list[str]) -> int:
    base = {k: v for k, v in os.environ.items() if k not in ("DATABASE_URL", "REDIS_URL")}
    status = pytest({**base, "SOE_EXPECT_BACKENDS": "embedded"}, args, "the embedded defaults")
    if status != 0:
        return status

    if not (answers(POSTGRES) and answers(REDIS)):
        print("== PostgreSQL or Redis does not answer on 127.0.0.1: the services run is skipped")
        return 0
    run = f"soe_ci_{secrets.token_hex(4)}"
    env = {
        **base,
        "SOE_EXPECT_BACKENDS": "services",
        "DATABASE_URL": f"postgres://postgres@{POSTGRES[0]}:{POSTGRES[1]}/{run}",
        "REDIS_URL": f"redis://{REDIS[0]}:{REDIS[1]}/0",
        "REDIS_PREFIX": run,
    }
    deselected = [option for path in FIRST_RUN_ONLY for option in ("--deselect", path)]
    try:
        status = pytest(env, [*args, *deselected], "PostgreSQL + Redis")
    finally:
        drop_database(f"test_{run}")
    if status == NO_TESTS:  # the first run ran tests, and all of them were first-run-only ones
        print("== no test is left for PostgreSQL + Redis")
        return 0
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
