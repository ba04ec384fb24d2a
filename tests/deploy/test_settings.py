"""The example settings of ``deploy/soe.env.example`` pass Django's deployment checks, and
``manage.py deploycheck`` names each thing a development set-up lacks for production."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys

from tests.deploy.envfile import example_environment, read_env_file
from tests.live_server import ROOT


def manage(env: dict[str, str], *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "manage.py", *args], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=120)


def test_check_deploy_is_clean_with_the_example_settings(tmp_path):
    example = read_env_file()
    assert example["DEBUG"] == "0" and example["SECRET_KEY"] == "change-me"
    clean = manage(example_environment(SOE_DATA_DIR=str(tmp_path)), "check", "--deploy", "--fail-level", "WARNING")
    assert clean.returncode == 0, clean.stdout + clean.stderr
    assert "System check identified no issues" in clean.stdout, clean.stdout

    # the same check does fail: without the HTTPS redirect
    plain = manage(example_environment(SOE_DATA_DIR=str(tmp_path), SECURE_SSL_REDIRECT="0"),
                   "check", "--deploy", "--fail-level", "WARNING")
    assert plain.returncode != 0 and "security.W008" in plain.stderr


def test_the_check_command_of_the_docs_is_clean_with_the_example(tmp_path):
    """docs/deploy.md's command for checking the example settings, run as written (from the
    checkout, with this suite's Python for the checkout's .venv), passes."""
    blocks = re.findall(r"```sh\n(.*?)```", (ROOT / "docs" / "deploy.md").read_text(), re.S)
    [command] = [block for block in blocks if "deploy/soe.env.example" in block and "check --deploy" in block]
    assert "--fail-level WARNING" in command and ".venv/bin/python manage.py" in command
    env = {k: v for k, v in os.environ.items() if k not in ("DJANGO_SETTINGS_MODULE", "DATABASE_URL", "REDIS_URL")}
    env["TMPDIR"] = str(tmp_path)
    ran = subprocess.run(["bash", "-euo", "pipefail", "-c", command.replace(".venv/bin/python", shlex.quote(sys.executable))],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert ran.returncode == 0, ran.stdout + ran.stderr
    assert "System check identified no issues (1 silenced)." in ran.stdout, ran.stdout


def test_the_example_key_is_refused_as_it_stands(tmp_path):
    env = example_environment(SOE_DATA_DIR=str(tmp_path))
    env["SECRET_KEY"] = read_env_file()["SECRET_KEY"]
    refused = manage(env, "check", "--deploy")
    assert refused.returncode != 0 and "SECRET_KEY is too weak" in refused.stderr


def test_deploycheck_names_each_thing_a_development_setup_lacks(tmp_path):
    env = example_environment(SOE_DATA_DIR=str(tmp_path), DEBUG="1", ALLOWED_HOSTS="127.0.0.1",
                              CSRF_TRUSTED_ORIGINS="", SOE_PUBLIC_URL="http://127.0.0.1:8000",
                              DATABASE_URL=f"sqlite:///{tmp_path / 'db.sqlite3'}", REDIS_URL="")
    assert manage(env, "migrate", "--no-input", "-v", "0").returncode == 0
    result = manage(env, "deploycheck", "--worker-timeout", "1")
    assert result.returncode == 1, result.stdout + result.stderr
    failures = [line for line in result.stdout.splitlines() if line.startswith("FAIL")]
    assert "deploycheck: " in result.stderr and f"{len(failures)} check(s) failed" in result.stderr
    text = "\n".join(failures)
    for expected in ("FAIL settings: DEBUG is on", "FAIL settings: CSRF_TRUSTED_ORIGINS",
                     "FAIL settings: SOE_PUBLIC_URL", "FAIL database: the database is sqlite",
                     "FAIL redis: REDIS_URL is not set", "FAIL workers: not checked",
                     "FAIL static: ", "run manage.py collectstatic", "FAIL check --deploy: security.W018"):
        assert expected in text, result.stdout
    assert not [line for line in result.stdout.splitlines() if line and not line.startswith(("ok   ", "FAIL "))]
