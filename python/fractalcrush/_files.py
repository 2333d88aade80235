"""Files the package reads from users and folders it writes into, shared by the run folder (the
command line), the history archive and the sweep store: the folder lock, temporary names, and
the one guarded reader every file the package reads goes through (`read_bytes`, `read_text`):
regular files only, opened non-blocking, and size-limited, so that a FIFO, a device or a link to
``/dev/zero`` is refused at once instead of blocking or filling memory.

Everything here raises `FileInputError` (a `ValueError`) or `FolderBusyError` (a
`RuntimeError`) with one line naming the path, so that callers report it as it is.
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import stat
from pathlib import Path

__all__ = [
    "MAX_TEXT_BYTES",
    "FileInputError",
    "FolderBusyError",
    "FolderLock",
    "read_bytes",
    "read_json",
    "read_text",
    "tmp_name",
]

#: A scene or a study is a few hundred bytes; anything above this is not one (and reading it
#: whole, a device such as /dev/zero for instance, would never end).
MAX_TEXT_BYTES = 1 << 20


class FolderBusyError(RuntimeError):
    """The folder is held by another live process (a run, or a sweep, writing into it)."""


class FileInputError(ValueError):
    """A file given as input (a scene, a study) that cannot be read as one: not a regular file,
    too large, not UTF-8."""


def tmp_name(path: Path) -> Path:
    """A temporary name beside `path`, unique to this writer (process id and 48 random bits),
    hidden (a leading dot, which Parquet and most readers skip) and ending in ``.tmp``: two
    writers never share one, and a writer's rename is atomic."""
    return path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(6)}.tmp")


def read_bytes(path: Path, what: str, *, limit: int, expect: str) -> bytes:
    """The bytes of `path`, a regular file of at most `limit` bytes. `what` names the file in
    errors ("the scene", "the run's record"), and `expect` says what was expected there ("a
    TOML file"). A FIFO or a device is refused without blocking: the file is opened non-blocking
    and checked on its descriptor (so it cannot be swapped in between), and at most `limit` + 1
    bytes are ever read, so a file that grows while read is refused too. A missing file is a
    `FileNotFoundError` (callers say what its absence means); every other failure is a
    `FileInputError` naming the path."""
    where = f"{what} {path}"
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise
    except OSError as e:
        raise FileInputError(f"cannot read {where}: {e.strerror or e}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file"
            raise FileInputError(f"{where} is {kind}: give {expect}")
        if st.st_size > limit:
            raise FileInputError(
                f"{where} is {st.st_size:,} bytes: {expect} of at most {limit:,} bytes is expected"
            )
        with os.fdopen(fd, "rb", closefd=False) as fh:
            data = fh.read(min(st.st_size, limit) + 1)  # (+1: one that grew)
    except OSError as e:
        raise FileInputError(f"cannot read {where}: {e.strerror or e}") from None
    finally:
        os.close(fd)
    if len(data) > limit:  # grew while read
        raise FileInputError(f"{where} is over {limit:,} bytes: not {expect}")
    return data


def read_text(path: Path, what: str, *, expect: str = "a TOML file") -> str:
    """The text of `path`, a regular file of at most `MAX_TEXT_BYTES` in UTF-8 (a byte-order
    mark is skipped, as Windows editors write one), read by `read_bytes`. `what` names the file
    in errors ("the scene", "the study"), `expect` what it should be ("a TOML file")."""
    try:
        data = read_bytes(path, what, limit=MAX_TEXT_BYTES, expect=expect)
    except FileNotFoundError as e:
        raise FileInputError(f"cannot read {what} {path}: {e.strerror or e}") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise FileInputError(
            f"{what} {path} is not UTF-8 text (byte {e.start}: {data[e.start : e.start + 1]!r})"
        ) from None


#: A run's record (run.json) is a few kilobytes, its scene's material maps included.
MAX_JSON_BYTES = 1 << 24


def read_json(path: Path, what: str) -> dict:
    """The JSON object in `path` (a run's ``run.json``), read by `read_bytes` (at most
    `MAX_JSON_BYTES`); anything else there (not JSON, not an object) is a `FileInputError`
    naming the file. A missing file is a `FileNotFoundError`."""
    import json

    data = read_bytes(path, what, limit=MAX_JSON_BYTES, expect="a JSON file")
    try:
        value = json.loads(data)
    except (ValueError, RecursionError) as e:  # (JSONDecodeError, UnicodeDecodeError)
        raise FileInputError(f"{what} {path} is not valid JSON: {e}") from None
    if not isinstance(value, dict):
        raise FileInputError(f"{what} {path} holds {type(value).__name__}, not a JSON object")
    return value


def _owner(path: Path) -> str:
    try:
        return path.read_text().strip() or "unknown"
    except OSError:
        return "unknown"


class FolderLock:
    """``FOLDER/.fractalcrush.lock``: an advisory lock (``flock``) on a file that holds the
    owning process id, so that a folder (a run's, a sweep store) is written by one process at a
    time. The kernel releases it when the owner dies, even by ``kill -9``, so a stale lock file
    is taken over rather than refused; a live owner is named in the refusal. `what` names the
    owner's kind in it ("run", "sweep")."""

    NAME = ".fractalcrush.lock"

    def __init__(self, folder: Path, what: str = "run") -> None:
        self.folder = Path(folder)
        self.path = self.folder / self.NAME
        self.what = what
        self.fd: int | None = None

    def __enter__(self) -> FolderLock:
        try:
            import fcntl
        except ImportError:  # no flock (Windows): a file created exclusively, never taken over
            return self._exclusive()
        for _ in range(10):
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
            except OSError as e:
                raise FolderBusyError(f"cannot write {self.path}: {e.strerror or e}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as e:
                os.close(fd)
                if e.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                    raise FolderBusyError(f"cannot lock {self.path}: {e.strerror or e}") from None
                raise FolderBusyError(
                    f"{self.folder} is in use by a live {self.what} (process {_owner(self.path)}, "
                    f"lock file {self.path}): wait for it to end, or stop it"
                ) from None
            # The file may have been removed (by an owner leaving) between open and lock; the
            # lock is ours only if the path still names the file we locked.
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            self.fd = fd
            return self
        raise FolderBusyError(f"cannot lock {self.path}: it keeps being replaced")

    def _exclusive(self) -> FolderLock:
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            raise FolderBusyError(
                f"{self.folder} is in use by process {_owner(self.path)} (lock file "
                f"{self.path}); if that {self.what} is gone, remove the lock file"
            ) from None
        except OSError as e:
            raise FolderBusyError(f"cannot write {self.path}: {e.strerror or e}") from None
        os.write(fd, f"{os.getpid()}\n".encode())
        self.fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self.fd is not None:
            with contextlib.suppress(OSError):
                os.unlink(self.path)
            os.close(self.fd)
            self.fd = None
