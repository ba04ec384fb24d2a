"""Checkpoints: a session's state at a step, written so that another process can go on from it.

A session is a pure function of (scenario, seed, controls), so a replay can start at any step
if it is given the state the session had there. :meth:`simulator.session.Session.checkpoint`
writes that state and :meth:`~simulator.session.Session.from_checkpoint` sets up a session
from the log's header and goes on from it, bit for bit as the session that wrote it did.

A checkpoint holds only the state that cannot be rebuilt: the concrete on every vertex (its
thickness, the fresh layer and when that was brought up to date), the random generator, the
robot's joints, carrier and latches, the running totals, the arrivals bottom_up_score ranks,
the washed vertices, the rules' last evaluation and summary. Everything derived from those
(vertex positions, normals, bounds, the contact check's chunks and memo, the deposit's
candidate lists and every workspace) is built again from them, so a checkpoint of a
ten-minute session on the default tunnel is about a megabyte.

A checkpoint comes from a station, so it is untrusted input: it is a zlib-compressed JSON
document and raw little-endian arrays, byte-shuffled (never pickle); every value is checked
for its type, range and shape before it is used, on a session just set up that is handed out
only once all of them passed, and nothing that indexes memory in a compiled kernel is taken
from it. A bad one raises :class:`CheckpointError`, naming the field.
"""

from __future__ import annotations

import json
import math
import struct
import zlib
from typing import Any

import numpy as np

CHECKPOINT_FORMAT = 1
# The arrays a checkpoint may hold, by numpy dtype string (little-endian, no objects).
_DTYPES = {"<f8": np.float64, "<i8": np.int64, "<i4": np.int32, "|b1": np.bool_}
# Bound on a checkpoint's decompressed size: a session on a 2 M-vertex tunnel fully sprayed
# holds about 100 MB; a corrupt or hostile one must not make the reader allocate more.
MAX_CHECKPOINT_BYTES = 256 * 1024 * 1024
_LENGTH = struct.Struct("<Q")
# zlib's level: the arrays are mostly float64, which no level packs much, and a station writes
# its checkpoints between two steps; level 1 measured several times quicker than level 6 for
# about 2 % more bytes (bench/RESULTS.md).
COMPRESSION_LEVEL = 1


def _shuffle(array: np.ndarray) -> bytes:
    """The array's bytes by significance: every element's first byte, then every second one,
    and so on (HDF5's shuffle filter). Neighbouring values share their high bytes, so zlib
    packs the float arrays a tenth smaller and the index lists to almost nothing."""
    return np.ascontiguousarray(array).view(np.uint8).reshape(-1, array.dtype.itemsize).T.tobytes()


def _unshuffle(data: memoryview, dtype: np.dtype) -> np.ndarray:
    """The (k,) array of ``dtype`` whose :func:`_shuffle` is ``data``."""
    planes = np.frombuffer(data, dtype=np.uint8).reshape(dtype.itemsize, -1)
    return np.ascontiguousarray(planes.T).view(dtype).reshape(-1)


class CheckpointError(ValueError):
    """A checkpoint that cannot be read or does not fit the session; says which field."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"checkpoint {field}: {message}")
        self.field = field


class StateWriter:
    """Collects a checkpoint's values (JSON-ready) and arrays under dotted names."""

    def __init__(self) -> None:
        self.values: dict[str, Any] = {}
        self._arrays: list[tuple[str, np.ndarray]] = []

    def value(self, name: str, value: Any) -> None:
        """A number, string, bool, None, or a list or dict of those."""
        self.values[name] = value

    def array(self, name: str, array: np.ndarray) -> None:
        """An array, kept as it is now (copied when encoded)."""
        self._arrays.append((name, np.ascontiguousarray(array)))

    def sparse(self, name: str, array: np.ndarray, rest: float | bool = 0) -> None:
        """A (n,) array by the entries that differ from ``rest`` (most of a tunnel is bare)."""
        index = np.flatnonzero(array != rest)
        self.array(f"{name}.index", index.astype(np.int32))
        self.array(f"{name}.values", array[index])

    def encode(self) -> bytes:
        """The checkpoint's bytes."""
        table = {}
        chunks = []
        offset = 0
        for name, array in self._arrays:
            little = array.dtype.newbyteorder("<")
            data = _shuffle(np.ascontiguousarray(array, dtype=little))
            table[name] = {"dtype": little.str, "shape": list(array.shape), "offset": offset, "nbytes": len(data)}
            chunks.append(data)
            offset += len(data)
        document = json.dumps({"format": CHECKPOINT_FORMAT, "values": self.values, "arrays": table},
                              sort_keys=True, allow_nan=True).encode()
        return zlib.compress(_LENGTH.pack(len(document)) + document + b"".join(chunks), COMPRESSION_LEVEL)


class StateReader:
    """A decoded checkpoint, read field by field with checks; every failure is a
    :class:`CheckpointError` that names the field."""

    def __init__(self, data: bytes) -> None:
        try:
            decompressor = zlib.decompressobj()
            raw = decompressor.decompress(data, MAX_CHECKPOINT_BYTES)
            if decompressor.unconsumed_tail:
                raise CheckpointError("size", f"more than {MAX_CHECKPOINT_BYTES:,} bytes unpacked")
        except zlib.error:
            raise CheckpointError("data", "does not decompress") from None
        if len(raw) < _LENGTH.size:
            raise CheckpointError("data", "too short")
        (length,) = _LENGTH.unpack_from(raw)
        if length > len(raw) - _LENGTH.size:
            raise CheckpointError("data", "the document runs past the end")
        try:
            document = json.loads(raw[_LENGTH.size:_LENGTH.size + length])
        except (UnicodeDecodeError, ValueError, RecursionError):
            raise CheckpointError("data", "the document is not JSON") from None
        if not isinstance(document, dict) or document.get("format") != CHECKPOINT_FORMAT:
            raise CheckpointError("format", f"not format {CHECKPOINT_FORMAT}")
        values, table = document.get("values"), document.get("arrays")
        if not isinstance(values, dict) or not isinstance(table, dict):
            raise CheckpointError("data", "no values or arrays")
        self._values: dict[str, Any] = values
        self._table: dict[str, Any] = table
        self._blob = memoryview(raw)[_LENGTH.size + length:]

    def contents(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """Every value and array as written, unchecked (for tools that look inside a checkpoint)."""
        arrays = {name: _unshuffle(self._blob[e["offset"]:e["offset"] + e["nbytes"]], np.dtype(e["dtype"]))
                  .reshape(e["shape"]) for name, e in self._table.items()}
        return dict(self._values), arrays

    # --- values ---------------------------------------------------------------------------

    def _get(self, name: str) -> Any:
        if name not in self._values:
            raise CheckpointError(name, "missing")
        return self._values[name]

    def number(self, name: str, *, low: float = -math.inf, high: float = math.inf, finite: bool = True) -> float:
        """A float (an int is taken) in [low, high]."""
        value = self._get(name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise CheckpointError(name, f"expected a number, got {value!r}")
        value = float(value)
        if math.isnan(value) and not finite:
            return value
        if (finite and not math.isfinite(value)) or not low <= value <= high:
            raise CheckpointError(name, f"{value!r} is out of range")
        return value

    def numbers(self, name: str, count: int, *, finite: bool = True) -> list[float]:
        """A list of ``count`` floats (nan and inf allowed unless ``finite``)."""
        value = self._get(name)
        if not (isinstance(value, list) and len(value) == count and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and (math.isfinite(v) or not finite)
                for v in value)):
            raise CheckpointError(name, f"expected {count} numbers, got {value!r}")
        return [float(v) for v in value]

    def whole(self, name: str, *, low: int = 0, high: int = 2 ** 62) -> int:
        """An int in [low, high]."""
        value = self._get(name)
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise CheckpointError(name, f"expected a whole number in {low} .. {high}, got {value!r}")
        return value

    def flag(self, name: str) -> bool:
        value = self._get(name)
        if not isinstance(value, bool):
            raise CheckpointError(name, f"expected true or false, got {value!r}")
        return value

    def text(self, name: str, *, optional: bool = False) -> str | None:
        value = self._get(name)
        if value is None and optional:
            return None
        if not isinstance(value, str):
            raise CheckpointError(name, f"expected text, got {value!r}")
        return value

    def raw(self, name: str) -> Any:
        """The value as the JSON held it (for a caller that checks it itself)."""
        return self._get(name)

    # --- arrays ---------------------------------------------------------------------------

    def array(self, name: str, dtype: Any, shape: tuple[int, ...] | None = None, *,
              finite: bool = True) -> np.ndarray:
        """An array of ``dtype`` (and ``shape`` where given; a (k,) one otherwise), a copy."""
        entry = self._table.get(name)
        if not isinstance(entry, dict):
            raise CheckpointError(name, "missing")
        want = np.dtype(dtype).newbyteorder("<").str if np.dtype(dtype).byteorder != "|" else np.dtype(dtype).str
        if entry.get("dtype") != want or want not in _DTYPES:
            raise CheckpointError(name, f"expected {np.dtype(dtype).name}, got {entry.get('dtype')!r}")
        got = entry.get("shape")
        if not isinstance(got, list) or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0
                                                for n in got):
            raise CheckpointError(name, f"bad shape {got!r}")
        if shape is not None and tuple(got) != tuple(shape):
            raise CheckpointError(name, f"expected shape {tuple(shape)}, got {tuple(got)}")
        if shape is None and len(got) != 1:
            raise CheckpointError(name, f"expected a list, got shape {tuple(got)}")
        offset, nbytes = entry.get("offset"), entry.get("nbytes")
        itemsize = np.dtype(_DTYPES[want]).itemsize
        if (not isinstance(offset, int) or not isinstance(nbytes, int) or offset < 0
                or nbytes != itemsize * math.prod(got) or offset + nbytes > len(self._blob)):
            raise CheckpointError(name, "the array's bytes are not where the table says")
        array = _unshuffle(self._blob[offset:offset + nbytes], np.dtype(want)).reshape(got).astype(dtype)
        if finite and array.dtype.kind == "f" and not np.isfinite(array).all():
            raise CheckpointError(name, "holds a value that is not finite")
        return array

    def index(self, name: str, size: int) -> np.ndarray:
        """A rising (k,) int32 list of places in 0 .. size - 1, as int64."""
        index = self.array(name, np.int32).astype(np.int64)
        if len(index) and (index[0] < 0 or index[-1] >= size or (np.diff(index) <= 0).any()):
            raise CheckpointError(name, f"indices must rise within 0 .. {size - 1}")
        return index

    def sparse(self, name: str, dtype: Any, size: int, *, rest: float | bool = 0,
               low: float = -math.inf, high: float = math.inf) -> np.ndarray:
        """A (size,) array written by :meth:`StateWriter.sparse`: its entries, each index once
        and in order, every other entry ``rest``; values outside [low, high] are refused."""
        index = self.index(f"{name}.index", size)
        values = self.array(f"{name}.values", dtype)
        if len(values) != len(index):
            raise CheckpointError(name, "as many values as indices expected")
        if len(values) and (values.min() < low or values.max() > high):
            raise CheckpointError(name, f"holds a value outside {low} .. {high}")
        out = np.full(size, rest, dtype=dtype)
        out[index] = values
        return out

