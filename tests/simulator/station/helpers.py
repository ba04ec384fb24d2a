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


class FakeLMS:
    """A station websocket server (``websockets.asyncio.server.serve``) in a thread, with an HTTP
    server (:class:`FakeHTTP`) behind the same port: a small proxy sends ``GET /ws/...`` to the
    websocket side and everything else to the HTTP side, as one LMS origin does.

    It accepts every hello (``heartbeat_s``; or closes with ``hello_close``), answers every
    call from the station with ``result`` (heartbeats only with ``answer_heartbeats``), and records every frame it gets (``received``: (connection number, document))
    and each handshake's headers (``handshakes``). The test sends with :meth:`send` and drops
    the connection with :meth:`drop`.
    """

    def __init__(self, heartbeat_s: int = 1, http_statuses=(201,), *, hello_close: int | None = None,
                 answer_heartbeats: bool = True) -> None:
        import asyncio

        self.heartbeat_s = heartbeat_s
        self.hello_close = hello_close  # close with this code instead of accepting a hello
        self.answer_heartbeats = answer_heartbeats
        self.http = FakeHTTP(http_statuses)
        self.received: list[tuple[int, dict]] = []
        self.handshakes: list = []  # each connection's handshake request headers
        self.connections: list = []
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self._lock = threading.Lock()

    # --- the test's side -----------------------------------------------------------------
    def __enter__(self) -> FakeLMS:
        import asyncio

        self.http.__enter__()
        self.thread.start()
        asyncio.run_coroutine_threadsafe(self._start(), self.loop).result(10)
        return self

    def __exit__(self, *exc) -> None:
        import asyncio

        asyncio.run_coroutine_threadsafe(self._stop(), self.loop).result(10)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(10)
        self.http.__exit__(*exc)

    def send(self, text: str) -> None:
        """Send a frame on the newest connection."""
        import asyncio

        asyncio.run_coroutine_threadsafe(self.connections[-1].send(text), self.loop).result(10)

    def drop(self) -> None:
        """Cut the newest connection as a network fault does (no closing handshake)."""
        self.loop.call_soon_threadsafe(self.connections[-1].transport.abort)

    def frames(self, kind: str | None = None) -> list[dict]:
        with self._lock:
            return [d for _, d in self.received if kind is None or d.get("type") == kind]

    def wait_for(self, predicate, timeout: float = 60.0, what: str = "the station"):
        import time

        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = predicate()
            if value:
                return value
            time.sleep(0.02)
        raise AssertionError(f"timed out waiting for {what}; got {[d.get('type') for d in self.frames()]}")

    # --- the server ----------------------------------------------------------------------
    async def _start(self) -> None:
        import asyncio

        from websockets.asyncio.server import serve

        self.ws_server = await serve(self._handler, "127.0.0.1", 0)
        self.ws_port = self.ws_server.sockets[0].getsockname()[1]
        self.proxy = await asyncio.start_server(self._proxy, "127.0.0.1", 0)
        self.port = self.proxy.sockets[0].getsockname()[1]
        self.origin = f"http://127.0.0.1:{self.port}"

    async def _stop(self) -> None:
        self.ws_server.close()
        self.proxy.close()

    async def _proxy(self, reader, writer) -> None:
        import asyncio

        first = await reader.readline()
        port = self.ws_port if first.startswith(b"GET /ws/") else self.http.server.server_address[1]
        upstream_reader, upstream_writer = await asyncio.open_connection("127.0.0.1", port)
        upstream_writer.write(first)

        async def pipe(source, sink) -> None:
            try:
                while data := await source.read(65536):
                    sink.write(data)
                    await sink.drain()
            except (ConnectionError, OSError):
                pass
            finally:
                sink.close()

        await asyncio.gather(pipe(reader, upstream_writer), pipe(upstream_reader, writer))

    async def _handler(self, ws) -> None:
        from simulator.station import protocol

        with self._lock:
            self.connections.append(ws)
            number = len(self.connections)
            self.handshakes.append(ws.request.headers)
        try:
            async for raw in ws:
                document = json.loads(raw)
                with self._lock:
                    self.received.append((number, document))
                kind, message_id = document.get("type"), document.get("id")
                if kind == "hello" and self.hello_close is not None:
                    await ws.close(self.hello_close, "refused")
                elif kind == "heartbeat" and not self.answer_heartbeats:
                    continue
                elif kind == "hello":
                    await ws.send(protocol.encode("server", "accepted", {
                        "station": {"id": 3, "name": "Bay 1", "organisation": "Tunnel Co"},
                        "heartbeat_s": self.heartbeat_s, "server_time": "2026-01-01T00:00:00Z"},
                        id=message_id))
                elif message_id is not None and kind in protocol.CALLS:
                    await ws.send(protocol.encode("server", "result", {}, id=message_id))
        except Exception:  # noqa: BLE001 (a dropped connection ends the handler)
            pass
