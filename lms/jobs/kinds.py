"""The table of job kinds: what each kind is called, shown as, how often it is tried, and which
function runs it. :func:`lms.jobs.registry.job_kind` fills it; it imports nothing of the app, so
the model can name a kind's title without a cycle."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

KIND_MAX_LENGTH = 64


class JobFailed(Exception):
    """Raised by a handler for a failure that another try cannot mend (a damaged session log, a
    missing attempt). The job fails for good, and the message is what an instructor reads, so
    it should say what is wrong in their words: ``JobFailed("The session log is damaged: ...")``.
    """


@dataclass(frozen=True)
class JobKind:
    """name : "app.what", e.g. "attempts.verify"; title : shown to people, e.g. "Verification";
    max_tries : how many times a job of this kind is claimed before it fails for good."""

    name: str
    title: str
    max_tries: int
    handler: Callable[[Any], dict | None]


KINDS: dict[str, JobKind] = {}


def kind_register(kind: JobKind) -> None:
    """Add ``kind`` to the table; the same name for another function is a mistake in the code."""
    if not kind.name or len(kind.name) > KIND_MAX_LENGTH:
        raise ValueError(f"A job kind needs a name of 1 to {KIND_MAX_LENGTH} characters, not {kind.name!r}.")
    if kind.max_tries < 1:
        raise ValueError(f"Job kind {kind.name!r}: max_tries must be at least 1, not {kind.max_tries}.")
    known = KINDS.get(kind.name)
    if known is not None and _path(known.handler) != _path(kind.handler):
        raise ValueError(f"Job kind {kind.name!r} is already registered by {_path(known.handler)}.")
    KINDS[kind.name] = kind


def kind_get(name: str) -> JobKind:
    """The kind called ``name``; ValueError naming the known ones if there is none."""
    try:
        return KINDS[name]
    except KeyError:
        known = ", ".join(sorted(KINDS)) or "none"
        raise ValueError(f"Unknown job kind {name!r} (known: {known}).") from None


def _path(function: Callable) -> str:
    return f"{function.__module__}.{function.__qualname__}"
