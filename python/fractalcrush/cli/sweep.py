"""``fractalcrush sweep STUDY.toml --out DIR``: a parameter study (`fractalcrush.sweep`) from a
TOML file, written as its run store, ``summary.csv`` and ``figure_sweep.png``."""

from __future__ import annotations

import contextlib
import sys
import tomllib
from pathlib import Path

from .._files import read_text
from ..sweep import ERROR, MAX_RUNS, _column, _definition, summarize_sweep, sweep


def _load_study(path: Path) -> dict:
    """A study file's table, checked: `parameters` and `seeds` present, `seeds` a list or a
    count (refused above `MAX_RUNS` before any list is made), `curves` a boolean."""
    try:
        study = tomllib.loads(read_text(path, "the study"))
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path} is not valid TOML: {e}") from None
    except RecursionError:
        raise ValueError(f"{path} is not a study: its arrays or tables nest too deeply") from None
    for key in ("parameters", "seeds"):
        if key not in study:
            raise ValueError(f"{path} names no {key!r}")
    seeds = study.pop("seeds")
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        if not 1 <= seeds <= MAX_RUNS:
            raise ValueError(f"{path}: seeds = N must be in [1, {MAX_RUNS:,}], got {seeds:,}")
        seeds = list(range(seeds))  # `seeds = 20`: seeds 0..19
    elif not isinstance(seeds, list):
        raise ValueError(f"{path}: seeds must be a list of integers or a count N, got {seeds!r}")
    study["seeds"] = seeds
    curves = study.get("curves", False)
    if not isinstance(curves, bool):
        raise ValueError(f"{path}: curves must be true or false, got {curves!r}")
    return study


def add_parser(sub) -> None:
    """Register ``fractalcrush sweep`` on the CLI's subparsers."""
    p = sub.add_parser(
        "sweep",
        help="run a parameter study from a TOML file (fractalcrush.sweep)",
        description="Run every point of STUDY.toml for every seed and write the runs "
        "(DIR/runs/*.parquet, resumable), summary.csv (mean and 95 % interval across seeds "
        "per point) and figure_sweep.png. STUDY.toml names `parameters` (a table of lists: "
        "their product; or [[parameters]] tables: those points), `seeds` (a list, or N for "
        "0..N-1), optionally `curves = true`, and any fixed Sample/compress argument at the "
        "top level, e.g. until_triangles = 100000.",
    )
    p.add_argument("study", type=Path, help="the study's TOML file")
    p.add_argument("--out", type=Path, required=True, help="output folder (and run store)")
    p.add_argument("--workers", type=int, default=None, help="processes (default: the cores)")
    p.add_argument(
        "--scheduler",
        default=None,
        help="address of a Dask scheduler (tcp://host:8786) to run on; needs fractalcrush[dask]",
    )
    p.add_argument("--no-figure", action="store_true", help="skip figure_sweep.png")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")


def _main(args) -> int:
    """``fractalcrush sweep``: run the study, write summary.csv and figure_sweep.png."""
    study = _load_study(args.study)
    parameters, seeds = study.pop("parameters"), study.pop("seeds")
    curves = study.pop("curves", False)
    client = contextlib.nullcontext()  # (a Client closes itself at the end of its `with`)
    if args.scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise RuntimeError('--scheduler needs Dask: pip install "fractalcrush[dask]"') from None
        client = Client(args.scheduler)
    with client as executor:
        runs = sweep(
            parameters,
            seeds,
            executor=executor,
            workers=args.workers,
            out=args.out,
            curves=curves,
            progress=False if args.quiet else None,
            **study,
        )
    swept = [_column(k) for k in _definition(parameters, seeds, study, curves)["swept"]]
    summary = summarize_sweep(runs, swept)
    summary.to_csv(args.out / "summary.csv", index=False)
    failed = int((runs["stopped_by"] == ERROR).sum())
    if failed == len(runs):
        # Nothing was measured (and there is nothing to draw): a script or a scheduler must
        # not take this for a result.
        print(
            f"fractalcrush: error: every run of {args.study} failed (the first: "
            f"{runs['error'].iloc[0]}); the rows are in {args.out}/runs",
            file=sys.stderr,
        )
        return 1
    if not args.no_figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from .. import plot

        fig = plot.figure_sweep(summary, swept)
        fig.savefig(args.out / "figure_sweep.png", dpi=120)
        plt.close(fig)
    if not args.quiet:
        print(
            f"{len(runs)} runs ({len(summary)} points x {len(seeds)} seeds), {failed} failed, "
            f"{runs['wall_time_s'].sum():.1f} s of compression; results in {args.out}/"
        )
    return 0
