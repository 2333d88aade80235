"""Figures 12 and 13 of a run written out: matplotlib imported only when a figure is
drawn, and with both figures asked, the last drawn by a forked child beside the first, where
forking is safe."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from pathlib import Path

from ._common import DEFAULT_DPI, CliError, _atomic


def _figure12_source(sample, figures: dict):
    """What Figure 12 is drawn from: the sample itself up to `plot.VECTOR_LIMIT` triangles (a
    drawing of every triangle), above it a `plot.Picture` of it (no arrays kept), or None
    when Figure 12 is not asked for."""
    from .. import plot  # (numpy only: plot imports matplotlib inside its functions)

    if "12" not in figures["names"] or not sample.n_increments:
        return None
    if getattr(sample, "dimension", 2) == 3:
        return sample  # drawn as sections (fractalcrush.sections), whatever its size
    if sample.n_in_sample <= plot.VECTOR_LIMIT:
        return sample
    ext = figures["format"]
    dpi = figures["dpi"] or DEFAULT_DPI["12"]
    if ext != "png":
        print(
            f"fractalcrush: note: figure12.{ext} shows {sample.n_in_sample:,} "
            f"triangles as an embedded picture ({dpi} dpi); it is drawn as vectors "
            f"up to {plot.VECTOR_LIMIT:,} triangles",
            file=sys.stderr,
        )
    # One picture pixel per printed pixel of the axes (about 5.6 inches wide).
    return plot.Picture.of(sample, pixels=max(200, round(5.6 * dpi)))


def _write_figures(drawn, history, out: Path, figures: dict, k: float, e0: float) -> None:
    """Figures 12 (of `drawn`: a small sample or a `plot.Picture`) and 13 (of the history).
    matplotlib is imported here, and only when a figure is drawn. With both figures asked,
    the last is drawn by a forked copy of this process while this one draws the first (the
    two take about as long, and a machine has two cores more often than one); the copy hands
    back the file's bytes, and this process writes every file, in order."""
    if not len(history):
        return
    import matplotlib

    matplotlib.use("Agg")
    from .. import plot

    ext = figures["format"]

    def draw(name: str, fh) -> None:
        dpi = figures["dpi"] or DEFAULT_DPI[name]
        source = drawn if name == "12" else history
        if name == "12" and getattr(source, "dimension", 2) == 3:
            from .. import sections

            return sections.write_figure12(source, fh, fmt=ext, dpi=dpi)
        plot._write_figure(name, source, fh, fmt=ext, dpi=dpi, k=k, e0=e0)

    names = list(figures["names"])
    child = _fork(draw, names[-1]) if len(names) > 1 else None
    try:
        for name in names[:-1] if child is not None else names:
            with _atomic(out / f"figure{name}.{ext}") as fh:
                draw(name, fh)
        if child is not None:
            data = _join(child)
            child = None
            with _atomic(out / f"figure{names[-1]}.{ext}") as fh:
                fh.write(data)
    finally:
        if child is not None:
            _stop(child)


def _os_threads() -> frozenset[str] | None:
    """The ids of this process's threads as the operating system knows them (Linux:
    ``/proc/self/task``), native ones included (a thread pool of a compiled library, which
    `threading` does not see); None where that cannot be known."""
    try:
        return frozenset(os.listdir("/proc/self/task"))
    except OSError:
        return None


#: The threads of the process when this module was first imported, before it did anything:
#: the interpreter's and those its imports start (numpy's BLAS pool, which OpenBLAS stops
#: itself across a fork). The engine ends its own threads before it returns (a load's walk).
_THREADS_AT_IMPORT = _os_threads()


def _fork(draw, name: str):
    """``(pid, pipe, name)`` of a child process drawing figure `name` into memory, or None
    where forking is not safe: no fork, or threads that might hold a lock, Python's or native
    (an OS thread that was not there when this module was imported), or no way to know. The child
    sends ``b"+"`` and the file's bytes, ``b"!"`` if it was interrupted, or ``b"-"`` and its
    failure as one line."""
    threads = _os_threads()
    if (
        not hasattr(os, "fork")
        or threading.active_count() > 1
        or threads is None
        or _THREADS_AT_IMPORT is None
        or not threads <= _THREADS_AT_IMPORT
    ):
        return None
    read, send = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: draw, send, and leave without running the parent's clean-up
        os.close(read)
        status = 0
        try:
            import io

            buf = io.BytesIO()
            draw(name, buf)
            message = b"+" + buf.getvalue()
        except KeyboardInterrupt:  # (Ctrl-C reaches both; a SIGINT to this one alone too)
            status, message = 1, b"!"
        except BaseException as e:  # noqa: BLE001  (every failure is reported, as one line)
            status = 1
            message = b"-" + (" ".join(str(e).split()) or type(e).__name__).encode()
        with contextlib.suppress(OSError), os.fdopen(send, "wb") as fh:
            fh.write(message)
        os._exit(status)
    os.close(send)
    return pid, read, name


def _join(child) -> bytes:
    """The bytes of the child's figure, once it has ended; its failure as a CliError."""
    pid, read, name = child
    with os.fdopen(read, "rb") as fh:
        message = fh.read()
    _, status = os.waitpid(pid, 0)
    if message == b"!":
        raise KeyboardInterrupt
    if os.waitstatus_to_exitcode(status) != 0 or not message.startswith(b"+"):
        said = message[1:].decode(errors="replace")
        raise CliError(said or f"drawing Figure {name} failed (status {status})")
    return message[1:]


def _stop(child) -> None:
    """End a drawing child when this process fails or is interrupted first."""
    pid, read, _ = child
    with contextlib.suppress(OSError):
        os.kill(pid, signal.SIGTERM)
    with contextlib.suppress(OSError):
        os.close(read)
    with contextlib.suppress(OSError):
        os.waitpid(pid, 0)
