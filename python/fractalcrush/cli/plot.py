"""``fractalcrush plot DIR``: a run's figures drawn again from its files, without
re-running."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ._common import CHECKPOINT, HISTORY, CliError, _drawing, _make_folder, _sources
from .figures import _figure12_source, _write_figures
from .options import _figure_choice


def _plot(args: argparse.Namespace) -> int:
    """``fractalcrush plot DIR``: the figures of a run drawn again from its files (Figure 12
    from checkpoint.fcs, Figure 13 from history.npz and run.json's K and e0); nothing is
    compressed and no other file is changed."""
    out: Path = args.dir
    figures = _figure_choice(args)
    if not figures["names"]:
        raise CliError("--figures none draws nothing: give 12, 13 or 12,13")
    dest: Path = args.out if args.out is not None else out
    start = time.perf_counter()
    if out.is_dir():
        _make_folder(dest)
    files = [dest / f"figure{name}.{figures['format']}" for name in figures["names"]]
    with _drawing(out, files, "--out") as run:
        if run.get("complete") is not True:
            print(
                f"fractalcrush: note: the run in {out} is not finished (run.json: complete is "
                "false); the figures show what its files hold",
                file=sys.stderr,
            )
        written = _redraw(out, run, figures, dest)
    if not args.quiet:
        print(
            f"fractalcrush: drew {', '.join(written)} in {time.perf_counter() - start:.2f} s; "
            f"in {dest}/"
        )
    return 0


def _redraw(out: Path, run: dict, figures: dict, dest: Path) -> list[str]:
    """Draw `figures` of the run in `out` from its files into `dest` (the caller holds the
    lock of `out` if it writes there); returns the names of the files written."""
    needs = {"12": (CHECKPOINT, "Figure 12"), "13": (HISTORY, "Figure 13")}
    sample, history = _sources(out, run, dict(needs[name] for name in figures["names"]))
    drawn = None
    if sample is not None:
        if history is None:
            history = sample.history
        drawn = _figure12_source(sample, figures, run)
        del sample
    if history is None or not len(history):
        raise CliError(f"the run in {out} has made no increment: there is nothing to draw")
    derived = run["derived"]
    _write_figures(drawn, history, dest, figures, k=derived["k"], e0=derived["e0"])
    return [f"figure{name}.{figures['format']}" for name in figures["names"]]
