"""The ``.npz`` file an Environment is saved in: what it holds, how it is written, read and hashed.

A file is a zip of ``.npy`` arrays (one ``header``, JSON bytes, and the geometry), written whole
or not at all by :func:`write`, either compressed or stored with every array's data on a
64-byte boundary of the file so that :func:`read_arrays` maps it and uses the arrays where they
lie. :func:`hash_geometry` is the content hash a header carries and a load checks.
:func:`checked_derived` decides whether the structures derived from the geometry that a cache
file carries along (:data:`DERIVED_ARRAYS`, the corner strips, the bare rock's
:data:`BOUNDS`) may be used as they are. The Environment itself, which builds the header and
the arrays, is :mod:`simulator.environment.mesh`.
"""

from __future__ import annotations

import hashlib
import json
import math
import mmap
import os
import struct
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from simulator.environment.surface import Surface

FILE_FORMAT = "soe-environment"
FILE_VERSION = 1

# The per-vertex structures derived from the geometry that a cache file may carry along
# (Environment.save(derived=True)), with their dtypes and whether they are per vertex (n),
# (n, 3), or a CSR (ptr, idx) pair.
DERIVED_ARRAYS = {
    "rest_normals": np.float64, "vertex_area": np.float64, "vf_ptr": np.int64, "vf_idx": np.int32,
    "vv_ptr": np.int64, "vv_idx": np.int32, "seg_touch_ptr": np.int64, "seg_touch_idx": np.int32,
}
# The bounds kept current with the vertices, (c, 3) per cluster, (b, 3) per block, (k, 3) per
# segment, float64 m. A cache file with no concrete also carries them for its bare rock, as
# "rest_" + name, among its derived structures.
BOUNDS = ("cluster_lo", "cluster_hi", "block_lo", "block_hi", "seg_lo", "seg_hi")

# the fixed part of a zip member's local header (APPNOTE.TXT 4.3.7): signature, 22 bytes of
# versions, flags, dates, CRC and sizes (the central directory's copies are used), name length
# and extra field length
_LOCAL_HEADER = struct.Struct("<4s22xHH")

# Where a stored member's array data starts in a file written by :func:`_save_stored`: a
# multiple of this many bytes (the .npy header is padded to 64 bytes too), so the array can be
# used where it lies in the mapped file.
_ALIGN = 64
# The zip extra-field record that pads a local header to that boundary (an ID no zip tool
# assigns, as Android's zipalign uses; readers skip records they do not know).
_PAD_RECORD = 0xD935
# zipfile's zip64 record in every local header of a member written with force_zip64 (id, size,
# two 8-byte sizes).
_ZIP64_LOCAL = 20


def write(path: Path, arrays: dict[str, np.ndarray], compress: bool) -> None:
    """Write ``arrays`` to the ``.npz`` at ``path``, whole or not at all: compressed, or (for a
    cache that is loaded often) stored and aligned for :func:`read_arrays` to map."""
    # written beside it and renamed over it: a file is never seen half written, and a
    # process that has the old one mapped (see read_arrays) keeps reading the old one whole
    partial = path.with_name(f".{path.name}.{os.getpid()}.part")
    try:
        with open(partial, "wb") as handle:
            if compress:
                np.savez_compressed(handle, **arrays)
            else:
                _save_stored(handle, arrays)
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)


def _save_stored(handle: Any, arrays: dict[str, np.ndarray]) -> None:
    """``numpy.savez`` to the open binary file ``handle``: an uncompressed ``.npz`` that numpy
    and every zip reader read as usual, with each member's array data starting on an
    :data:`_ALIGN`-byte boundary of the file (a padding record in its local header's extra
    field), where :func:`read_arrays` maps it instead of reading it."""
    with zipfile.ZipFile(handle, mode="w", compression=zipfile.ZIP_STORED, allowZip64=True) as archive:
        for key, value in arrays.items():
            array = np.ascontiguousarray(value)
            info = zipfile.ZipInfo(key + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_STORED
            data_at = handle.tell() + _LOCAL_HEADER.size + len(info.filename.encode()) + _ZIP64_LOCAL + 4
            pad = -data_at % _ALIGN
            info.extra = struct.pack("<HH", _PAD_RECORD, pad) + bytes(pad)
            with archive.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, array, allow_pickle=False)


def read_arrays(path: Path) -> dict[str, np.ndarray]:
    """Every array of the ``.npz`` at ``path``, by name, as :func:`numpy.load` gives them.

    The file is mapped (privately: writing to an array changes only this process's copy of
    the pages written). A member stored uncompressed whose data lies on its dtype's alignment
    (every member of a file :func:`_save_stored` wrote) is used where it lies, and one that
    does not is copied out of the mapping; either way its CRC-32 is checked against the zip
    directory as zipfile checks it. Any other member goes through numpy.load. Raises what
    numpy.load raises for a file that is not a sound ``.npz``, and ValueError for a member
    whose CRC or size is wrong.
    """
    arrays = {}
    with np.load(path, allow_pickle=False) as data:
        stored = {info.filename: info for info in data.zip.infolist()}
        size = os.fstat(data.fid.fileno()).st_size
        mapped = mmap.mmap(data.fid.fileno(), 0, access=mmap.ACCESS_COPY) if size else None
        for key in data.files:
            info = stored.get(key + ".npy")
            array = _read_stored(data.fid, mapped, info) if info is not None and mapped is not None else None
            arrays[key] = data[key] if array is None else array
    return arrays


def _read_stored(handle: Any, mapped: mmap.mmap, info: zipfile.ZipInfo) -> np.ndarray | None:
    """The array of the stored ``.npy`` member ``info`` of the open zip ``handle``, mapped as
    ``mapped``, its CRC-32 checked; None for a member this does not read (compressed,
    encrypted, Fortran-ordered, an object or an unusual ``.npy`` version), which numpy.load
    then reads."""
    if info.compress_type != zipfile.ZIP_STORED or info.flag_bits & 0x1:
        return None
    handle.seek(info.header_offset)
    signature, name_length, extra_length = _LOCAL_HEADER.unpack(handle.read(_LOCAL_HEADER.size))
    if signature != b"PK\x03\x04":
        raise zipfile.BadZipFile(f"bad local header of member {info.filename!r}")
    handle.seek(name_length + extra_length, 1)
    start = handle.tell()
    version = np.lib.format.read_magic(handle)
    if version == (1, 0):
        shape, fortran_order, dtype = np.lib.format.read_array_header_1_0(handle)
    elif version == (2, 0):
        shape, fortran_order, dtype = np.lib.format.read_array_header_2_0(handle)
    else:
        return None
    if fortran_order or dtype.hasobject or dtype.itemsize == 0:
        return None
    header_length = handle.tell() - start
    count = math.prod(shape)
    nbytes = count * dtype.itemsize
    if header_length + nbytes != info.file_size:
        raise ValueError(f"member {info.filename!r} is {info.file_size} bytes, its header describes "
                         f"{header_length + nbytes}")
    if start + info.file_size > len(mapped):
        raise EOFError(f"member {info.filename!r} is cut short")
    at = start + header_length
    with memoryview(mapped) as view:
        crc = zlib.crc32(view[at:at + nbytes], zlib.crc32(view[start:at]))
    if crc != info.CRC:
        raise zipfile.BadZipFile(f"bad CRC-32 for member {info.filename!r}")
    array = np.frombuffer(mapped, dtype=dtype, count=count, offset=at).reshape(shape)
    return array if array.flags.aligned else array.copy()


def hash_geometry(surface: Surface) -> str:
    """The content hash of ``surface``: sha256 of the file format, the geometry, the regions and
    the unwrapped coordinates, hex (what a header carries; concrete never enters it)."""
    digest = hashlib.sha256()
    digest.update(f"{FILE_FORMAT}/{FILE_VERSION}".encode())
    for array in (surface.vertices, surface.faces, surface.region_id, surface.chainage, surface.girth):
        digest.update(str(array.shape).encode())
        digest.update(np.ascontiguousarray(array))  # its bytes, without a copy
    digest.update(json.dumps(list(surface.region_names)).encode())
    return digest.hexdigest()


def checked_derived(info: Any, arrays: dict[str, np.ndarray], key: str, n: int, m: int, k: int,
                    clusters: int, blocks: int) -> dict[str, Any] | None:
    """The derived structures of a file when they were built by the code ``key`` names and are
    whole and in range (so no kernel can index outside an array), with its bare rock's bounds
    (finite, lo <= hi) under "rest_bounds" when it has them; None to rebuild them.

    info : the header's "derived" entry;  arrays : the file's arrays (:func:`read_arrays`)
    n, m, k, clusters, blocks : the counts of vertices, triangles, segments, clusters and
    blocks of the geometry the file holds
    """
    if not isinstance(info, dict) or info.get("key") != key or any(a not in arrays for a in DERIVED_ARRAYS):
        return None
    out = {name: arrays[name] for name in DERIVED_ARRAYS}
    if any(out[name].dtype != dtype for name, dtype in DERIVED_ARRAYS.items()):
        return None
    if (out["rest_normals"].shape != (n, 3) or out["vertex_area"].shape != (n,)
            or not np.isfinite(out["rest_normals"]).all() or not np.isfinite(out["vertex_area"]).all()):
        return None
    for ptr, idx, rows, bound in (("vf_ptr", "vf_idx", n, m), ("vv_ptr", "vv_idx", n, n),
                                  ("seg_touch_ptr", "seg_touch_idx", k, m)):
        p, i = out[ptr], out[idx]
        if (p.shape != (rows + 1,) or i.ndim != 1 or p[0] != 0 or p[-1] != len(i) or (np.diff(p) < 0).any()
                or (len(i) and (i.min() < 0 or i.max() >= bound))):
            return None
    corners = arrays.get("corners")
    if corners is None or corners.dtype != np.bool_ or corners.shape != (n,):
        return None
    out["corners"] = corners
    lengths = info.get("edge_length")
    if (not isinstance(lengths, dict) or set(lengths) != {"min", "median", "mean", "max"}
            or not all(isinstance(x, float) and math.isfinite(x) for x in lengths.values())):
        return None
    out["edge_length"] = lengths
    saved = ["rest_" + name in arrays for name in BOUNDS]
    if all(saved):
        rows = (clusters,) * 2 + (blocks,) * 2 + (k,) * 2
        bounds = tuple(arrays["rest_" + name] for name in BOUNDS)
        if any(b.dtype != np.float64 or b.shape != (r, 3) or not np.isfinite(b).all()
               for b, r in zip(bounds, rows, strict=True)):
            return None
        if any((bounds[i] > bounds[i + 1]).any() for i in (0, 2, 4)):
            return None
        out["rest_bounds"] = bounds
    elif any(saved):
        return None
    return out
