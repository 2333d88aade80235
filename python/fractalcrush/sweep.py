"""Parameter studies: many compressions over a grid of parameters and seeds, on one core, a local
process pool, any `concurrent.futures.Executor` or a Dask cluster, with a store that survives a
kill and runs only what is missing.

>>> from fractalcrush import sweep
>>> runs = sweep({"a": [0.0, 4.0]}, seeds=range(2), workers=1, until_triangles=500)
>>> list(runs[["a", "seed"]].itertuples(index=False, name=None))
[(0.0, 0), (0.0, 1), (4.0, 0), (4.0, 1)]

Each run is ``Sample(**sample_args).compress(**compress_args)``, the arguments split between the
two by their signatures. The seed fixes the engine's generator, so the table is bit-identical
whatever executes it, except for the ``wall_time_s`` column.

The store (``out=DIR``)::

    DIR/sweep.json       the definition: points, seeds, fixed arguments, curves, package version
    DIR/runs/*.parquet   one row per finished run; one file per batch of results
    DIR/curves/*.parquet with curves=True: one row per increment of every run (long format)

Each batch is written to a hidden temporary file (``.*.tmp``, which Parquet readers skip) and
renamed, so a SIGKILL loses at most the runs in flight; a completed sweep merges its batches
into one file. `read_sweep` reads a store back.

``DIR/.fractalcrush.lock`` (released by the kernel when its owner dies) refuses a second live
sweep into the store with a `RuntimeError` naming the owner's process. Each batch carries
Parquet's page checksums (CRC-32 of each data page, checked on reading) and, in its metadata,
its row count and the SHA-256 of the sweep definition; a batch damaged (a bit flipped, cut
short) or of another sweep is reported by a `SweepStoreWarning` naming the file, moved aside
(``.NAME.damaged``) and its runs run again. A damaged sweep.json is a `SweepDefinitionError`
naming the file and the field.

The package re-exports `sweep`, `read_sweep`, `summarize_sweep` and `SweepDefinitionError`, so
``import fractalcrush.sweep as m`` gives the function, while ``from fractalcrush.sweep import
t_quantile`` reaches this module.
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
import itertools
import json
import math
import os
import queue
import sys
import time
import uuid
import warnings
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import BrokenExecutor
from pathlib import Path

from ._files import MAX_TEXT_BYTES, FileInputError, FolderLock, read_text, tmp_name

__all__ = ["SweepDefinitionError", "SweepStoreWarning", "read_sweep", "summarize_sweep", "sweep"]

#: Columns every run has, after the point index, the parameters and the seed. The swept and fixed
#: arguments come before them; an argument whose name is one of these (``increments``) is stored
#: as ``<name>_arg``.
RESULT_COLUMNS = (
    "n_triangles",
    "stress",
    "increments",
    "passes",
    "fractal_dimension",
    "fit_slope",
    "fit_r2",
    "fit_points",
    "is_fractal",
    "fit_reason",
    "uniformity_coefficient",
    "void_ratio",
    "intact_initial",
    "stopped_by",
    "error",
    "warnings",
    "wall_time_s",
)
#: Columns of the per-increment curves (``curves=True``), after ``point`` and ``seed``.
CURVE_COLUMNS = (
    "increment",
    "stress",
    "n_triangles",
    "passes",
    "void_ratio",
    "uniformity_coefficient",
    "counts",
)
#: Quantities summarised across seeds by `summarize_sweep` (D over the runs with a fractal
#: range only).
QUANTITIES = (
    "fractal_dimension",
    "fit_slope",
    "fit_r2",
    "uniformity_coefficient",
    "void_ratio",
    "stress",
    "n_triangles",
    "intact_initial",
    "increments",
    "passes",
    "wall_time_s",
)
#: The range a quantity of `QUANTITIES` can take, where a t interval over few seeds would leave
#: it: R² of a least-squares fit is at most 1 (and at least 0 with an intercept), U_c = d60/d10
#: at least 1.
BOUNDS = {"fit_r2": (0.0, 1.0), "uniformity_coefficient": (1.0, math.inf)}
#: `stopped_by` of a run that raised.
ERROR = "error"
#: Stopping rules of `Sample.compress`: a sweep needs at least one among its arguments.
_STOPPING = ("until_triangles", "until_stress", "increments")
#: `compress` arguments that make no sense in a sweep (a bar or a callback per run).
_REFUSED = ("progress", "callback")
#: Runs a sweep makes at most (points x seeds): a study beyond this is a mistake more often
#: than a plan (10^6 runs of the paper's scene take 10^6 core-seconds and more), and its
#: definition alone would be a sweep.json of hundreds of megabytes.
MAX_RUNS = 10**6
_FORMAT = "fractalcrush.sweep"
_DEFINITION = "sweep.json"


class SweepDefinitionError(ValueError):
    """A sweep asked to write into a folder holding another sweep's store, or a store whose
    definition (sweep.json) is damaged."""


class SweepStoreWarning(UserWarning):
    """A batch of a sweep store is damaged or another sweep's: skipped, and its runs run again
    by the next `sweep` into the store."""


# -- the definition ---------------------------------------------------------------------------
def _plain(value, where: str):
    """`value` as JSON-able plain Python (numpy scalars, tuples), so that a definition compares
    equal to itself read back from sweep.json and every run gets exactly the stored value."""
    import numpy as np

    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v, where) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"{where}: {value!r} is not a number, string, bool or list of them")


def _argument_names() -> tuple[set[str], set[str]]:
    """Names of `Sample` and `Sample.compress` arguments, read from their signatures (so a new
    argument of either can be swept without touching this module)."""
    from .sample import Sample

    def names(f) -> set[str]:
        return {
            p.name
            for p in inspect.signature(f).parameters.values()
            if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
        }

    return names(Sample.__init__), names(Sample.compress) - set(_REFUSED)


def _count(values, where: str) -> int | None:
    """How many values an iterable holds, if it says so without being listed (a list, a range),
    refused above `MAX_RUNS` (a single list that long is already too many runs)."""
    try:
        n = len(values)
    except TypeError:
        return None
    if n > MAX_RUNS:
        raise ValueError(f"{where} has {n:,} values: a sweep makes at most {MAX_RUNS:,} runs")
    return n


def _too_many(points: int, seeds: int) -> None:
    if points * seeds > MAX_RUNS:
        raise ValueError(
            f"the sweep would make {points:,} points x {seeds:,} seeds = {points * seeds:,} "
            f"runs, more than {MAX_RUNS:,}: split it into several sweeps (each with its own "
            "out=), or sweep fewer values"
        )


def _definition(parameters, seeds, fixed: dict, curves: bool) -> dict:
    if isinstance(seeds, (str, bytes)) or not isinstance(seeds, Iterable):
        raise TypeError(f"seeds must be an iterable of integers, got {seeds!r}")
    n_seeds = _count(seeds, "seeds")
    if isinstance(parameters, Mapping):
        names = list(parameters)
        for k in names:
            v = parameters[k]
            if isinstance(v, (str, bytes)) or not isinstance(v, Iterable):
                raise TypeError(f"parameters[{k!r}] must be a list of values, got {v!r}")
        # Each list counted before it is made, and the product before any point is.
        values = []
        for k in names:
            v, where = parameters[k], f"parameters[{k!r}]"
            if _count(v, where) is None:
                v = list(itertools.islice(v, MAX_RUNS + 1))  # (a generator, listed up to a limit)
                _count(v, where)
            values.append(list(v))
        _too_many(math.prod(len(v) for v in values), max(n_seeds or 1, 1))
        values = [_plain(v, f"parameters[{k!r}]") for k, v in zip(names, values, strict=True)]
        points = [dict(zip(names, combo, strict=False)) for combo in itertools.product(*values)]
    elif isinstance(parameters, Sequence) and not isinstance(parameters, (str, bytes)):
        _too_many(len(parameters), max(n_seeds or 1, 1))
        points = []
        for i, p in enumerate(parameters):
            if not isinstance(p, Mapping):
                raise TypeError(f"parameters[{i}] must be a dict of arguments, got {p!r}")
            points.append({k: _plain(v, f"parameters[{i}][{k!r}]") for k, v in p.items()})
    else:
        raise TypeError(
            "parameters must map argument names to lists of values, or be a list of dicts"
        )
    if not points:
        raise ValueError("the sweep has no point: every parameter needs at least one value")
    seeds = list(seeds) if n_seeds is not None else list(itertools.islice(seeds, MAX_RUNS + 1))
    _too_many(len(points), len(seeds))
    for s in seeds:
        if isinstance(s, bool) or not isinstance(_plain(s, "seeds"), int):
            raise TypeError(f"seeds must be integers, got {s!r}")
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds is empty")
    if len(set(seeds)) != len(seeds):
        raise ValueError("seeds repeat: each seed is one run, and a repeated seed is the same run")
    fixed = {k: _plain(v, f"{k}=") for k, v in fixed.items()}
    sample_args, compress_args = _argument_names()
    known = (sample_args | compress_args) - {"seed"}
    swept = list(dict.fromkeys(k for p in points for k in p))
    for k in swept + list(fixed):
        if k == "seed":
            raise ValueError("seed is not a parameter of a sweep: give the seeds as `seeds`")
        if k in _REFUSED:
            raise ValueError(f"{k} is not allowed in a sweep (the sweep shows its own progress)")
        if k not in known:
            raise ValueError(
                f"{k!r} is neither a Sample nor a Sample.compress argument "
                f"(those are: {', '.join(sorted(known))})"
            )
        if k in fixed and k in swept:
            raise ValueError(f"{k!r} is both swept and fixed")
    if not any(k in _STOPPING for k in swept + list(fixed)):
        raise ValueError(
            f"a sweep needs a stopping rule for compress: one of {', '.join(_STOPPING)}"
        )
    from ._core import __version__

    return {
        "format": _FORMAT,
        "version": 1,
        "package_version": __version__,
        "swept": swept,
        "points": points,
        "seeds": seeds,
        "fixed": fixed,
        "curves": bool(curves),
    }


def _read_definition(path: Path) -> dict:
    """The definition in sweep.json, read by the guarded reader (a FIFO, a device or a file
    above `MAX_TEXT_BYTES` is refused at once) and checked field by field, so that a damaged
    one is a `SweepDefinitionError` naming the file and the field."""
    try:
        stored = json.loads(read_text(path, "the sweep definition"))
    except FileInputError as e:
        raise SweepDefinitionError(str(e)) from None
    except (json.JSONDecodeError, RecursionError) as e:
        raise SweepDefinitionError(f"{path} is not valid JSON: {e}") from None

    def bad(field: str, want: str):
        got = stored.get(field, "nothing") if isinstance(stored, dict) else stored
        return SweepDefinitionError(
            f"{path} is damaged: {field} must be {want}, got {str(got)[:80]}"
        )

    if not isinstance(stored, dict):
        raise bad("the definition", "an object")

    def integer(v) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)

    for field, good, want in [
        ("format", lambda v: v == _FORMAT, repr(_FORMAT)),
        ("version", lambda v: v == 1 and not isinstance(v, bool), "1"),
        ("swept", lambda v: isinstance(v, list), "a list of argument names"),
        ("points", lambda v: isinstance(v, list) and v, "a non-empty list of objects"),
        ("seeds", lambda v: isinstance(v, list) and v, "a non-empty list of integers"),
        ("fixed", lambda v: isinstance(v, dict), "an object"),
        ("curves", lambda v: isinstance(v, bool), "true or false"),
        ("swept", lambda v: all(isinstance(k, str) for k in v), "a list of argument names"),
    ]:
        if not good(stored.get(field)):
            raise bad(field, want)
    for i, p in enumerate(stored["points"]):
        if not isinstance(p, dict):
            raise SweepDefinitionError(
                f"{path} is damaged: points[{i}] must be an object, got {str(p)[:80]}"
            )
    if not all(integer(s) for s in stored["seeds"]):
        raise bad("seeds", "a non-empty list of integers")
    return stored


def _column(name: str) -> str:
    return f"{name}_arg" if name in RESULT_COLUMNS else name


def _cell(value, name: str = ""):
    """A parameter as a table cell: the grid ``[i, j]`` as ``"ixj"`` (``[i, j, k]`` as
    ``"ixjxk"``), other lists as JSON."""
    if isinstance(value, list):
        if name == "grid" and len(value) in (2, 3) and all(isinstance(v, int) for v in value):
            return "x".join(str(v) for v in value)
        return json.dumps(value)
    return value


def _kind(definition: dict, name: str) -> str:
    """The column type of parameter `name` over every point: "bool", "int", "float" or, for
    any other mixture (texts, lists such as a per-triangle material map beside numbers),
    "text", in which every cell is JSON."""
    cells = [_cell(p.get(name), name) for p in definition["points"]] + [
        _cell(definition["fixed"][name], name) if name in definition["fixed"] else None
    ]
    cells = [c for c in cells if c is not None]
    if cells and all(isinstance(c, bool) for c in cells):
        return "bool"
    if cells and all(isinstance(c, int) and not isinstance(c, bool) for c in cells):
        return "int"
    if cells and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in cells):
        return "float"
    return "text"


def _schema(definition: dict, curves: bool = False):
    import pyarrow as pa

    fields = [pa.field("point", pa.int64())]
    names = definition["swept"] + list(definition["fixed"])
    types = {"bool": pa.bool_(), "int": pa.int64(), "float": pa.float64(), "text": pa.string()}
    for name in names:
        fields.append(pa.field(_column(name), types[_kind(definition, name)]))
    fields.append(pa.field("seed", pa.int64()))
    # The columns of runs and curves, float64 but these (a name in both has one type in both)
    ints = ("increment", "increments", "n_triangles", "passes", "fit_points", "intact_initial")
    types = {c: pa.int64() for c in ints} | {"is_fractal": pa.bool_()}
    types |= {c: pa.string() for c in ("fit_reason", "stopped_by", "error", "warnings")}
    # (counts' item named as Parquet names it, so that a batch read back has the same type)
    types["counts"] = pa.list_(pa.field("element", pa.int64()))
    columns = CURVE_COLUMNS if curves else RESULT_COLUMNS
    return pa.schema(fields + [pa.field(c, types.get(c, pa.float64())) for c in columns])


def _parameter_cells(definition: dict, point: int) -> dict:
    args = {**definition["points"][point], **definition["fixed"]}
    cells = {"point": point}
    for name in definition["swept"] + list(definition["fixed"]):
        cell = _cell(args.get(name), name)
        if cell is not None and not isinstance(cell, str) and _kind(definition, name) == "text":
            cell = json.dumps(cell)  # a number in a column of texts
        cells[_column(name)] = cell
    return cells


# -- one run ----------------------------------------------------------------------------------
def _run(task: tuple) -> dict:
    """Compress one sample, ``task = (args, point, seed, curves)``, and reduce it to a row (and,
    with `curves`, its curve columns); module level, so that an executor pickles it by
    reference. A run that raises becomes a row with ``stopped_by = "error"`` and the error's
    text; warnings are recorded in the row, never shown, so every executor gives the same row."""
    import numpy as np

    from .sample import Sample

    args, point, seed, curves = task
    sample_args, compress_args = _argument_names()
    # The row of a run that failed before measuring anything: missing counts and texts, NaN.
    row: dict = dict.fromkeys(("n_triangles", "intact_initial", "error", "warnings"))
    row |= dict.fromkeys(("stress", "fractal_dimension", "fit_slope", "fit_r2"), math.nan)
    row |= dict.fromkeys(("uniformity_coefficient", "void_ratio"), math.nan)
    row |= {"increments": 0, "passes": 0, "fit_points": 0, "is_fractal": False, "fit_reason": ""}
    row["stopped_by"] = ERROR
    curve = None
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            sample = Sample(seed=seed, **{k: v for k, v in args.items() if k in sample_args})
            h = sample.compress(**{k: v for k, v in args.items() if k in compress_args})
            row["increments"] = len(h)
            row["passes"] = int(h.passes.sum())
            row["stopped_by"] = h.stopped_by
            row["n_triangles"] = int(h.n_triangles[-1]) if len(h) else int(sample.n_in_sample)
            row["intact_initial"] = int(h.counts(-1)[0]) if len(h) else int(sample.n_in_sample)
            if len(h):
                row["stress"] = float(h.stress[-1])
                uc = h.uniformity_coefficient()
                e = h.void_ratio()
                row["uniformity_coefficient"] = float(uc[-1])
                row["void_ratio"] = float(e[-1])
                try:
                    fit = h.fractal_dimension()
                except ValueError as err:  # too few populated size orders to fit
                    row["fit_reason"] = str(err)
                else:
                    # D only where there is a fractal range (issue 12's FractalFit verdict);
                    # the fitted slope is kept apart, whatever it is
                    row["fit_slope"] = float(fit.dimension)
                    row["fit_r2"] = float(fit.r2)
                    row["fit_points"] = int(fit.points)
                    row["is_fractal"], row["fit_reason"] = bool(fit.is_fractal), fit.reason
                    if fit.is_fractal:
                        row["fractal_dimension"] = float(fit.dimension)
                if curves:
                    curve = {
                        "increment": np.arange(1, len(h) + 1, dtype=np.int64),
                        "stress": np.asarray(h.stress, dtype=np.float64),
                        "n_triangles": np.asarray(h.n_triangles, dtype=np.int64),
                        "passes": np.asarray(h.passes, dtype=np.int64),
                        "void_ratio": np.asarray(e, dtype=np.float64),
                        "uniformity_coefficient": np.asarray(uc, dtype=np.float64),
                        # triangles per size order after each increment: the grading at any
                        # stress of the run (fractalcrush.calibrate fits it)
                        "counts": list(h.counts()[1:]),
                    }
        except Exception as err:  # a failure is a row: the sweep goes on
            row["stopped_by"] = ERROR
            row["error"] = f"{type(err).__name__}: {err}"
    row["wall_time_s"] = time.perf_counter() - start
    if caught:
        row["warnings"] = "; ".join(
            dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught)
        )
    return {"point": point, "seed": seed, "row": row, "curve": curve}


# -- the store --------------------------------------------------------------------------------
class _Store:
    """The store of the module docstring: a folder of Parquet batches, written atomically by the
    one sweep that holds the folder's lock; a batch that fails a check counts as not done."""

    def __init__(self, out: os.PathLike | str, definition: dict, *, writer: bool = True):
        self.dir = Path(out)
        self.definition = definition
        #: What a batch says it belongs to: the SHA-256 of the definition.
        self.identity = hashlib.sha256(_canonical(definition).encode()).hexdigest()
        #: A writer moves a damaged batch aside (so that its runs are run again, once, and the
        #: file kept for a look); a reader only warns.
        self.writer = writer

    def open(self) -> None:
        """Check the folder's definition against this sweep's (or write it), and remove the
        temporary files of a writer killed mid-write. Called with the folder's lock held."""
        definition = self.definition
        path = self.dir / _DEFINITION
        if path.exists() or path.is_symlink():
            stored = _read_definition(path)
            if _canonical(stored) != _canonical(definition):
                diff = [
                    k for k in definition if _canonical(stored.get(k)) != _canonical(definition[k])
                ]
                raise SweepDefinitionError(
                    f"{self.dir} holds another sweep (its {', '.join(diff) or 'format'} "
                    "differ): use another folder, or delete this one to start afresh"
                )
        else:
            if any(self.dir.glob("runs/*.parquet")):
                raise SweepDefinitionError(f"{self.dir} holds runs but no {_DEFINITION}")
            # One key a line, each value compact (a point per few bytes, so that the definitions
            # of large sweeps stay within the reader's limit, `MAX_TEXT_BYTES`).
            lines = (f" {json.dumps(k)}: {json.dumps(v)}" for k, v in definition.items())
            text = "{\n" + ",\n".join(lines) + "\n}\n"
            if len(text.encode()) > MAX_TEXT_BYTES:
                raise ValueError(
                    f"the definition of this sweep would be {len(text.encode()):,} bytes of "
                    f"{_DEFINITION}, more than the {MAX_TEXT_BYTES:,} its reader takes: split "
                    "it into several sweeps (each with its own out=)"
                )
            _write_atomically(path, lambda tmp: tmp.write_text(text))
        for sub in ("runs", "curves") if definition["curves"] else ("runs",):
            (self.dir / sub).mkdir(exist_ok=True)
            for tmp in (self.dir / sub).glob(".*.tmp"):
                tmp.unlink()  # a batch killed mid-write: its runs were never counted as done

    def _batch(self, path: Path, schema):
        """The table of one batch file, or None (after a warning naming it) if it is damaged
        or not this sweep's."""
        import pyarrow.parquet as pq

        try:
            table = pq.read_table(path, page_checksum_verification=True)
        except Exception as e:  # noqa: BLE001 (ArrowInvalid, OSError, ...: all mean unreadable)
            return self._damaged(path, f"unreadable ({' '.join(str(e).split())[:200]})")
        meta = table.schema.metadata or {}
        if meta.get(_SWEEP_KEY) != self.identity.encode():
            return self._damaged(path, "not a batch of this sweep (another sweep's, or unsigned)")
        table = table.replace_schema_metadata(None)
        if not table.schema.equals(schema):
            return self._damaged(path, "its columns are not this sweep's")
        if meta.get(_ROWS_KEY) != str(table.num_rows).encode():
            # (the footer's row counts are outside the page checksums: one flipped bit there
            # read a batch back as empty, without a word)
            return self._damaged(
                path, f"it reads as {table.num_rows} rows, not the count it was written with"
            )
        return table

    def _damaged(self, path: Path, reason: str) -> None:
        if self.writer:
            aside = path.with_name(f".{path.name}.damaged")
            with contextlib.suppress(OSError):
                os.replace(path, aside)
            then = f"its runs are run again (the file is kept as {aside.name})"
        else:
            then = "skipped; the next sweep into this folder runs its runs again"
        warnings.warn(f"{path}: {reason}: {then}", SweepStoreWarning, stacklevel=4)
        return None

    def read(self, kind: str = "runs"):
        import pyarrow as pa

        schema = _schema(self.definition, curves=kind == "curves")
        files = sorted((self.dir / kind).glob("*.parquet"))
        tables = [t for t in (self._batch(f, schema) for f in files) if t is not None]
        return pa.concat_tables(tables) if tables else schema.empty_table()

    def done(self) -> set:
        """The (point, seed) of every stored run: its row, and with curves its curve too (a
        curve lost to a damaged batch makes its run count as not done)."""
        rows = self.read("runs")
        keys = zip(rows.column("point").to_pylist(), rows.column("seed").to_pylist(), strict=True)
        if not self.definition["curves"]:
            return set(keys)
        curves = self.read("curves")
        drawn = set(
            zip(curves.column("point").to_pylist(), curves.column("seed").to_pylist(), strict=True)
        )
        made = rows.column("increments").to_pylist()
        return {k for k, n in zip(keys, made, strict=True) if not n or k in drawn}

    def append(self, results: list[dict]) -> None:
        import pyarrow as pa

        name = f"{time.time_ns():020d}-{uuid.uuid4().hex[:8]}.parquet"
        if self.definition["curves"]:
            curves = [_curve_table(self.definition, r) for r in results if r["curve"] is not None]
            if curves:
                # Curves before rows: a run counts as done once its row is stored, and its curve
                # is already there (a curve without a row, after a kill, is written again).
                self._write(pa.concat_tables(curves), self.dir / "curves" / name)
        self._write(_rows_table(self.definition, results), self.dir / "runs" / name)

    def _write(self, table, path: Path) -> None:
        import pyarrow.parquet as pq

        meta = {_SWEEP_KEY: self.identity.encode(), _ROWS_KEY: str(table.num_rows).encode()}
        table = table.replace_schema_metadata(meta)
        _write_atomically(path, lambda tmp: pq.write_table(table, tmp, write_page_checksum=True))

    def compact(self, kind: str) -> None:
        """Merge the batches into one file (then delete them: if killed in between, the
        duplicates are dropped on reading)."""
        files = sorted((self.dir / kind).glob("*.parquet"))
        if len(files) <= 1:
            return
        table = _dedupe(self.read(kind), kind)
        self._write(table, self.dir / kind / f"{time.time_ns():020d}-all.parquet")
        for f in files:
            with contextlib.suppress(FileNotFoundError):  # (a damaged one, moved aside)
                f.unlink()


#: Key-value metadata of every batch: the identity of the sweep it belongs to, and its rows.
_SWEEP_KEY = b"fractalcrush.sweep"
_ROWS_KEY = b"fractalcrush.rows"


def _canonical(value) -> str:
    """`value` as JSON text with sorted keys: two definitions are the same sweep when their texts
    are equal, so that a NaN parameter (never equal to itself as a float) is the same point."""
    return json.dumps(value, sort_keys=True)


def _write_atomically(path: Path, write) -> None:
    """`write` a temporary file beside `path`, then rename it over `path`: a reader, or a sweep
    killed meanwhile, sees the old file or the whole new one."""
    tmp = tmp_name(path)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def _rows_table(definition: dict, results: list[dict]):
    import pyarrow as pa

    rows = [
        {**_parameter_cells(definition, r["point"]), "seed": r["seed"], **r["row"]} for r in results
    ]
    return pa.Table.from_pylist(rows, schema=_schema(definition))


def _curve_table(definition: dict, result: dict):
    import numpy as np
    import pyarrow as pa

    schema = _schema(definition, curves=True)
    c = result["curve"]
    n = len(c["increment"])
    cells = {**_parameter_cells(definition, result["point"]), "seed": result["seed"]}
    cols = {k: pa.array(np.full(n, v) if v is not None else [None] * n) for k, v in cells.items()}
    cols.update({k: pa.array(v) for k, v in c.items()})
    return pa.table({f.name: cols[f.name].cast(f.type) for f in schema}, schema=schema)


def _dedupe(table, kind: str):
    """Drop repeated runs (a run stored twice: a kill between a merge and its clean-up), keep
    the first, and order by point, seed (and increment)."""
    import numpy as np
    import pyarrow as pa

    keys = ["point", "seed"] + (["increment"] if kind == "curves" else [])
    if table.num_rows == 0:
        return table
    cols = [table.column(k).to_numpy() for k in keys]
    order = np.lexsort(cols[::-1])
    sorted_cols = [c[order] for c in cols]
    new = np.ones(len(order), dtype=bool)
    new[1:] = np.any([c[1:] != c[:-1] for c in sorted_cols], axis=0)
    return table.take(pa.array(order[new]))


def read_sweep(out: os.PathLike | str, curves: bool = False):
    """The table of the sweep stored in folder `out` (what `sweep` returned, without re-running:
    finished runs only, ordered by point and seed); with ``curves=True`` a pair ``(runs,
    curves)``, the curves in long format, one row per run and increment. A damaged sweep.json
    (or one that is not a regular file) raises `SweepDefinitionError` naming the file and the
    field; a damaged batch is skipped with a `SweepStoreWarning` naming it."""
    path = Path(out) / _DEFINITION
    if not (path.exists() or path.is_symlink()):
        raise FileNotFoundError(f"{out} holds no {_DEFINITION}: not the store of a sweep")
    store = _Store(out, _read_definition(path), writer=False)
    runs = _to_pandas(_dedupe(store.read("runs"), "runs"))
    if not curves:
        return runs
    if not store.definition["curves"]:
        raise ValueError(f"the sweep in {out} kept no curves (curves=False)")
    return runs, _to_pandas(_dedupe(store.read("curves"), "curves"))


def _to_pandas(table):
    """Integer columns as pandas' nullable Int64, so that a failed run's missing count is <NA>
    and not a float NaN that turns the whole column to float."""
    import pandas as pd
    import pyarrow as pa

    return table.to_pandas(types_mapper={pa.int64(): pd.Int64Dtype()}.get)


# -- executors --------------------------------------------------------------------------------
class _ExecutorFailed(Exception):
    """The executor lost runs (a worker killed, a connection lost): not a run's own failure,
    which is a row."""


def _execute(tasks: list[tuple], executor, workers: int | None, on_done) -> None:
    """Submit `tasks`, keeping at most twice as many in flight as the executor works on at once
    (`workers`, or its own workers: busy, without queueing the whole sweep, so that a run killed
    in flight is all a kill can lose), and hand results to `on_done` in batches: whatever
    finished while the last batch was being handled."""
    done: queue.Queue = queue.Queue()
    dask = type(executor).__module__.split(".")[0] == "distributed"
    if workers:
        capacity = workers
    elif dask:
        capacity = max(sum(executor.nthreads().values()), 1)
    else:
        capacity = int(getattr(executor, "_max_workers", 0) or os.cpu_count() or 1)
    pending = iter(tasks)
    in_flight: set = set()
    limit = 2 * capacity

    def submit() -> None:
        for task in itertools.islice(pending, limit - len(in_flight)):
            fut = executor.submit(_run, task, **({"pure": False} if dask else {}))
            in_flight.add(fut)
            fut.add_done_callback(done.put)

    try:
        submit()
        while in_flight:
            # (this loop is the queue's only consumer: what qsize counts is there to get)
            batch = [done.get()]
            batch += [done.get() for _ in range(done.qsize())]
            in_flight.difference_update(batch)
            # A run's own failure is a row already; what fails here is the executor (a worker
            # killed, a lost connection): keep what did finish, then say so.
            failed = [fut for fut in batch if fut.cancelled() or fut.exception() is not None]
            if len(failed) < len(batch):
                on_done([fut.result() for fut in batch if fut not in failed])
            if failed:
                err = None if failed[0].cancelled() else failed[0].exception()
                if isinstance(err, BrokenExecutor):  # (loky's TerminatedWorkerError among them)
                    raise _ExecutorFailed(
                        "a worker process ended before its run did (killed, or out of memory)"
                    )
                raise _ExecutorFailed(
                    f"the executor failed ({type(err).__name__}: {' '.join(str(err).split())})"
                    if err is not None
                    else "the executor cancelled a run"
                )
            submit()
    finally:
        for fut in in_flight:
            fut.cancel()


def _watch_parent(parent: int) -> None:
    """Pool-worker initializer: exit once the sweep's process is gone. A SIGKILLed sweep cannot
    shut its pool down, and loky's workers would otherwise wait for work for ever (holding the
    terminal's pipes and a core's worth of memory)."""
    import threading

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="fractalcrush-watch-parent").start()


def _pool(workers: int):
    """The default pool: loky's `ProcessPoolExecutor` of `workers` processes that exit when the
    sweep's process dies. Loky because its workers are fresh interpreters (safe whatever threads
    this process holds) that, unlike multiprocessing's spawn, do not import the caller's main
    script (so it needs no main guard), and a worker that dies fails every pending run at once
    (`loky.TerminatedWorkerError`), so a sweep never waits for it."""
    from loky import ProcessPoolExecutor

    return ProcessPoolExecutor(workers, initializer=_watch_parent, initargs=(os.getpid(),))


# -- the sweep --------------------------------------------------------------------------------
def sweep(
    parameters: Mapping[str, Iterable] | Sequence[Mapping],
    seeds: Iterable[int],
    *,
    executor=None,
    workers: int | None = None,
    out: os.PathLike | str | None = None,
    curves: bool = False,
    progress: bool | None = None,
    **fixed,
):
    """Run ``Sample(**args).compress(**args)`` for every point of `parameters` and every seed,
    and return one row per run.

    Parameters
    ----------
    parameters : dict of lists, or list of dicts
        ``{"a": [0, 4], "m": [2, 5]}`` runs the Cartesian product (points in the order of
        ``itertools.product``); a list of dicts runs exactly those points. Any argument of
        `Sample` or `Sample.compress` but the seed (and compress's `progress` and `callback`).
    seeds : iterable of int
        The seeds of every point; each seed fixes its run bit for bit.
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Where the runs are executed. Default: serial in this process when ``workers == 1``,
        else loky's process pool of `workers` fresh interpreters, which exit if this process
        is killed and do not import the calling script (so a script needs no main guard). A
        worker lost mid-sweep (killed, out of memory) or a failing executor ends the sweep with
        a `RuntimeError` saying that the store keeps the finished runs and that calling again
        completes it. Runs travel as plain dicts (nothing of a `Sample` is pickled). A
        ``ThreadPoolExecutor`` runs in parallel too (the engine releases the GIL during each
        increment), but warnings are caught per process, so the ``warnings`` column may mix
        between concurrent threads.
    workers : int, optional
        Processes of the default pool (default: the cores, ``os.cpu_count()``); with an
        `executor`, how many runs it works on at once (default: its workers).
    out : path, optional
        Folder of the store (module docstring). Finished runs are appended as they arrive; a
        second call with the same definition runs only the runs missing from it (none, once
        complete, and the runs of a damaged batch); a different definition raises
        `SweepDefinitionError`, a sweep running into it `RuntimeError`. At most `MAX_RUNS`
        runs (points × seeds), counted before any list is made.
    curves : bool
        Also keep each run's per-increment stress σ, triangles n, passes, void ratio e (eq.
        (10), K = 5·10^−4 σ0, e0 = 0.7), U_c and triangles per size order (``counts``, a
        list); needs `out` (read them with `read_sweep`).
    progress : bool, optional
        A tqdm bar over runs, with the ETA from finished runs (default: when stderr is a
        terminal).
    **fixed
        Arguments common to every run, e.g. ``until_triangles=100_000``.

    Returns
    -------
    pandas.DataFrame
        One row per run, ordered by point then seed: ``point`` (index into the points), the
        swept and fixed arguments (a grid as ``"IxJ"``; an argument named like a result column
        gets ``_arg`` appended), ``seed``, and `RESULT_COLUMNS`: final ``n_triangles``, final
        ``stress`` (unit σ0), ``increments``, ``passes``, ``fractal_dimension`` D (NaN
        where the fit has no fractal range: ``fit_slope`` keeps the fitted slope) with
        ``fit_r2``, ``fit_points`` and ``is_fractal`` / ``fit_reason`` (is there a fractal
        range), ``uniformity_coefficient`` U_c = d60/d10, ``void_ratio`` e (eq. (10), K =
        5·10^−4 σ0, e0 = 0.7), ``intact_initial`` (initial triangles never broken),
        ``stopped_by`` (`History.stopped_by`, or ``"error"`` with the exception in ``error``),
        ``warnings`` (what the run warned, e.g. the memory cap) and ``wall_time_s`` (seconds
        in the worker; the only column that differs between executors).
    """
    definition = _definition(parameters, seeds, fixed, curves)
    if curves and out is None:
        raise ValueError("curves=True needs out=DIR: the curves are kept in the store")
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    runs = [(p, s) for p in range(len(definition["points"])) for s in definition["seeds"]]
    store = None if out is None else _Store(out, definition)
    if store is not None:
        store.dir.mkdir(parents=True, exist_ok=True)
    # One sweep at a time: a second one into the folder is refused, never interleaved.
    with contextlib.nullcontext() if store is None else FolderLock(store.dir, "sweep"):
        if store is not None:
            store.open()
        done = store.done() if store is not None else set()
        todo = [
            ({**definition["points"][p], **definition["fixed"]}, p, s, definition["curves"])
            for p, s in runs
            if (p, s) not in done
        ]
        results: list[dict] = []
        show = sys.stderr.isatty() if progress is None else bool(progress)
        bar = None

        def on_done(batch: list[dict]) -> None:
            if store is not None:
                store.append(batch)
            else:
                results.extend(batch)
            if bar is not None:
                bar.update(len(batch))
                failed = sum(r["row"]["stopped_by"] == ERROR for r in batch)
                if failed:
                    bar.set_postfix(failed=failed, refresh=False)

        own = None
        pooled = min(workers or os.cpu_count() or 1, len(todo))
        if executor is None and pooled > 1:
            executor = own = _pool(pooled)
        finished = False
        try:
            if show and todo:
                from tqdm.auto import tqdm

                bar = tqdm(total=len(runs), initial=len(runs) - len(todo), unit="run", desc="sweep")
            if executor is None:
                for task in todo:
                    on_done([_run(task)])
            elif todo:
                _execute(todo, executor, workers, on_done)
            finished = True
        except _ExecutorFailed as e:
            kept = (
                f"the store {store.dir} keeps the {len(store.done())} runs that finished, and "
                "calling sweep again with the same arguments (or the same command) completes it"
                if store is not None
                else "nothing was kept (give out=DIR to keep the runs that finish)"
            )
            raise RuntimeError(f"sweep: {e}; {kept}") from None
        finally:
            if own is not None:
                # (after a failure, the runs still in flight are lost anyway: do not wait for them)
                own.shutdown(wait=True, kill_workers=not finished)
            if bar is not None:
                bar.close()
        if store is None:
            return _to_pandas(_dedupe(_rows_table(definition, results), "runs"))
        for kind in ("runs", "curves") if definition["curves"] else ("runs",):
            store.compact(kind)
        return _to_pandas(_dedupe(store.read("runs"), "runs"))


# -- summaries --------------------------------------------------------------------------------
def _t_cdf_two_sided(t: float, nu: int) -> float:
    """``P(|T| < t)`` for Student's t with `nu` (integer) degrees of freedom, by the closed
    form in θ = atan(t / sqrt(ν)) (Abramowitz & Stegun 26.7.3–4)."""
    theta = math.atan(t / math.sqrt(nu))
    c2, s = math.cos(theta) ** 2, math.sin(theta)
    if nu % 2 == 1:
        term, total = math.cos(theta), 0.0
        if nu > 1:
            total = term
            for k in range(3, nu - 1, 2):
                term *= c2 * (k - 1) / k
                total += term
        return (2.0 / math.pi) * (theta + s * total)
    term, total = 1.0, 1.0
    for k in range(2, nu - 1, 2):
        term *= c2 * (k - 1) / k
        total += term
    return s * total


def t_quantile(p: float, nu: int) -> float:
    """Two-sided Student-t quantile: the ``t`` with ``P(|T| < t) = p`` for `nu` degrees of
    freedom (``t_quantile(0.95, 19) = 2.093``), by bisection on the exact CDF."""
    lo, hi = 0.0, 1.0
    while _t_cdf_two_sided(hi, nu) < p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _t_cdf_two_sided(mid, nu) < p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def summarize_sweep(runs, parameters: Sequence[str] | None = None, level: float = 0.95):
    """Mean and `level` confidence interval of the mean across seeds of every quantity
    (`QUANTITIES`) per point: ``q_mean``, ``q_lo``, ``q_hi`` = mean ∓ t · s / sqrt(n), with
    ``t`` Student's quantile for n − 1 degrees of freedom over the n runs where ``q`` is finite
    (failed runs count in ``n_failed``, not in the mean), cut to the range the quantity takes
    (`BOUNDS`: with few seeds, R²'s interval would otherwise reach above 1). ``is_fractal``
    becomes the fraction of runs with a fractal range. `parameters` are the columns identifying
    a point (default: every column before ``seed`` but ``point``)."""
    import numpy as np
    import pandas as pd

    cols = list(runs.columns)
    if parameters is None:
        parameters = [c for c in cols[: cols.index("seed")] if c != "point"]
    out = []
    for key, g in runs.groupby("point", sort=True):
        rec = {c: g[c].iloc[0] for c in parameters}
        rec["point"] = key
        rec["n_runs"] = len(g)
        rec["n_failed"] = int((g["stopped_by"] == ERROR).sum())
        rec["is_fractal"] = float(g["is_fractal"].astype(bool).mean())
        for q in QUANTITIES:
            v = g[q].to_numpy(dtype=float, na_value=math.nan)
            v = v[np.isfinite(v)]
            n = len(v)
            mean = float(v.mean()) if n else math.nan
            half = (
                t_quantile(level, n - 1) * float(v.std(ddof=1)) / math.sqrt(n)
                if n > 1
                else math.nan
            )
            lo, hi = BOUNDS.get(q, (-math.inf, math.inf))
            rec[f"{q}_mean"] = mean
            rec[f"{q}_lo"], rec[f"{q}_hi"] = max(mean - half, lo), min(mean + half, hi)
        out.append(rec)
    return pd.DataFrame(out)
