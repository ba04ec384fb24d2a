"""The system as the README runs it: daphne serving the ASGI app, answering / and /healthz,
stopping cleanly on Ctrl-C (SIGINT)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import urllib.error
import urllib.request

from tests.live_server import ROOT, daphne


def get(url: str) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=5) as response:
            return response.status, response.read()
    except urllib.error.HTTPError as error:
        return error.code, error.read()


def test_daphne_serves_home_and_health_and_stops_on_ctrl_c(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DATABASE_URL", "DJANGO_SETTINGS_MODULE")}
    env.update(DEBUG="1", SECRET_KEY="e2e-" + "k" * 40, SOE_DATA_DIR=str(tmp_path))
    subprocess.run(
        [sys.executable, "manage.py", "migrate", "--no-input", "-v", "0"], cwd=ROOT, env=env, check=True, timeout=120
    )
    with daphne(env, tmp_path / "daphne.log") as port:
        status, body = get(f"http://127.0.0.1:{port}/")
        assert status == 200
        assert b"Shotcrete operator training" in body

        status, body = get(f"http://127.0.0.1:{port}/healthz")
        assert status == 200
        assert json.loads(body)["status"] == "ok"

        status, _ = get(f"http://127.0.0.1:{port}/static/css/soe.css")
        assert status == 200
