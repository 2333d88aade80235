"""``fractalcrush calibrate``: fit m, a, σ0, K and e0 to a measured compression
(`fractalcrush.calibrate`).

    fractalcrush calibrate data.csv [--grading grading.csv --d0 D] [--m 3,5,7] [--a 1,2,3]
        [--seeds N] [--executor pool|serial|tcp://HOST:PORT] [--workers N] --out DIR

``data.csv`` has the columns ``stress,void_ratio`` (any stress unit); ``grading.csv`` has
``size,percent_finer`` (sizes in the unit of ``--d0``, the initial grain size), measured at the
last stress. DIR receives ``calibration.json`` (`Calibration.save`: the best fit, the intervals,
the grid), ``calibration.csv`` (`Calibration.table`, one row per (m, a)), ``calibration.png``
(`Calibration.plot`) and ``runs/`` (the sweep store: a second call runs only what is missing).
Every bad input is one line and exit status 2 before anything runs or is written.
"""

from __future__ import annotations

import math
from pathlib import Path

from ._common import CliError

#: Columns of the two input files.
DATA_COLUMNS = ("stress", "void_ratio")
GRADING_COLUMNS = ("size", "percent_finer")


def add_parser(sub) -> None:
    """Register ``fractalcrush calibrate`` on the CLI's subparsers."""
    p = sub.add_parser(
        "calibrate",
        help="fit m, a, sigma0, K and e0 to a measured compression (fractalcrush.calibrate)",
        description="Simulate every (m, a) of the grid once per seed, fit sigma0 (a search in "
        "log stress), K and e0 (least squares) to the measured e-log(stress) curve and the "
        "grading, and write DIR/calibration.json, calibration.csv and calibration.png. "
        "data.csv has the columns stress,void_ratio; grading.csv has size,percent_finer.",
    )
    p.add_argument("data", type=Path, help="CSV with columns stress,void_ratio")
    p.add_argument("--grading", type=Path, default=None, help="CSV with size,percent_finer")
    p.add_argument(
        "--d0", default=None, help="initial grain size, in the grading's size unit (with --grading)"
    )
    p.add_argument("--m", default="3,5,7,9,11", help="grid of m, comma-separated")
    p.add_argument("--a", default="0,1,2,3,4", help="grid of a, comma-separated")
    p.add_argument("--seeds", default="4", help="seeds per (m, a): N for 0..N-1")
    p.add_argument(
        "--triangles", default="60000", help="triangles each run reaches (until_triangles)"
    )
    p.add_argument("--grid", default="5x5", help="the initial grid, IxJ")
    p.add_argument("--level", default="0.95", help="confidence level of the intervals")
    p.add_argument("--use", default="both", help="what the misfit counts: both, curve or grading")
    p.add_argument(
        "--executor",
        default="pool",
        help="pool (a local process pool), serial, or a Dask scheduler's address tcp://HOST:PORT "
        "(needs fractalcrush[dask])",
    )
    p.add_argument("--workers", default=None, help="processes of the pool (default: the cores)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar or report")


def _numbers(text: str, name: str, kind=float) -> list:
    try:
        values = [kind(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise CliError(f"{name} must be comma-separated numbers, got {text!r}") from None
    if not values:
        raise CliError(f"{name} must hold at least one value")
    return values


def _one(text, name: str, kind=float, low: float | None = None):
    try:
        value = kind(text)
    except (TypeError, ValueError):
        raise CliError(f"{name} must be a number, got {text!r}") from None
    if isinstance(value, float) and not math.isfinite(value):
        raise CliError(f"{name} must be finite, got {text!r}")
    if low is not None and value < low:
        raise CliError(f"{name} must be >= {low:g}, got {text!r}")
    return value


def _table(path: Path, columns: tuple[str, ...]):
    """The columns of a CSV file as float arrays, or a one-line error naming what is wrong."""
    import numpy as np
    import pandas as pd

    if not path.is_file():
        raise CliError(f"{path}: no such file")
    try:
        frame = pd.read_csv(path, skipinitialspace=True)
    except (ValueError, UnicodeDecodeError, pd.errors.ParserError) as err:
        raise CliError(f"{path} is not a CSV file: {err}") from None
    frame.columns = [str(c).strip() for c in frame.columns]
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise CliError(
            f"{path} lacks the column {', '.join(missing)} (it needs {','.join(columns)}; "
            f"it has {','.join(frame.columns) or 'none'})"
        )
    out = []
    for c in columns:
        values = pd.to_numeric(frame[c], errors="coerce").to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(values))
        if len(bad):
            raise CliError(
                f"{path}: column {c} has {frame[c].iloc[bad[0]]!r} on data row {bad[0] + 1}, "
                "not a finite number"
            )
        out.append(values)
    return out


def _main(args) -> int:
    """``fractalcrush calibrate``: check everything, run, write DIR's files."""
    from ..calibrate import _grading, _grid_values, _points, _scipy_optimize, calibrate

    try:
        _scipy_optimize()
    except ImportError as err:
        raise CliError(str(err)) from None
    stress, void_ratio = _table(args.data, DATA_COLUMNS)
    try:
        _points(stress, void_ratio)
    except (ValueError, TypeError) as err:
        raise CliError(f"{args.data}: {err}") from None
    grading = None
    if args.grading is not None:
        if args.d0 is None:
            raise CliError("--grading needs --d0 (the initial grain size, in the sizes' unit)")
        grading = tuple(_table(args.grading, GRADING_COLUMNS))
        d0 = _one(args.d0, "--d0")
        try:
            _grading(grading, d0)
        except (ValueError, TypeError) as err:
            raise CliError(f"{args.grading}: {err}") from None
    else:
        d0 = None if args.d0 is None else _one(args.d0, "--d0")
    m, a = _numbers(args.m, "--m"), _numbers(args.a, "--a")
    for name, values in (("m", m), ("a", a)):
        try:
            _grid_values(name, values)
        except ValueError as err:
            raise CliError(f"--{err}") from None
    seeds = _one(args.seeds, "--seeds", int, 1)
    triangles = _one(args.triangles, "--triangles", int, 1)
    level = _one(args.level, "--level")
    if not 0 < level < 1:
        raise CliError(f"--level must be in (0, 1), got {args.level!r}")
    if args.use not in ("both", "curve", "grading"):
        raise CliError(f"--use must be both, curve or grading, got {args.use!r}")
    if args.use == "grading" and grading is None:
        raise CliError("--use grading needs --grading")
    try:
        grid = [int(v) for v in args.grid.lower().split("x")]
    except ValueError:
        raise CliError(f"--grid must be IxJ (or IxJxK), got {args.grid!r}") from None
    workers = None if args.workers is None else _one(args.workers, "--workers", int, 1)
    executor = args.executor
    if executor not in ("pool", "serial") and "://" not in executor:
        raise CliError(f"--executor must be pool, serial or tcp://HOST:PORT, got {executor!r}")
    if args.out.exists() and not args.out.is_dir():
        raise CliError(f"--out {args.out} is a file, not a folder")

    client = None
    if "://" in executor:
        try:
            from distributed import Client
        except ImportError:
            raise CliError(
                '--executor tcp://... needs Dask: pip install "fractalcrush[dask]"'
            ) from None
        client = Client(executor)
    elif executor == "serial":
        workers = 1
    try:
        cal = calibrate(
            stress,
            void_ratio,
            grading=grading,
            d0=d0,
            m=m,
            a=a,
            seeds=range(seeds),
            executor=client,
            workers=workers,
            out=args.out / "runs",
            level=level,
            use=args.use,
            progress=False if args.quiet else None,
            grid=grid,
            until_triangles=triangles,
        )
    finally:
        if client is not None:
            client.close()
    cal.save(args.out / "calibration.json")
    cal.table.to_csv(args.out / "calibration.csv", index=False)
    cal.plot().savefig(args.out / "calibration.png", dpi=120)
    if not args.quiet:
        print(cal.report())
        print(f"written: {args.out}/calibration.json, calibration.csv, calibration.png")
    return 0
