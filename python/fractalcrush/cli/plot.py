"""``fractalcrush plot DIR``: a run's figures drawn again from its files, without
re-running."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .._files import FolderLock
from ._common import CHECKPOINT, CliError, _make_folder, _read_run
from .figures import _figure12_source, _write_figures
from .options import _figure_choice


def _plot(args: argparse.Namespace) -> int:
    """``fractalcrush plot DIR``: the figures of a run drawn again from its files (Figure 12
    from checkpoint.fcs, Figure 13 from history.npz and run.json's K and e0); nothing is
    compressed and no other file is changed."""
    out: Path = args.dir
    if not out.exists():
        raise CliError(f"{out}: no such folder")
    if not out.is_dir():
        raise CliError(f"{out} is a file, not the folder of a run")
    figures = _figure_choice(args)
    if not figures["names"]:
        raise CliError("--figures none draws nothing: give 12, 13 or 12,13")
    dest: Path = args.out if args.out is not None else out
    start = time.perf_counter()
    with FolderLock(out, "run"):
        run = _read_run(out)
        if run.get("complete") is not True:
            print(
                f"fractalcrush: note: the run in {out} is not finished (run.json: complete is "
                "false); the figures show what its files hold",
                file=sys.stderr,
            )
        _make_folder(dest)
        written = _redraw(out, run, figures, dest)
    if not args.quiet:
        print(
            f"fractalcrush: drew {', '.join(written)} in {time.perf_counter() - start:.2f} s; "
            f"in {dest}/"
        )
    return 0


def _redraw(out: Path, run: dict, figures: dict, dest: Path) -> list[str]:
    """Draw `figures` of the run in `out` from its files into `dest` (the caller holds the
    lock of `out`); returns the names of the files written."""
    from ..history import History
    from ..sample import Sample

    need = {"12": CHECKPOINT, "13": "history.npz"}
    for name in figures["names"]:
        if not (out / need[name]).is_file():
            raise CliError(
                f"{out} holds no {need[name]}, from which Figure {name} is drawn: the run has "
                f"not written its outputs (finish it with `fractalcrush resume {out}`)"
            )
    history = None
    if "13" in figures["names"]:
        try:
            history = History.load(out / "history.npz")
        except ValueError as e:
            raise CliError(f"cannot draw Figure 13: {e}") from None
    drawn = None
    if "12" in figures["names"]:
        try:
            sample = Sample.load(out / CHECKPOINT)
        except OSError as e:
            raise CliError(f"cannot read {out / CHECKPOINT}: {e.strerror or e}") from None
        if history is None:
            history = sample.history
        drawn = _figure12_source(sample, figures, run)
        del sample
    if history is None or not len(history):
        raise CliError(f"the run in {out} has made no increment: there is nothing to draw")
    _write_figures(drawn, history, dest, figures, **run["derived"])
    return [f"figure{name}.{figures['format']}" for name in figures["names"]]
