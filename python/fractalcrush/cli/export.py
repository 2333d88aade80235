"""``fractalcrush export DIR --out crush.vtkhdf|crush.pvd``: a run folder as a VTK time series
for ParaView, from its checkpoint alone (`fractalcrush.export.write_series`).

The frames are spaced as the movie's (evenly in log stress, `frame_increments`), or the
increments given; each is the sample after that increment, at time σ/σ0. Every bad argument
is one line and exit status 2 before anything is written.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .._files import FolderLock
from ._common import CHECKPOINT, CliError, _read_run


def _positive(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {v}")
    return v


def _increment(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected an increment (an integer), got {text!r}"
        ) from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"an increment is >= 0, got {v}")
    return v


def add_parser(sub) -> None:
    """The ``export`` command on the command line's sub-parsers."""
    from ..plot.movie import DEFAULT_FRAMES
    from .options import _Help

    p = sub.add_parser(
        "export",
        help="a run as a VTK time series for ParaView (.vtkhdf or .pvd), one frame per "
        "chosen increment, from the run's folder alone",
        formatter_class=_Help,
    )
    p.add_argument("dir", type=Path, help="the --out folder of a run")
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        help="the file to write: a .vtkhdf (one HDF5 file, VTK's VTKHDF format) or a .pvd (a "
        "ParaView collection, its .vtu frames in the folder of the same name beside it); needs "
        "the fractalcrush[vtk] extra",
    )
    which = p.add_mutually_exclusive_group()
    which.add_argument(
        "--frames",
        type=_positive,
        default=DEFAULT_FRAMES,
        help="frames, spaced evenly in log stress as the movie's (at most one per increment; "
        "the last is the run's final sample)",
    )
    which.add_argument(
        "--increments",
        type=_increment,
        nargs="+",
        default=None,
        metavar="K",
        help="the increments to export instead, ascending (0: the initial grid)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary line")


def _export(args: argparse.Namespace) -> int:
    """``fractalcrush export DIR --out FILE``."""
    from .. import export
    from ..plot.movie import frame_increments
    from ..sample import Sample

    out: Path = args.dir
    if not out.exists():
        raise CliError(f"{out}: no such folder")
    if not out.is_dir():
        raise CliError(f"{out} is a file, not the folder of a run")
    try:
        dest = export.check_series_output(args.out)
    except ValueError as e:
        raise CliError(f"--out: {e}") from None
    try:
        export.require_extra("h5py" if dest.suffix.lower() == ".vtkhdf" else "meshio")
    except ImportError as e:
        raise CliError(str(e)) from None
    start = time.perf_counter()
    with FolderLock(out, "run"):
        _read_run(out)  # a run's folder, recorded in full
        if not (out / CHECKPOINT).is_file():
            raise CliError(
                f"{out} holds no {CHECKPOINT}, from which the frames are made: finish the run "
                f"with `fractalcrush resume {out}`"
            )
        try:
            sample = Sample.load(out / CHECKPOINT)
        except OSError as e:
            raise CliError(f"cannot read {out / CHECKPOINT}: {e.strerror or e}") from None
        n = sample.n_increments
        if n == 0:
            raise CliError(f"the run in {out} has made no increment: there is nothing to export")
        if args.increments is None:
            increments = frame_increments(sample.history, args.frames)
        else:
            increments = args.increments
            bad = [k for k in increments if k > n]
            if bad or any(b <= a for a, b in zip(increments, increments[1:], strict=False)):
                raise CliError(
                    f"--increments must be ascending increments in [0, {n}] (the run made "
                    f"{n}), got {' '.join(map(str, increments))}"
                )
        try:
            written = export.write_series(
                sample, dest, increments, progress=not args.quiet and sys.stderr.isatty()
            )
        except OSError as e:
            raise CliError(f"cannot write {dest}: {e.strerror or e}") from None
    if not args.quiet:
        last = int(increments[-1])
        reached = sample.history.stress[last - 1] / export.stress_unit(sample) if last else 0.0
        print(
            f"fractalcrush: wrote {dest} ({written} frames, increments {int(increments[0])} to "
            f"{last}, σ/σ0 up to {reached:.4g}) in {time.perf_counter() - start:.1f} s"
        )
    return 0
