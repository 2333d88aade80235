"""``fractalcrush resume DIR``: a run continued from its checkpoint, or a finished run
extended by a new stopping rule, to the same result as one uninterrupted run."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .._files import FolderLock
from ._common import (
    CHECKPOINT,
    RUN_JSON,
    STOPPING,
    CliError,
    _held_interrupt,
    _of_run,
    _read_run,
    _remove_stale,
    _Session,
    _write_json,
)
from .figures import _check_figures
from .options import _figure_choice, _stopping_from
from .plot import _redraw
from .run import _check_stopping, _drive


def _resume(args: argparse.Namespace, session: _Session) -> int:
    out: Path = args.dir
    if not out.exists():
        raise CliError(f"{out}: no such folder")
    if not out.is_dir():
        raise CliError(f"{out} is a file, not the folder of a run")
    with FolderLock(out, "run"):
        run = _read_run(out)
        target = _stopping_from(args)
        extend = any(target[k] is not None for k in STOPPING if k != "max_triangles")
        if not extend and target["max_triangles"] is not None:
            raise CliError(
                "--max-triangles on resume goes with a new target (--until-triangles, "
                "--until-stress, --increments or --until-void-ratio)"
            )
        if run.get("complete") is True and not extend:
            f = run.get("final") or {}
            three = (run.get("parameters") or {}).get("dimension") == 3
            finished = (
                f"fractalcrush: {out} is finished (stopped by {f.get('stopped_by', '?')} with "
                f"{f.get('n_triangles', '?')} {'tetrahedra' if three else 'triangles'} after "
                f"{f.get('increments', '?')} increments)"
            )
            asked = args.figures != () and any(
                getattr(args, k) is not None for k in ("figures", "format", "dpi")
            )
            if asked:
                # Figures asked of a finished run: drawn again, as `plot` draws them (the
                # run's files are not touched), rather than refused: that is what was asked.
                written = _redraw(out, run, _figure_choice(args), out)
                print(
                    f"{finished}; redrew {', '.join(written) or 'no figure'} from its files "
                    f"(as `fractalcrush plot {out}` does)",
                    file=sys.stderr,
                )
                return 0
            print(
                f"{finished}; nothing changed. Give --until-triangles, --until-stress, "
                "--increments or --until-void-ratio to extend it, or redraw its figures with "
                f"`fractalcrush plot {out}`",
                file=sys.stderr,
            )
            return 0
        _remove_stale(out)
        figures = _figure_choice(args)
        _check_figures(figures, len(run.get("parameters", {}).get("grid", (1, 1))))
        sample = _load(out, run)
        session.out = out
        if extend:
            if target["max_triangles"] is None:
                target["max_triangles"] = run["stopping"]["max_triangles"]
            _check_stopping(sample, target, run["derived"])
            run["stopping"] = target
            run["complete"] = False
            # The new target goes into the record before the compression starts: a resume of
            # an extension killed part-way continues to it (the record would otherwise still
            # say the run is finished, while its checkpoint holds part of the extension).
            with _held_interrupt():
                _write_json(out / RUN_JSON, run)
        held = [sample]
        del sample  # (held only by `held`, so that `_drive` can release it)
        return _drive(held, run, out, session, quiet=args.quiet, figures=figures, extended=extend)


def _load(out: Path, run: dict):
    """The run's sample: its checkpoint, or, if it has none (a run killed before its first
    save, or a checkpoint removed), a new sample from the recorded parameters, which the
    compression takes to the same result (the seed fixes every draw)."""
    from ..sample import Sample

    checkpoint = out / CHECKPOINT
    params = run.get("parameters")
    if checkpoint.is_file():
        try:
            sample = Sample.load(checkpoint)
        except OSError as e:
            raise CliError(f"cannot read {checkpoint}: {e.strerror or e}") from None
        # A checkpoint of another run (two runs into one folder, before the lock) would be
        # continued with the wrong record: refuse it.
        _of_run(checkpoint, sample.parameters(), run, out)
        return sample
    if not isinstance(params, dict):
        raise CliError(f"{out} holds no {CHECKPOINT} and its {RUN_JSON} no parameters")
    print(
        f"fractalcrush: {out} holds no {CHECKPOINT}; starting the run again from the "
        f"parameters in {RUN_JSON} (same seed, same result)",
        file=sys.stderr,
    )
    return Sample(**params)
