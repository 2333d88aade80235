"""Figures 12 and 13 of a run written out: matplotlib imported only when a figure is
drawn, and with both figures asked, the last drawn by a forked child beside the first, where
forking is safe."""

from __future__ import annotations

import contextlib
import io
import os
import signal
import sys
import threading
import time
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


def _import_matplotlib() -> None:
    """Import what drawing a figure needs (matplotlib with its Agg canvas, the figure and the
    ticker), so that a forked figure child inherits it rather than importing it again."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.backends.backend_agg
    import matplotlib.figure
    import matplotlib.ticker  # noqa: F401


def _preload_matplotlib() -> threading.Thread:
    """A thread importing matplotlib (`_import_matplotlib`) meanwhile. A failed import is
    left to the drawing, which imports again and reports the failure where it is met."""

    def target() -> None:
        with contextlib.suppress(BaseException):
            _import_matplotlib()

    thread = threading.Thread(target=target, name="fractalcrush-import-matplotlib", daemon=True)
    # The compression takes the GIL back after every increment (to record it): at the
    # default switch interval (5 ms) each increment would wait that long for the import.
    thread.switch_interval = sys.getswitchinterval()  # type: ignore[attr-defined]
    sys.setswitchinterval(_PRELOAD_SWITCH_INTERVAL_S)
    thread.start()
    return thread


#: The interpreter's switch interval (s) while matplotlib is imported beside the compression.
_PRELOAD_SWITCH_INTERVAL_S = 0.0002

#: Longest wait, in seconds, for a joined thread to leave the operating system's list of the
#: process's threads (Python's join returns just before the thread's last C-level steps):
#: until then the figure child is not forked (see `_fork`).
_THREAD_EXIT_WAIT_S = 0.5


def _end_preload(thread: threading.Thread | None) -> None:
    """Wait for the import thread to end, and to be gone from the process's threads."""
    if thread is None:
        return
    thread.join()
    sys.setswitchinterval(thread.switch_interval)  # type: ignore[attr-defined]
    deadline = time.monotonic() + _THREAD_EXIT_WAIT_S
    while _THREADS_AT_IMPORT is not None and time.monotonic() < deadline:
        threads = _os_threads()
        if threads is None or threads <= _THREADS_AT_IMPORT:
            return
        time.sleep(0.001)


def _write_figures(drawn, history, out: Path, figures: dict, k: float, e0: float) -> None:
    """Figures 12 (of `drawn`: a small sample or a `plot.Picture`) and 13 (of the history).
    matplotlib is imported here (or by `_preload_matplotlib` meanwhile), and only when a
    figure is drawn. The drawing is shared with forked copies of this process, one per part
    after the first: Figure 12, and Figure 13 in PNG as its two halves (`plot.FIGURE13_HALVES`,
    each about as long to draw as Figure 12), so that a machine's two cores share the three;
    in PDF or SVG Figure 13 is one part. The copies hand back their bytes (a half: its piece
    of the PNG), and this process writes every file, in order. Where no copy can be forked
    every figure is drawn here, whole."""
    if not len(history):
        return
    _import_matplotlib()  # (before the fork: the child inherits it)
    from .. import plot

    ext = figures["format"]

    def draw(part: str, fh) -> None:
        name, _, half = part.partition(":")
        dpi = figures["dpi"] or DEFAULT_DPI[name]
        source = drawn if name == "12" else history
        if name == "12" and getattr(source, "dimension", 2) == 3:
            from .. import sections

            return sections.write_figure12(source, fh, fmt=ext, dpi=dpi)
        kw = {"half": int(half)} if half else {}
        plot._write_figure(name, source, fh, fmt=ext, dpi=dpi, k=k, e0=e0, **kw)

    names = list(figures["names"])
    halves = ext == "png" and "13" in names
    parts = [n for n in names if n != "13" or not halves] + (["13:0", "13:1"] if halves else [])
    children: dict[str, tuple] = {}
    try:
        for part in parts[1:]:
            child = _fork(draw, part)
            if child is None:
                break
            children[part] = child
        split = halves and bool(children)
        if not split:
            parts = names  # all here: Figure 13 whole, not drawn twice over in halves
        rows = {}
        for part in parts:
            if part in children:
                continue
            if ":" in part:
                buf = io.BytesIO()
                draw(part, buf)
                rows[part] = buf.getvalue()
            else:
                with _atomic(out / f"figure{part}.{ext}") as fh:
                    draw(part, fh)
        for part in list(children):
            data = _join(children[part])
            del children[part]
            if ":" in part:
                rows[part] = data
            else:
                with _atomic(out / f"figure{part}.{ext}") as fh:
                    fh.write(data)
    finally:
        for child in children.values():
            _stop(child)
    if split:
        with _atomic(out / f"figure13.{ext}") as fh:
            if rows["13:0"] and rows["13:1"]:
                pieces = [rows["13:0"], rows["13:1"]]
                fh.write(plot._figure13_png(pieces, figures["dpi"] or DEFAULT_DPI["13"]))
            else:  # something of one half crossed into the other: drawn whole, here
                draw("13", fh)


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
        raise CliError(said or f"drawing Figure {name.partition(':')[0]} failed (status {status})")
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
