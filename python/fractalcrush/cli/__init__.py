"""Command line of fractalcrush: one module per command (`run`, `resume`, `plot`, `sweep`,
`animate`, `export`), beside `options` (the parser), `figures` and `_common`.

    fractalcrush run [options]      run a scene (default: the paper's) and write its results
    fractalcrush resume DIR         continue a run from its checkpoint, or extend a finished one
    fractalcrush plot DIR           redraw a run's figures from its files, without re-running
    fractalcrush sweep STUDY.toml   a parameter study (cli/sweep.py over fractalcrush.sweep)
    fractalcrush animate DIR --out crush.gif   a movie of a run (cli/animate.py)
    fractalcrush export DIR --out crush.vtkhdf  a run for ParaView (cli/export.py)
    fractalcrush calibrate data.csv --out DIR  fit m, a, σ0, K, e0 to a test (cli/calibrate.py)

`run` writes into ``--out`` (default ``./fractalcrush-out``): ``figure12.png`` (pattern of
fractured triangles; a picture of size orders above 200,000 triangles), ``figure13.png`` (the
seven panels of the paper's Figure 13; ``--figures``, ``--format png|pdf|svg``, ``--dpi``),
``history.csv`` (the initial state, then one row per stress increment), ``history.npz`` (the
raw record, one row per increment), ``run.json`` (every parameter, the seed, the package
version, the wall time, the final state) and ``checkpoint.fcs`` (the whole sample, for
`resume`). ``docs/outputs.md`` lists every column and key with its unit and equation.

Every failure is one line on stderr and exit status 2, and the arguments are checked before
anything is written. A folder belongs to one run: a lock file (``.fractalcrush.lock``, holding
the owner's process id) refuses a second live run, and a folder holding a finished or
interrupted run is refused unless ``--force``. Ctrl-C at any moment prints one line, exits with
status 130 and leaves a folder that `resume` completes.
"""

from __future__ import annotations

import sys
import warnings

from ._common import EXIT_INTERRUPTED, EXIT_USAGE, CliError, _Session
from .options import _apply_scene, _given, _parser
from .plot import _plot
from .resume import _resume
from .run import _run

__all__ = ["EXIT_INTERRUPTED", "EXIT_USAGE", "CliError", "main"]


#: What `main` reports as one line (anything else is a bug, and keeps its traceback).
_FAILURES = (CliError, ValueError, TypeError, OverflowError, OSError, MemoryError, RuntimeError)


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    session = _Session()
    try:
        with warnings.catch_warnings():
            # The package's warnings (ModelWarning, CapacityWarning) are messages of the run:
            # each shown once, as one line, and kept for run.json.
            warnings.simplefilter("always", UserWarning)
            warnings.showwarning = session.show
            if args.command == "run":
                scene = None
                if args.scene is not None:
                    scene = _apply_scene(args, parser, _given(argv))
                return _run(args, session, scene)
            if args.command == "sweep":
                from .sweep import _main as sweep_main

                return sweep_main(args)
            if args.command == "plot":
                return _plot(args)
            if args.command == "calibrate":
                from .calibrate import _main as calibrate_main

                return calibrate_main(args)
            if args.command == "animate":
                from .animate import _main as animate_main

                return animate_main(args)
            if args.command == "export":
                from .export import _export

                return _export(args)
            return _resume(args, session)
    except KeyboardInterrupt:
        if session.out is None:
            print("fractalcrush: interrupted before anything was written", file=sys.stderr)
        else:
            print(
                f"fractalcrush: interrupted; {session.out} is saved as far as the run got. "
                f"Continue with: fractalcrush resume {session.out}",
                file=sys.stderr,
            )
        return EXIT_INTERRUPTED
    except _FAILURES as e:
        text = " ".join(str(e).split()) or type(e).__name__
        print(f"fractalcrush: error: {text}", file=sys.stderr)
        return EXIT_USAGE
