"""A real daphne serving SOE on loopback, for the tests that need the server as it is deployed."""

from __future__ import annotations

import contextlib
import json
import signal
import socket
import ssl
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@contextmanager
def daphne(env: dict[str, str], log_path: Path, *, start_timeout_s: float = 60.0,
           port: int | None = None) -> Iterator[int]:
    """Serve ``lms.asgi:application`` with daphne on a free loopback port (or ``port``: a
    server restarted where its clients look for it), its output in ``log_path``; yields the
    port once it listens, then stops the server with Ctrl-C (SIGINT) and checks that it stopped
    cleanly."""
    port = port or free_port()
    with open(log_path, "w") as log:
        server = subprocess.Popen(
            [sys.executable, "-m", "daphne", "-b", "127.0.0.1", "-p", str(port), "lms.asgi:application"],
            cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + start_timeout_s
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                assert server.poll() is None, log_path.read_text()
                assert time.monotonic() < deadline, f"daphne did not listen within {start_timeout_s:g} s"
                time.sleep(0.2)
        yield port
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
            raise
    assert server.returncode == 0, f"daphne exited with {server.returncode}:\n" + log_path.read_text()


@contextmanager
def job_worker(env: dict[str, str], log_path: Path) -> Iterator[subprocess.Popen]:
    """Run ``manage.py jobs_worker`` beside a server (same settings and database), its output in
    ``log_path``; stops it with SIGTERM, as systemd does, and checks that it stopped cleanly."""
    with open(log_path, "w") as log:
        worker = subprocess.Popen([sys.executable, "manage.py", "jobs_worker", "--interval", "0.1",
                                   "--no-startup-delay"], cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        yield worker
    finally:
        worker.send_signal(signal.SIGTERM)
        try:
            worker.wait(timeout=60)
        except subprocess.TimeoutExpired:
            worker.kill()
            raise
    assert worker.returncode == 0, f"the job worker exited with {worker.returncode}:\n" + log_path.read_text()


class PageSocket(threading.Thread):
    """A browser page's websocket (``url``, ws or wss; the student's attempt page, the
    instructor's monitor), logged in by ``session_key``, collecting every frame it gets and
    reconnecting when the server goes away."""

    def __init__(self, url: str, origin: str, session_key: str, tls: ssl.SSLContext | None = None) -> None:
        super().__init__(daemon=True)
        self.url, self.origin, self.session_key, self.tls = url, origin, session_key, tls
        self.frames: list[dict] = []
        self.stopping = threading.Event()

    def run(self) -> None:
        from websockets.exceptions import ConnectionClosed
        from websockets.sync.client import connect

        while not self.stopping.is_set():
            try:
                with connect(self.url, origin=self.origin, ssl=self.tls, proxy=None, open_timeout=5,
                             additional_headers={"Cookie": f"sessionid={self.session_key}"}) as ws:
                    while not self.stopping.is_set():
                        with contextlib.suppress(TimeoutError):
                            self.frames.append(json.loads(ws.recv(timeout=0.5)))
            except (OSError, ConnectionClosed, TimeoutError):
                time.sleep(0.3)

    def of(self, kind: str) -> list[dict]:
        return [frame for frame in list(self.frames) if frame.get("type") == kind]

    def close(self) -> None:
        self.stopping.set()
        self.join(timeout=10)
