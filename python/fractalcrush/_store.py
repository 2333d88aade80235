"""The sample file, and every other way a sample's state leaves or enters the engine.

Layout: ``MAGIC``, the state version (uint32 LE), the header length (uint64 LE), a JSON header
(the engine's scalars and the place of each array), the arrays' little-endian bytes, each at
an offset that is a multiple of 64, and the SHA-256 of everything before it. The schema of the
arrays is the engine's (``_core.STATE_ARRAYS``), written once in Rust.

Saving streams: each array is asked of the engine in chunks and written as it comes, so a save
holds no second copy of the sample; the whole save (and a pickle's state) is one call of the
engine (`Engine.reading`), which no call can change meanwhile, so it is one state.

Loading maps the file: the checksum is computed over the mapping (for a large file on a second
thread while the engine rebuilds, joined before the load returns), every array's place and
length is checked against the file's size, and the engine reads the arrays in place, rebuilding
and checking everything derived from them (see the Rust module ``state``). A file that fails
any check raises `SampleFileError` naming what is wrong (a file that fails its checksum is
refused as corrupted, whatever else is wrong with it), and nothing is built.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import mmap
import os
import stat
import struct
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np

from . import _core
from ._core import SampleFileError

__all__ = ["SampleFileError", "engine_from", "load", "save", "state_of", "write_state"]

MAGIC = b"FRACTALCRUSH SAMPLE\n"
VERSION = _core.STATE_VERSION
#: Versions this reads: 3 is 4 without per-triangle materials (arrays `materials` and
#: `material_map`, absent there, mean one material, the scalars m, a, sigma0); 4 is 5 without
#: what `Sample.at_increment` reads (each row's width, the generator's position after each
#: increment, the events' stress, the class sampler's passes).
READABLE = (3, 4, VERSION)
_REPLAY = ("history_row_width", "history_word_pos", "history_event_stress", "class_passes")
#: Arrays that a version cannot hold (an empty one says nothing, and is allowed).
_NOT_IN_VERSION = {3: ("materials", "material_map", *_REPLAY), 4: _REPLAY}
FORMAT = "fractalcrush.sample"
_FIXED = len(MAGIC) + 12
_DIGEST = 32
_ALIGN = 64
#: Elements per chunk handed out by the engine while saving (4-8 MB).
_CHUNK = 1 << 20
#: A header is a few kilobytes; a larger one is not a header this package wrote.
_MAX_HEADER = 1 << 20
_SCHEMA = dict(_core.STATE_ARRAYS)


def _chunks(engine: _core.Engine, name: str, length: int) -> Iterator[np.ndarray]:
    for start in range(0, length, _CHUNK):
        yield engine.state_chunk(name, start, min(start + _CHUNK, length))


def _header(scalars: dict, lengths: list[tuple[str, int]]) -> bytes:
    from ._core import __version__

    specs, offset = [], 0
    for name, n in lengths:
        dtype = _SCHEMA[name]
        specs.append({"name": name, "dtype": dtype, "length": n, "offset": offset})
        offset += -(-(n * np.dtype(dtype).itemsize) // _ALIGN) * _ALIGN
    head = {"format": FORMAT, "package_version": __version__, "scalars": scalars, "arrays": specs}
    text = json.dumps(head, sort_keys=True).encode()
    # Pad so that the arrays start at a multiple of 64 bytes from the start of the file.
    return text + b" " * (-(_FIXED + len(text)) % _ALIGN)


def _write(path: str | os.PathLike, scalars: dict, arrays: list[tuple[str, int, Iterable]]) -> None:
    """Write atomically: a temporary file in the same folder, flushed to disk, then renamed over
    `path`, so a crash during a save never destroys the previous file. `arrays` holds (name,
    length, chunks) with the chunks produced as they are written."""
    path = Path(path)
    head = _header(scalars, [(name, n) for name, n, _ in arrays])
    digest = hashlib.sha256()
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    try:
        # mkstemp makes the file private (0600); a saved sample is an ordinary file
        umask = os.umask(0o022)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        with os.fdopen(fd, "wb") as fh:

            def put(data) -> None:
                fh.write(data)
                digest.update(data)

            put(MAGIC + struct.pack("<IQ", VERSION, len(head)) + head)
            for name, n, chunks in arrays:
                dtype = np.dtype(_SCHEMA[name])
                for chunk in chunks:
                    put(memoryview(np.ascontiguousarray(chunk, dtype=dtype)).cast("B"))
                put(b"\0" * (-(n * dtype.itemsize) % _ALIGN))
            fh.write(digest.digest())
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def save(path: str | os.PathLike, engine: _core.Engine) -> None:
    """Write `engine`'s state to `path` atomically, the arrays streamed from the engine in
    chunks (no second copy of the sample), all in one call of the engine (one state)."""

    def write() -> None:
        arrays = []
        for name, _ in _core.STATE_ARRAYS:
            n = engine.state_len(name)
            arrays.append((name, n, _chunks(engine, name, n)))
        _write(path, engine.state_scalars(), arrays)

    engine.reading(write)


def write_state(path: str | os.PathLike, state: dict) -> None:
    """Write a state dict (`state_of`'s form) to `path` as `save` would, whatever it holds:
    for tools and tests that make files by hand."""
    arrays = [(name, len(a), [a]) for name, a in state["arrays"].items()]
    _write(path, state["scalars"], arrays)


def load(path: str | os.PathLike) -> _core.Engine:
    """Read a file written by `save` and rebuild its engine (see the module doc)."""
    where = repr(os.fspath(path))
    st = os.stat(path)
    if not stat.S_ISREG(st.st_mode):
        # /dev/zero would be read for ever, a FIFO would block: only regular files hold samples.
        raise SampleFileError(f"{where} is not a regular file")
    if st.st_size < _FIXED + _DIGEST:
        raise SampleFileError(f"{where} is not a fractalcrush sample file ({st.st_size} bytes)")
    with open(path, "rb") as fh:
        mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
        arrays: dict = {}
        try:
            version, head_len = _fixed(mm, where)
            with _checksum(mm, where) as verify:
                try:
                    scalars, arrays = _parse(mm, where, version, head_len)
                    engine = _core.Engine.from_state(scalars, arrays)
                except Exception:
                    verify()  # a corrupted file is refused as such, whatever else failed
                    raise
                verify()
            return engine
        finally:
            arrays.clear()  # the engine copied what it keeps: release the views
            with contextlib.suppress(BufferError):
                # (views still held by a traceback: the mapping closes when they go)
                mm.close()


#: Bytes of a file below which its checksum is computed before the engine reads it, on the
#: calling thread; above, on a second thread while the engine rebuilds the sample (both
#: read the mapping; a thread costs more than it saves on a small file).
CHECKSUM_THREAD_BYTES = 1 << 24


@contextlib.contextmanager
def _checksum(data: mmap.mmap, where: str) -> Iterator[Callable[[], None]]:
    """The SHA-256 of everything before the file's last 32 bytes, against them: yields a
    function that raises `SampleFileError` unless they agree. A large file is hashed on a
    thread of its own, started here and joined before the block is left (even on an
    exception: no thread outlives a load), so that the hash, which cannot be split, overlaps
    the engine's rebuild (which releases the GIL)."""
    body_end = len(data) - _DIGEST
    result: dict = {}
    stop = threading.Event()

    def digest() -> None:
        try:
            h = hashlib.sha256()
            with memoryview(data) as view:
                for start in range(0, body_end, _HASH_CHUNK):
                    if stop.is_set():
                        return
                    h.update(view[start : min(start + _HASH_CHUNK, body_end)])
            result["ok"] = h.digest() == data[body_end:]
        except BaseException as e:  # (re-raised by verify on the calling thread)
            result["error"] = e

    def verify() -> None:
        if thread is not None:
            thread.join()
        if "error" in result:
            raise result["error"]
        if not result.get("ok"):
            # (from None: what the engine made of a corrupted file is beside the point)
            raise SampleFileError(
                f"{where} is corrupted or truncated (checksum mismatch)"
            ) from None

    thread: threading.Thread | None = None
    if body_end < CHECKSUM_THREAD_BYTES:
        digest()
        verify()
    else:
        thread = threading.Thread(target=digest, name="fractalcrush-checksum")
        thread.start()
    try:
        yield verify
    finally:
        if thread is not None:
            stop.set()  # (the block failed or verified: either way, hash no further)
            thread.join()


#: Bytes hashed per call (the GIL is released meanwhile).
_HASH_CHUNK = 1 << 24


def _fixed(data: mmap.mmap, where: str) -> tuple[int, int]:
    """The magic, the version and the header's length, checked."""
    if data[: len(MAGIC)] != MAGIC:
        raise SampleFileError(f"{where} is not a fractalcrush sample file")
    version, head_len = struct.unpack("<IQ", data[len(MAGIC) : _FIXED])
    if version not in READABLE:
        raise SampleFileError(
            f"{where} has format version {version}; this fractalcrush reads versions "
            f"{', '.join(map(str, READABLE))}"
        )
    if head_len > min(_MAX_HEADER, len(data) - _DIGEST - _FIXED):
        raise SampleFileError(f"{where}: header length {head_len} does not fit the file")
    return version, head_len


def _parse(
    data: mmap.mmap, where: str, version: int, head_len: int
) -> tuple[dict, dict[str, np.ndarray]]:
    body_end = len(data) - _DIGEST
    try:
        header = json.loads(data[_FIXED : _FIXED + head_len])
    except (ValueError, RecursionError) as e:
        raise SampleFileError(f"{where}: header: {e}") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise SampleFileError(f"{where} is not a fractalcrush sample")
    scalars, specs = header.get("scalars"), header.get("arrays")
    if not isinstance(scalars, dict) or not isinstance(specs, list):
        raise SampleFileError(f"{where}: header: scalars or arrays missing")
    start = _FIXED + head_len
    arrays: dict[str, np.ndarray] = {}
    for spec in specs:
        name = spec.get("name") if isinstance(spec, dict) else None
        if name not in _SCHEMA or name in arrays:
            raise SampleFileError(f"{where}: array {name!r} is unknown or repeated")
        dtype, n, offset = spec.get("dtype"), spec.get("length"), spec.get("offset")
        if dtype != _SCHEMA[name]:
            raise SampleFileError(f"{where}: {name}: element type {dtype!r}, not {_SCHEMA[name]}")
        item = np.dtype(dtype).itemsize
        ok = (
            all(type(v) is int for v in (n, offset))
            and n >= 0
            and offset >= 0
            and (start + offset) % item == 0
            and start + offset + n * item <= body_end
        )
        if not ok:
            raise SampleFileError(
                f"{where}: {name}: {n!r} elements at offset {offset!r} do not fit the file"
            )
        view = np.frombuffer(data, dtype=np.dtype(dtype), count=n, offset=start + offset)
        arrays[name] = view.astype(view.dtype.newbyteorder("="), copy=False)
    _check_version_fields(version, arrays, where, scalars)
    return scalars, arrays


def _check_version_fields(version: int, arrays: dict, where: str, scalars: dict) -> None:
    """Refuse arrays the file's version cannot hold, and a record that says it keeps its
    replay marks (``record_marks`` true) without them: such a file was written by no version.
    (A record restored from an older file and saved again says it has none: ``record_marks``
    false. Files of version 5 written before ``record_marks`` existed do not say: they load
    as they did, since a version-4 sample saved again by that code is a real one of them.)"""
    if (
        version >= 5  # (the first version to keep the marks)
        and scalars.get("record") is True
        and scalars.get("record_marks") is True
        and not len(arrays.get("history_word_pos", ()))
    ):
        raise SampleFileError(
            f"{where}: history_word_pos: missing, in a version {version} record, which keeps "
            "the generator's position after each increment (a damaged file)"
        )
    for name in _NOT_IN_VERSION.get(version, ()):
        if len(arrays.get(name, ())):
            why = (
                "no record for at_increment"
                if name in _REPLAY
                else "one material, the scalars m, a, sigma0"
            )
            raise SampleFileError(
                f"{where}: {name}: version {version} files hold no {name} ({why})"
            )


def state_of(engine: _core.Engine) -> dict:
    """The whole state as a dict of plain values and numpy arrays (for pickling), taken in one
    call of the engine (one state)."""

    def take() -> dict:
        arrays = {
            name: np.concatenate([np.zeros(0, t), *_chunks(engine, name, engine.state_len(name))])
            for name, t in _core.STATE_ARRAYS
        }
        return {"version": VERSION, "scalars": engine.state_scalars(), "arrays": arrays}

    return engine.reading(take)


def engine_from(state: dict) -> _core.Engine:
    """Rebuild an engine from `state_of`'s dict, with the checks of `load`."""
    if not isinstance(state, dict) or state.get("version") not in READABLE:
        raise SampleFileError(
            f"a pickled sample of another state version; this reads {', '.join(map(str, READABLE))}"
        )
    arrays = {
        name: np.ascontiguousarray(a, dtype=np.dtype(_SCHEMA[name]).newbyteorder("="))
        for name, a in state.get("arrays", {}).items()
        if name in _SCHEMA
    }
    _check_version_fields(state["version"], arrays, "a pickled sample", state.get("scalars", {}))
    return _core.Engine.from_state(state.get("scalars", {}), arrays)
