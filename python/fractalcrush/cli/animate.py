"""``fractalcrush animate DIR --out crush.gif``: a movie of a run from its folder alone (its
checkpoint.fcs and run.json), drawn by `fractalcrush.plot.movie`."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from ..plot import movie
from ._common import CHECKPOINT, CliError, _drawing, _sources


def _extent(text: str) -> tuple[float, float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected x0,x1,y0,y1 (four numbers), got {text!r}")
    x0, x1, y0, y1 = values
    if not (x0 < x1 and y0 < y1):
        raise argparse.ArgumentTypeError(f"expected x0 < x1 and y0 < y1, got {text!r}")
    return values  # type: ignore[return-value]


def _positive(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def add_parser(sub, formatter_class) -> None:
    """The ``animate`` command on the command line's sub-parsers (`formatter_class`: the
    other commands' help format)."""
    p = sub.add_parser(
        "animate",
        help="a movie of a run's compression (Figure 12 beside the compression curve, one "
        "frame per chosen increment, the first before any crushing), from the run's folder",
        formatter_class=formatter_class,
    )
    p.add_argument("dir", type=Path, help="the --out folder of a run")
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        help="the movie to write: a .gif, or an .mp4 (needs the fractalcrush[movie] extra)",
    )
    p.add_argument(
        "--frames",
        type=_positive,
        default=movie.DEFAULT_FRAMES,
        help="frames: the grid before any crushing, then the rest spaced evenly in log stress "
        "(at most one per increment)",
    )
    p.add_argument("--fps", type=float, default=movie.DEFAULT_FPS, help="frames per second")
    p.add_argument(
        "--dpi",
        type=int,
        default=movie.MOVIE_DPI,
        help="dots per inch of a frame (11 x 5 inches; in [20, 600])",
    )
    p.add_argument(
        "--color-by",
        choices=("order", "coordination"),
        default="order",
        help="colour Figure 12 by size order r, or by co-ordination number C",
    )
    p.add_argument(
        "--extent",
        type=_extent,
        default=None,
        metavar="x0,x1,y0,y1",
        help="the region of Figure 12 (unit: grid of unit area; default the whole sample)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary line")


def _main(args: argparse.Namespace) -> int:
    """``fractalcrush animate DIR --out MOVIE``."""
    out: Path = args.dir
    if args.out.suffix.lower() not in movie.FORMATS:
        raise CliError(f"--out must end in .gif or .mp4, got {str(args.out)!r}")
    start = time.perf_counter()
    # (the run's record and checkpoint checked, and the lock taken only to write into `out`)
    with _drawing(out, [args.out], "--out") as run:
        _sources(out, run, {CHECKPOINT: "the movie"})  # of this run, whole
        written = movie.write(
            out,
            args.out,
            frames=args.frames,
            fps=args.fps,
            dpi=args.dpi,
            color_by="size" if args.color_by == "order" else "coordination",
            extent=args.extent,
            progress=not args.quiet and sys.stderr.isatty(),
        )
    if not args.quiet:
        print(
            f"fractalcrush: wrote {args.out} ({written} frames, "
            f"{args.out.stat().st_size / 1e6:.2f} MB) in {time.perf_counter() - start:.1f} s"
        )
    return 0
