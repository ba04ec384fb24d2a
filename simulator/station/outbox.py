"""The station's outbox: finished attempts' results kept on disk until the server has stored them.

An attempt's results are written here *before* the station tells the server the attempt ended,
and an item leaves only when the server answered that it holds them (:meth:`Outbox.delivered`)
or refused them for good (:meth:`Outbox.failed`, which keeps them under ``failed/`` with the
reason beside them). So a crash, a power cut or a long network outage loses nothing: the next
start finds the item and delivers it.

On disk, ``ROOT/<ordinal 000001>-attempt-<id>/`` holds ``result.json`` (the upload document,
:data:`simulator.station.protocol.RESULT_DOCUMENT`, whose ``files`` names each part's sha256),
the parts (:data:`PART_FILES`: the session log, the thickness field, the thickness map) and
``upload.json`` (where to upload them). An item is written into a ``.tmp-*`` folder, every
file is fsynced, and the folder is renamed into place, so a folder of the item pattern is always
complete; a ``.tmp-*`` folder a crash left behind is never taken for an item and is removed
when the outbox is opened. Items are delivered oldest first (by ordinal). The outbox holds at
most ``max_items``; adding beyond that raises :class:`OutboxFull` instead of dropping anything.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import uuid
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from simulator.station import protocol

#: the file each upload part is kept in, inside an item's folder
PART_FILES = {"log": "session.soelog", "field": "field.npz", "map": "thickness_map.png"}
RESULT_FILE = "result.json"
UPLOAD_FILE = "upload.json"
FAILED_DIR = "failed"
WHY_FILE = "why.txt"
MAX_ITEMS = 1000  # attempts a station may hold undelivered: weeks of classes offline
_TEMP_PREFIX = ".tmp-"
_ITEM = re.compile(r"^(\d{6,})-attempt-(\d+)$")


class OutboxError(RuntimeError):
    """The outbox cannot take an item (a missing part, a bad document, a disk error)."""


class OutboxFull(OutboxError):
    """The outbox already holds :data:`MAX_ITEMS` undelivered items."""


@dataclass(frozen=True)
class Item:
    """One undelivered attempt: its folder, its place in the queue and where it goes."""

    path: Path
    ordinal: int
    attempt: int

    @property
    def document(self) -> bytes:
        """The exact bytes of ``result.json`` (the upload's digest is over these)."""
        return (self.path / RESULT_FILE).read_bytes()

    @property
    def upload_url(self) -> str:
        return json.loads((self.path / UPLOAD_FILE).read_text(encoding="utf-8"))["upload_url"]

    def part(self, name: str) -> Path | None:
        """The file of upload part ``name`` (:data:`PART_FILES`), or None when it has none."""
        path = self.path / PART_FILES[name]
        return path if path.is_file() else None


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write(path: Path, data: bytes) -> None:
    with open(path, "wb") as file:
        file.write(data)
        file.flush()
        os.fsync(file.fileno())


class Outbox:
    """The outbox folder ``root`` (made if missing; see the module docstring)."""

    def __init__(self, root: str | os.PathLike, *, max_items: int = MAX_ITEMS) -> None:
        self.root = Path(root)
        self.max_items = max_items
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            for leftover in self.root.glob(f"{_TEMP_PREFIX}*"):
                shutil.rmtree(leftover, ignore_errors=True)  # a crash mid-write: never an item
        except OSError as error:
            raise OutboxError(f"cannot open the outbox {self.root}: {error.strerror}") from None

    def _items(self, folder: Path) -> list[Item]:
        items = []
        for path in folder.iterdir() if folder.is_dir() else ():
            match = _ITEM.match(path.name)
            if match and path.is_dir():
                items.append(Item(path, int(match.group(1)), int(match.group(2))))
        return sorted(items, key=lambda item: item.ordinal)

    def pending(self) -> list[Item]:
        """The undelivered items, oldest first."""
        return self._items(self.root)

    def attempts(self) -> list[int]:
        """The attempt ids of the undelivered items, oldest first, each once."""
        return list(dict.fromkeys(item.attempt for item in self.pending()))

    def failed_items(self) -> list[Item]:
        """The items the server refused for good (kept under ``failed/``), oldest first."""
        return self._items(self.root / FAILED_DIR)

    def add(self, attempt: int, upload_url: str, document: Mapping[str, Any],
            parts: Mapping[str, str | os.PathLike]) -> Item:
        """Put an attempt's results in the outbox, atomically; the new Item.

        document : the upload document without ``files`` (filled in here with each part's
                   sha256), checked with :func:`protocol.check_result_document`
        parts    : upload part name (:data:`PART_FILES`) -> the file to copy in
        Raises OutboxFull when the outbox is full, OutboxError for a bad document or part or
        a disk error; nothing is left behind then.
        """
        pending = self.pending()
        if len(pending) >= self.max_items:
            raise OutboxFull(f"the outbox {self.root} already holds {len(pending)} undelivered "
                             f"attempts (at most {self.max_items}); the results of attempt "
                             f"{attempt} were not added: deliver or move some first")
        unknown = sorted(set(parts) - set(PART_FILES))
        if unknown:
            raise OutboxError(f"unknown upload part {unknown[0]!r}")
        ordinal = 1 + max((item.ordinal for item in pending + self.failed_items()), default=0)
        temp = self.root / f"{_TEMP_PREFIX}{uuid.uuid4().hex}"
        try:
            temp.mkdir()
            files = {}
            for name, source in parts.items():
                target = temp / PART_FILES[name]
                shutil.copyfile(source, target)
                with open(target, "rb+") as file:
                    os.fsync(file.fileno())
                files[name] = sha256_file(target)
            full = {**document, "files": files}
            try:
                protocol.check_result_document(full)
            except protocol.ProtocolError as error:
                raise OutboxError(f"the results of attempt {attempt} are not a valid upload: "
                                  f"{error.detail}") from None
            _write(temp / RESULT_FILE, json.dumps(full, sort_keys=True, allow_nan=False).encode("utf-8"))
            _write(temp / UPLOAD_FILE, json.dumps({"upload_url": upload_url}).encode("utf-8"))
            _fsync_dir(temp)
            final = self.root / f"{ordinal:06d}-attempt-{attempt}"
            os.replace(temp, final)
            _fsync_dir(self.root)
        except OSError as error:
            shutil.rmtree(temp, ignore_errors=True)
            raise OutboxError(f"cannot write attempt {attempt}'s results into the outbox "
                              f"{self.root}: {error.strerror or error}") from None
        except BaseException:
            shutil.rmtree(temp, ignore_errors=True)
            raise
        return Item(final, ordinal, attempt)

    def delivered(self, item: Item) -> None:
        """The server stored ``item``: remove it (renamed out of the pattern first, so a crash
        mid-removal leaves a temp folder, not half an item)."""
        doomed = self.root / f"{_TEMP_PREFIX}delivered-{item.path.name}"
        os.replace(item.path, doomed)
        shutil.rmtree(doomed, ignore_errors=True)

    def failed(self, item: Item, why: str) -> Item:
        """The server refused ``item`` for good: move it under ``failed/`` with ``why.txt``
        (never deleted: a person decides what to do with it); the moved Item."""
        folder = self.root / FAILED_DIR
        folder.mkdir(exist_ok=True)
        _write(item.path / WHY_FILE, (why.rstrip() + "\n").encode("utf-8"))
        target = folder / item.path.name
        os.replace(item.path, target)
        _fsync_dir(folder)
        return Item(target, item.ordinal, item.attempt)
