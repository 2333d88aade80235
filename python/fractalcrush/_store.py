"""The sample file: a versioned container with a SHA-256 checksum, written atomically.

Layout: ``MAGIC``, format version (uint32 LE), header length (uint64 LE), a JSON header, the
arrays' raw little-endian bytes, and the SHA-256 of everything before it. A file is read whole
and verified before anything is built from it, so a truncated, corrupted or foreign file raises
`SampleFileError` and loads nothing.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import struct
import tempfile
from pathlib import Path

import numpy as np

MAGIC = b"FRACTALCRUSH SAMPLE\n"
VERSION = 1
_DIGEST = 32


class SampleFileError(ValueError):
    """A sample file that is truncated, corrupted, of another format or of another version."""


def write(path: str | os.PathLike, header: dict, arrays: dict[str, np.ndarray]) -> None:
    """Write atomically: a temporary file in the same folder, flushed to disk, then renamed over
    `path`, so a crash during a save never destroys the previous file."""
    path = Path(path)
    specs, blobs, offset = [], [], 0
    for name, a in arrays.items():
        a = np.ascontiguousarray(a)
        le = a.astype(a.dtype.newbyteorder("<"), copy=False)
        raw = le.tobytes()
        specs.append(
            {
                "name": name,
                "dtype": le.dtype.str,
                "shape": list(a.shape),
                "offset": offset,
                "nbytes": len(raw),
            }
        )
        blobs.append(raw)
        offset += len(raw)
    head = json.dumps({**header, "arrays": specs}, sort_keys=True).encode()
    digest = hashlib.sha256()
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "wb") as fh:
            for chunk in (MAGIC, struct.pack("<IQ", VERSION, len(head)), head, *blobs):
                fh.write(chunk)
                digest.update(chunk)
            fh.write(digest.digest())
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def read(path: str | os.PathLike) -> tuple[dict, dict[str, np.ndarray]]:
    data = Path(path).read_bytes()
    where = f"{os.fspath(path)!r}"
    if not data.startswith(MAGIC):
        raise SampleFileError(f"{where} is not a fractalcrush sample file")
    fixed = len(MAGIC) + 12
    if len(data) < fixed + _DIGEST:
        raise SampleFileError(f"{where} is truncated ({len(data)} bytes)")
    version, head_len = struct.unpack("<IQ", data[len(MAGIC) : fixed])
    if version != VERSION:
        raise SampleFileError(
            f"{where} has format version {version}; this fractalcrush reads version {VERSION}"
        )
    body, digest = data[:-_DIGEST], data[-_DIGEST:]
    if hashlib.sha256(body).digest() != digest:
        raise SampleFileError(f"{where} is corrupted or truncated (checksum mismatch)")
    try:
        header = json.loads(body[fixed : fixed + head_len])
        start = fixed + head_len
        arrays = {}
        for spec in header.pop("arrays"):
            lo = start + spec["offset"]
            buf = body[lo : lo + spec["nbytes"]]
            a = np.frombuffer(buf, dtype=np.dtype(spec["dtype"])).reshape(spec["shape"])
            arrays[spec["name"]] = a.astype(a.dtype.newbyteorder("="))
    except (ValueError, KeyError, TypeError) as e:
        raise SampleFileError(f"{where} has a malformed header: {e}") from None
    return header, arrays
