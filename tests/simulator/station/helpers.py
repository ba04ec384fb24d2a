"""Shared helpers of the station tests: a small HTTP server that records what it is sent."""

from __future__ import annotations

import json
import threading
from dataclasses import dataclass, field
from email import message_from_bytes
from email.message import Message
from email.policy import HTTP
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

KEY = "soe_abc123_s3cr3tValueThatMustNotLeak"


@dataclass
class Received:
    """One request the fake server got: method, path, headers and, for a POST, its parts."""

    method: str
    path: str
    headers: Message  # case-insensitive, as HTTP header names are
    parts: dict[str, tuple[str | None, bytes]] = field(default_factory=dict)  # name -> (filename, data)


def parse_multipart(content_type: str, body: bytes) -> dict[str, tuple[str | None, bytes]]:
    """The parts of a multipart/form-data body, by name (parsed with the stdlib email parser)."""
    message = message_from_bytes(f"Content-Type: {content_type}\r\n\r\n".encode() + body, policy=HTTP)
    parts = {}
    for part in message.iter_parts():
        parts[part.get_param("name", header="content-disposition")] = (part.get_filename(),
                                                                        part.get_payload(decode=True))
    return parts


class FakeHTTP:
    """An HTTP server in a thread: answers each POST with the next of ``statuses`` (the last one
    repeats) and each GET with ``files[path]``; ``received`` lists the requests in order."""

    def __init__(self, statuses=(201,), files=None) -> None:
        self.statuses = list(statuses)
        self.files = dict(files or {})
        self.received: list[Received] = []
        owner = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):  # quiet
                pass

            def do_POST(self):
                body = self.rfile.read(int(self.headers.get("Content-Length", 0)))
                owner.received.append(Received("POST", self.path, self.headers,
                                               parse_multipart(self.headers["Content-Type"], body)))
                status = owner.statuses.pop(0) if len(owner.statuses) > 1 else owner.statuses[0]
                answer = json.dumps({"detail": f"answer {status}"}).encode()
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(answer)))
                self.end_headers()
                self.wfile.write(answer)

            def do_GET(self):
                owner.received.append(Received("GET", self.path, self.headers))
                data = owner.files.get(self.path)
                self.send_response(200 if data is not None else 404)
                data = data if data is not None else b'{"detail": "no such file"}'
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.origin = f"http://127.0.0.1:{self.server.server_address[1]}"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)

    def __enter__(self) -> FakeHTTP:
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.server.shutdown()
        self.server.server_close()

    @property
    def posts(self) -> list[Received]:
        return [r for r in self.received if r.method == "POST"]
