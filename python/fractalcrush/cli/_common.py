"""What every command shares: the names of a run folder's files, the one-line failure
(`CliError`), the session's warnings, and the folder itself (its lock, atomic writes,
``run.json`` read back and checked)."""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import sys
from pathlib import Path

import numpy as np

from .._files import FileInputError, FolderLock, read_bytes, read_json, tmp_name

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
CHECKPOINT = "checkpoint.fcs"
RUN_JSON = "run.json"
HISTORY = "history.npz"
#: Formats of the figures (``--format``).
FORMATS = ("png", "pdf", "svg")
FIGURES = ("12", "13")
#: The files a run writes (``--force`` removes these, and only these).
OUTPUTS = (
    *(f"figure{f}.{ext}" for f in FIGURES for ext in FORMATS),
    "history.csv",
    "history.npz",
    RUN_JSON,
    CHECKPOINT,
)
#: Default resolution of each figure (dots per inch) when --dpi is not given.
DEFAULT_DPI = {"12": 150, "13": 120}
#: The stopping rules, as run.json's ``stopping`` holds them.
STOPPING = ("until_triangles", "until_stress", "increments", "max_triangles", "until_void_ratio")
DEFAULT_UNTIL_TRIANGLES = 130_000


class CliError(Exception):
    """A failure the command line reports as one line and exit status 2."""


class _Session:
    """What one invocation has done so far: the folder it has made resumable (for the one
    line printed on Ctrl-C) and the warnings it has shown (each once, as one line)."""

    def __init__(self) -> None:
        self.out: Path | None = None
        self.warnings: list[str] = []

    def show(self, message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ARG002
        text = " ".join(str(message).split())
        if text not in self.warnings:
            self.warnings.append(text)
            print(f"fractalcrush: warning: {text}", file=sys.stderr)


def _real(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CliError(f"{name} must be a number, got {value!r}")
    return float(value)


#: The largest initial void ratio ``e0`` of eq. (10) accepted: voids a hundred times the
#: volume of the solids are no granular material (crushed sands lie near 0.3 to 1), and larger
#: values only break the figures' axes.
MAX_E0 = 100.0


def _check_derived(d: dict, where: Path | None = None) -> None:
    """K and e0 of eq. (10), as the options --k and --e0 or, with `where` (the run's
    run.json), as its fields derived.k and derived.e0 (which then may hold nothing else)."""
    name = {k: f"--{k}" if where is None else f"{where}: derived.{k}" for k in ("k", "e0")}
    if where is not None:
        extra = sorted(str(key) for key in d if key not in ("k", "e0"))
        if extra:
            raise CliError(
                f"{where}: derived holds {', '.join(extra)}; a run's record holds only k and e0 "
                "there (K and e0 of eq. (10))"
            )
    k, e0 = _real(name["k"], d["k"]), _real(name["e0"], d["e0"])
    if not (math.isfinite(k) and k >= 0):
        raise CliError(f"{name['k']} must be a finite number >= 0, got {d['k']}")
    if not (math.isfinite(e0) and 0 <= e0 <= MAX_E0):
        # a void ratio is a ratio of volumes: below 0 it means nothing from the start
        raise CliError(f"{name['e0']} must be a void ratio in [0, {MAX_E0:g}], got {d['e0']}")


def _make_folder(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise CliError(f"--out {out} is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise CliError(f"cannot create the folder {out}: {e.strerror or e}") from None


def _claim(out: Path, *, force: bool) -> None:
    """A folder holds one run: refuse one that holds another, unless `force`, which removes
    that run's outputs (and nothing else)."""
    found = [name for name in OUTPUTS if (out / name).exists()]
    if not found:
        return
    if not force:
        if _finished(out):
            # `resume` alone would do nothing to a finished run: say what does something.
            raise CliError(
                f"{out} holds a finished run ({', '.join(found)}): pass --force to replace it, "
                f"extend it with `fractalcrush resume {out} --until-triangles N` (or "
                "--until-stress, --increments, --until-void-ratio), or use another --out"
            )
        raise CliError(
            f"{out} holds another run ({', '.join(found)}): continue it with "
            f"`fractalcrush resume {out}`, or pass --force to replace it"
        )
    for name in found:
        path = out / name
        try:
            path.unlink()
        except OSError as e:
            raise CliError(f"cannot remove {path}: {e.strerror or e}") from None


def _finished(out: Path) -> bool:
    """Whether `out` holds a run that says it is complete (a record that cannot be read says
    nothing: such a folder is treated as an unfinished run)."""
    try:
        return read_json(out / RUN_JSON, "the run's record").get("complete") is True
    except (OSError, ValueError):
        return False


def _remove_stale(out: Path) -> None:
    """Remove temporary files that a killed run left (a save is a temporary file renamed over
    the old one; `kill -9` between the two leaves the temporary file)."""
    for name in OUTPUTS:
        for path in [*out.glob(f".{name}.*.tmp"), out / f"{name}.tmp"]:
            with contextlib.suppress(FileNotFoundError):
                path.unlink()


@contextlib.contextmanager
def _held_interrupt():
    """Hold Ctrl-C while files that belong together are written (the checkpoint and run.json,
    say), then act on it: a folder is never left half-written by an interrupt."""
    from ..sample import _signals_held

    with _signals_held((signal.SIGINT,)) as hit:
        yield
    if hit:
        raise KeyboardInterrupt


@contextlib.contextmanager
def _writing(path: Path):
    """OS errors (disk full, permission, a folder removed) as one line naming the file."""
    try:
        yield
    except OSError as e:
        raise CliError(f"cannot write {path}: {e.strerror or e}") from None


@contextlib.contextmanager
def _atomic(path: Path):
    """Write `path` through a temporary file in its folder, flushed to disk and renamed over
    it, so that an interrupted or failed write leaves the previous file whole."""
    tmp = tmp_name(path)
    with _writing(path):
        try:
            with open(tmp, "wb") as fh:
                yield fh
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)


def _save(sample, out: Path) -> None:
    with _writing(out / CHECKPOINT):
        sample.save(out / CHECKPOINT)


#: run.json is a few kilobytes (a scene's material maps make it longer); the guarded reader
#: refuses anything larger, a FIFO or a device without blocking.
_RUN_LIMIT = {"limit": 1 << 24, "expect": "a run's record (JSON text)"}


def _read_run(out: Path) -> dict:
    """``run.json`` of the run folder `out`, read by the guarded reader and checked field by
    field (each failure one line naming the file and the field)."""
    path = out / RUN_JSON
    try:
        run = json.loads(read_bytes(path, "the run's record", **_RUN_LIMIT))
    except FileNotFoundError:
        raise CliError(f"{out} holds no {RUN_JSON}: not the output folder of a run") from None
    except FileInputError as e:
        raise CliError(str(e)) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise CliError(f"{path} is not valid JSON: {e}") from None
    except RecursionError:
        raise CliError(f"{path} is not a run's record: its lists nest too deeply") from None
    if not isinstance(run, dict):
        raise CliError(f"{path} is not a run's record")
    missing = [k for k in ("stopping", "checkpoint_every", "derived") if k not in run]
    stop, derived = run.get("stopping"), run.get("derived")
    if isinstance(stop, dict):
        stop.setdefault("until_void_ratio", None)  # records older than the rule
        missing += [f"stopping.{k}" for k in STOPPING if k not in stop]
    elif "stopping" in run:
        missing.append("stopping (a mapping)")
    if isinstance(derived, dict):
        missing += [f"derived.{k}" for k in ("k", "e0") if k not in derived]
    elif "derived" in run:
        missing.append("derived (a mapping)")
    if missing:
        raise CliError(f"{path} lacks {', '.join(missing)}: not a run's record")
    for k in STOPPING:
        v = stop[k]
        ok = v is None or (
            not isinstance(v, bool)
            and isinstance(v, (float, int) if k in ("until_stress", "until_void_ratio") else int)
        )
        if not ok:
            raise CliError(f"{path}: stopping.{k} must be a number or null, got {v!r}")
    _check_recorded_ranges(path, run)
    _check_derived(derived, path)
    return run


def _check_recorded_ranges(path: Path, run: dict) -> None:
    """The ranges of what `resume` acts on, checked before it compresses or writes anything:
    the stopping rules (as `_check_stopping` bounds them on the command line), the checkpoint
    interval, the wall time it adds to, and the record of the end it reports."""
    from ..sample import MAX_TRIANGLES

    stop = run["stopping"]
    for k in ("until_triangles", "max_triangles", "increments"):
        v = stop[k]
        top = MAX_TRIANGLES if k != "increments" else None
        if v is not None and (v < 1 or (top is not None and v > top)):
            allowed = f"[1, {top}]" if top is not None else "at least 1"
            raise CliError(f"{path}: stopping.{k} must be {allowed} or null, got {v}")
    us, uv = stop["until_stress"], stop["until_void_ratio"]
    if us is not None and not (math.isfinite(us) and us > 0):
        raise CliError(f"{path}: stopping.until_stress must be a finite stress > 0, got {us}")
    if uv is not None and not math.isfinite(uv):
        raise CliError(f"{path}: stopping.until_void_ratio must be finite, got {uv}")
    if all(stop[k] is None for k in STOPPING if k != "max_triangles"):
        raise CliError(
            f"{path}: stopping names no rule (until_triangles, until_stress, increments or "
            "until_void_ratio)"
        )
    every = run["checkpoint_every"]
    if isinstance(every, bool) or not isinstance(every, int) or every < 0:
        raise CliError(f"{path}: checkpoint_every must be an integer >= 0, got {every!r}")
    wall = run.get("wall_time_s", 0.0)
    if (
        isinstance(wall, bool)
        or not isinstance(wall, (int, float))
        or not (math.isfinite(wall) and wall >= 0)
    ):
        raise CliError(f"{path}: wall_time_s must be a finite number of seconds >= 0, got {wall!r}")
    for key, kinds, said in (
        ("final", (dict, type(None)), "a mapping or null"),
        ("complete", (bool,), "true or false"),
        ("parameters", (dict,), "a mapping"),
    ):
        if key in run and not isinstance(run[key], kinds):
            raise CliError(f"{path}: {key} must be {said}, got {run[key]!r}")


def _write_json(path: Path, data: dict) -> None:
    # allow_nan=False: a NaN would make the file invalid JSON; none is meant to get there.
    text = json.dumps(data, indent=2, allow_nan=False) + "\n"
    with _atomic(path) as fh:
        fh.write(text.encode())


def _fmt(v) -> str:
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return str(int(v))


def _check_output(path: Path, option: str) -> None:
    """`path`, a file a command is about to write, checked before anything is drawn: not a
    folder, in a folder that exists and can be written (so that a failure comes at once, not
    after the drawing, and leaves no partial file)."""
    if path.is_dir():
        raise CliError(f"{option} {path} is a folder: give the name of a file to write")
    folder = path.parent
    if not folder.is_dir():
        raise CliError(f"{option} {path}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise CliError(f"cannot write {path}: the folder {folder} is not writable")


@contextlib.contextmanager
def _drawing(out: Path, outputs: list[Path], option: str):
    """The run folder `out`, opened to draw from (``plot DIR``, ``animate DIR``): its
    ``run.json`` read and checked (yielded), and `outputs`, the files about to be written,
    checked first (`_check_output`, `option` naming them). The folder's lock is taken only when
    an output goes into `out` itself: drawing elsewhere writes nothing there, so a run folder
    that cannot be written (read-only, or another user's) can still be drawn from. The files
    drawn from are written whole by renames, and `_of_run` refuses those of another run."""
    if not out.exists():
        raise CliError(f"{out}: no such folder")
    if not out.is_dir():
        raise CliError(f"{out} is a file, not the folder of a run")
    for path in outputs:
        _check_output(path, option)
    here = out.resolve()
    into_run = any(path.parent.resolve() == here for path in outputs)
    with FolderLock(out, "run") if into_run else contextlib.nullcontext():
        yield _read_run(out)


def _of_run(path: Path, saved: dict, run: dict, out: Path) -> None:
    """Refuse `path` (the run's checkpoint or history) if the parameters it holds (`saved`)
    are not those of the run in ``out/run.json``: a file of another run (another seed, say)
    would be drawn or continued as this one's. A history written before it held parameters
    (`saved` empty) says nothing, and is let through."""
    params = run.get("parameters")
    if not isinstance(params, dict) or not saved:
        return
    saved = json.loads(json.dumps(saved))  # (tuples as lists, as run.json holds them)
    if params != saved:
        differ = sorted(k for k in {*params, *saved} if params.get(k) != saved.get(k))
        raise CliError(
            f"{path} is not the run of {out / RUN_JSON}: they differ in {', '.join(differ)}"
        )


def _sources(out: Path, run: dict, needs: dict[str, str]):
    """``(sample, history)`` of the run folder `out`: its ``checkpoint.fcs`` and
    ``history.npz``, those named in `needs` (file name -> what is drawn from it: "Figure 12",
    "the movie"; None for one not asked), each loaded and checked to be of the run in `run`
    (its run.json, `_of_run`), as ``plot DIR`` and ``animate DIR`` draw from them. A missing or
    damaged file is one line naming it and what needed it."""
    from ..history import History
    from ..sample import Sample

    for name, what in needs.items():
        if not (out / name).is_file():
            raise CliError(
                f"{out} holds no {name}, from which {what} is drawn: the run has not written "
                f"its outputs (finish it with `fractalcrush resume {out}`)"
            )
    got: dict[str, object] = {}
    for name, what in needs.items():
        path = out / name
        try:
            thing = Sample.load(path) if name == CHECKPOINT else History.load(path)
        except OSError as e:
            raise CliError(f"cannot read {path}: {e.strerror or e}") from None
        except ValueError as e:
            raise CliError(f"cannot draw {what}: {' '.join(str(e).split())}") from None
        saved = thing.parameters() if isinstance(thing, Sample) else thing.parameters
        _of_run(path, saved, run, out)
        got[name] = thing
    return got.get(CHECKPOINT), got.get(HISTORY)
