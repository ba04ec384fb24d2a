"""A small client of an xAPI 1.0.3 learning record store (standard library only).

``POST <endpoint>/statements`` for a batch, ``PUT <endpoint>/statements?statementId=`` for one,
with basic auth and the ``X-Experience-API-Version`` header. Answers come back as
:class:`Answer`; a network failure is :class:`LrsUnreachable`.
"""

from __future__ import annotations

import base64
import json
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass

XAPI_VERSION = "1.0.3"
TIMEOUT_S = 30.0
DETAIL_MAX_CHARS = 500


class LrsUnreachable(Exception):
    """The LRS did not answer (refused connection, time-out, DNS, TLS)."""


@dataclass(frozen=True)
class Answer:
    status: int
    body: str


@dataclass(frozen=True)
class Lrs:
    """An LRS: ``endpoint`` is its xAPI base (``https://lrs.example.com/xAPI``)."""

    endpoint: str
    key: str
    secret: str

    def _request(self, method: str, url: str, payload: object) -> Answer:
        credentials = base64.b64encode(f"{self.key}:{self.secret}".encode()).decode("ascii")
        request = urllib.request.Request(
            url, method=method, data=json.dumps(payload).encode(),
            headers={"Authorization": f"Basic {credentials}", "Content-Type": "application/json",
                     "X-Experience-API-Version": XAPI_VERSION})
        try:
            with urllib.request.urlopen(request, timeout=TIMEOUT_S) as response:  # noqa: S310 (the configured LRS)
                return Answer(response.status, response.read().decode(errors="replace")[:DETAIL_MAX_CHARS])
        except urllib.error.HTTPError as error:
            return Answer(error.code, error.read().decode(errors="replace")[:DETAIL_MAX_CHARS])
        except (urllib.error.URLError, OSError) as error:
            reason = getattr(error, "reason", error)
            raise LrsUnreachable(f"The LRS at {self.endpoint} did not answer: {reason}") from error

    def post_statements(self, statements: list[dict]) -> Answer:
        return self._request("POST", f"{self.endpoint}/statements", statements)

    def put_statement(self, statement: dict) -> Answer:
        query = urllib.parse.urlencode({"statementId": statement["id"]})
        return self._request("PUT", f"{self.endpoint}/statements?{query}", statement)
