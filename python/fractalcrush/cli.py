"""Command line of fractalcrush.

    fractalcrush run [options]      run a scene (default: the paper's) and write its results
    fractalcrush resume DIR         continue a run from its checkpoint, or extend a finished one
    fractalcrush plot DIR           redraw a run's figures from its files, without re-running
    fractalcrush sweep STUDY.toml   a parameter study (fractalcrush.sweep; see its module)
    fractalcrush animate DIR --out crush.gif   a movie of a run (fractalcrush.movie)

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

import argparse
import contextlib
import io
import json
import math
import os
import signal
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np

from ._files import FolderLock, tmp_name

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
CHECKPOINT = "checkpoint.fcs"
RUN_JSON = "run.json"
LOCK = FolderLock.NAME
#: The files a run writes (``--force`` removes these, and only these).
#: Formats of the figures (``--format``).
FORMATS = ("png", "pdf", "svg")
FIGURES = ("12", "13")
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


class _Parser(argparse.ArgumentParser):
    """Bad arguments: one line and exit status 2, no usage dump, no traceback."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see --help)\n")


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Defaults in the help, except where there is none to show (None, or said in the text)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.default is None or "default:" in text:
            return text
        return super()._get_help_string(action)


def _grid(text: str) -> tuple[int, ...]:
    """``IxJ`` (the plane) or ``IxJxK`` (a block of cubes of tetrahedra)."""
    try:
        sides = tuple(int(v) for v in text.lower().split("x"))
    except ValueError:
        sides = ()
    if len(sides) not in (2, 3):
        raise argparse.ArgumentTypeError(
            f"grid must look like 5x5, got {text!r} (or 5x5x5 for a block of cubes)"
        ) from None
    return sides


def _positions(text: str) -> list[int]:
    try:
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"voids must look like 0,7,19 (integers), got {text!r}"
        ) from None


#: Options of `run` that a scene file may not set (they say where and how to write, not what).
_NOT_IN_SCENES = {"command", "scene", "out", "force", "quiet", "no_figures"}


def _given(argv: list[str] | None) -> set[str]:
    """The `run` options given on the command line, by their `dest`: parsed again with every
    default suppressed, so that a value equal to its default counts as given (and wins over the
    scene) as much as any other."""
    p = _parser()
    for action in p.run_parser._actions:  # type: ignore[attr-defined]
        action.default = argparse.SUPPRESS
    return set(vars(p.parse_args(argv))) - {"command"}


def _apply_scene(
    args: argparse.Namespace, parser: argparse.ArgumentParser, given: set[str]
) -> dict:
    """Read `args.scene` (TOML) into `args`: each key is a `run` option by its name (dashes or
    underscores), its value a TOML value of that option's type, checked as the option would be
    (integers for counts, [20, 2400] for dpi, one of the choices); an option given on the
    command line (`given`, see `_given`) wins. Everything is checked here, before anything is
    written. Returns the table as read, for run.json."""
    import tomllib

    from ._files import read_text

    path: Path = args.scene
    try:
        table = tomllib.loads(read_text(path, "the scene"))
    except tomllib.TOMLDecodeError as e:
        raise CliError(f"the scene {path} is not TOML: {e}") from None
    except RecursionError:
        raise CliError(f"the scene {path} is not a scene: its arrays nest too deeply") from None
    run = parser.run_parser  # type: ignore[attr-defined]
    actions: dict[str, argparse.Action] = {}
    for a in run._actions:  # the first action of a dest (--figures, not --no-figures)
        if a.dest not in _NOT_IN_SCENES:
            actions.setdefault(a.dest, a)
    unknown = sorted(
        k for k in table if k.replace("-", "_") not in actions and k not in _SCENE_ONLY
    )
    if unknown:
        raise CliError(
            f"the scene {path} sets {', '.join(unknown)}, which are not options of run "
            f"(known: {', '.join(sorted(actions))})"
        )
    applied = set()
    for key, value in table.items():
        if key in _SCENE_ONLY:
            continue
        action = actions[key.replace("-", "_")]
        if action.dest in given:
            continue  # given on the command line
        try:
            value = _scene_value(action, value)
        except (argparse.ArgumentTypeError, ValueError) as e:
            text = str(e).removeprefix(f"{action.dest} ")  # (_grid names the grid itself)
            raise CliError(f"the scene {path}: {key} {text}") from None
        setattr(args, action.dest, value)
        applied.add(action.dest)
    args.scene_keys = applied
    return table


def _scene_value(action: argparse.Action, value):
    """A scene's `value` for `action`, as the command line would have made it; raises
    `argparse.ArgumentTypeError` or `ValueError` with what is wrong (after the key's name)."""
    if action.dest == "grid":
        if isinstance(value, str):
            return _grid(value)
        if (
            isinstance(value, list)
            and len(value) in (2, 3)
            and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
        ):
            return tuple(value)
        raise ValueError(f'must be [i, j] or "IxJ" ([i, j, k] or "IxJxK" in 3-D), got {value!r}')
    if action.choices is not None:
        if not isinstance(value, str) or value not in action.choices:
            raise ValueError(f"must be one of {sorted(action.choices)}, got {value!r}")
        return value
    if action.type in (int, _count):
        if isinstance(value, float) and value.is_integer():
            value = int(value)  # 5e5
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"must be an integer, got {value!r}")
        return value
    if action.type is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"must be a number, got {value!r}")
        return float(value)
    if action.type is _positions:
        if isinstance(value, list) and all(
            isinstance(v, int) and not isinstance(v, bool) for v in value
        ):
            return value
        if isinstance(value, str):
            return _positions(value)
        raise ValueError(f"must be a list of integers, e.g. [0, 7, 19], got {value!r}")
    if action.type is _figure_list:
        if isinstance(value, list) and all(
            isinstance(v, (int, str)) and not isinstance(v, bool) for v in value
        ):
            return _figure_list(",".join(str(v) for v in value)) if value else ()
        if isinstance(value, (int, str)) and not isinstance(value, bool):
            return _figure_list(str(value))
        raise ValueError(f'must be a list such as [12, 13], or "none", got {value!r}')
    if action.type is _dpi:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"must be an integer in [20, 2400] dots per inch, got {value!r}")
        return _dpi(str(value))
    raise ValueError(f"cannot be set by a scene, got {value!r}")  # (no such option today)


def _in_scene(args: argparse.Namespace, error: Exception) -> CliError:
    """`error` (a check of the run's arguments) as one line, naming the scene file and its key
    when the argument at fault came from the scene."""
    text = " ".join(str(error).split())
    keys = getattr(args, "scene_keys", set())
    named = sorted(k for k in keys if k in text or k.replace("_", "-") in text)
    if args.scene is None or not named:
        return error if isinstance(error, CliError) else CliError(text)
    return CliError(f"the scene {args.scene}, key {', '.join(named)}: {text}")


#: Keys of a scene file that are not options of `run`: the materials and where they are.
_SCENE_ONLY = {"materials", "material_map"}


def _scene_materials(path: Path, table: dict, args: argparse.Namespace) -> dict:
    """`m`, `a` and `sigma0` as i × j maps (one value per square) from a scene's
    ``[materials]`` (a table per material, named by one character, of any of m, a and sigma0;
    the run's options fill in the rest) and ``material_map`` (one string per row of squares,
    the top row first as Figure 12 draws it, one character per square from the left). Empty
    without materials."""
    materials, rows = table.get("materials"), table.get("material_map")
    if materials is None and rows is None:
        return {}
    where = f"the scene {path}"
    if not isinstance(materials, dict) or not materials:
        raise CliError(f"{where}: [materials] must name at least one material, e.g. [materials.A]")
    misplaced = [
        n for n, spec in materials.items() if isinstance(spec, dict) and "material_map" in spec
    ]
    if misplaced:
        raise CliError(
            f"{where}: material_map is read as a key of [materials.{misplaced[0]}]: put it above "
            "the [materials] tables (in TOML a key after a table's header belongs to the table)"
        )
    if rows is None:
        raise CliError(f"{where}: [materials] needs a material_map (one string per row)")
    defaults = {"m": args.m, "a": args.a, "sigma0": args.sigma0}
    params = {}
    for name, spec in materials.items():
        if len(name) != 1 or not isinstance(spec, dict):
            raise CliError(
                f"{where}: each material is a table named by one character, e.g. "
                f"[materials.A] m = 5, got {name!r} = {spec!r}"
            )
        bad = sorted(set(spec) - set(defaults))
        if bad:
            raise CliError(f"{where}: material {name} sets {', '.join(bad)}; allowed: m, a, sigma0")
        for k, v in spec.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise CliError(f"{where}: material {name}: {k} must be a finite number, got {v!r}")
        params[name] = {**defaults, **{k: float(v) for k, v in spec.items()}}
    if len(args.grid) == 3:
        raise CliError(
            f"{where}: material_map gives squares of the plane grid; for the {args.grid} block "
            "give m, a, sigma0 per initial tetrahedron from Python"
        )
    i, j = args.grid
    if (
        not isinstance(rows, list)
        or len(rows) != j
        or not all(isinstance(r, str) and len(r) == i for r in rows)
    ):
        raise CliError(
            f"{where}: material_map must be {j} strings (rows, the top one first) of {i} "
            f"characters (squares, from the left) for the {i}x{j} grid"
        )
    unknown = sorted({c for r in rows for c in r} - set(params))
    if unknown:
        raise CliError(
            f"{where}: material_map uses {', '.join(map(repr, unknown))}, not in [materials] "
            f"({', '.join(sorted(params))})"
        )
    # Sample's maps are indexed [column from the left, row from the base].
    return {
        k: [[params[rows[j - 1 - y][x]][k] for y in range(j)] for x in range(i)] for k in defaults
    }


def _count(text: str) -> int:
    """A count given as an integer or as a float of integer value (``5e5``, ``130000.0``)."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected an integer (such as 500000 or 5e5), got {text!r}"
        ) from None
    if not math.isfinite(v) or v != math.floor(v):
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r} (not a whole number)")
    return int(v)


def _stopping_options(g, *, resume: bool) -> None:
    """The stopping rules, shared by `run` and `resume` (where they extend the run)."""
    g.add_argument(
        "--until-triangles",
        type=_count,
        help="stop once the sample has this many (an integer; 5e5 is read as 500000)",
    )
    g.add_argument(
        "--until-stress", type=float, help="stop before exceeding this stress (unit: sigma0)"
    )
    g.add_argument(
        "--increments",
        type=_count,
        help="stop once the run has made this many increments in all, counted from its start "
        + (
            "(the increments already made count: 300 on a run at 200 makes 100 more)"
            if resume
            else "(a resume with --increments N goes on to N in all)"
        ),
    )
    g.add_argument(
        "--until-void-ratio",
        type=float,
        help="stop after the increment at which the void ratio of eq. (10) "
        + ("(with the run's K and e0, run.json: derived) " if resume else "(--k, --e0) ")
        + "falls to this or below; 0 ends the run where the work equation ends",
    )
    g.add_argument(
        "--max-triangles",
        type=_count,
        help="memory cap: stop, sample intact, before a pass would exceed it "
        + (
            "(default: the run's own cap if it set one, else as for run)"
            if resume
            else "(default: max(2 x until-triangles, 10^6), or 10^7 without until-triangles)"
        ),
    )


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="fractalcrush",
        description="Simulate the one-dimensional compression of a crushable granular "
        "aggregate (Robertson, Bolton & McDowell 1997).",
    )
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser(
        "run",
        help="run a scene (default: the paper's 5x5 grid, m = 5, a = 4, to 130,000 triangles)",
        formatter_class=_Help,
    )
    run.add_argument(
        "--preset",
        choices=["paper-1997", "recommended", "quenched"],
        default=None,
        help="named settings (docs/accuracy.md); explicit options below override them",
    )
    p.run_parser = run  # type: ignore[attr-defined]  (the scene file's options are run's)
    run.add_argument(
        "--scene",
        type=Path,
        default=None,
        help="a TOML file of the scene: grid (e.g. [5, 5]), boundary, voids, materials "
        '([materials.A] m = 5, a = 4 ... and material_map = ["ABABA", ...], one string '
        "per row of squares, the top row first; a material's own m, a, sigma0 win over "
        "--m, --a, --sigma0) and any option below by its name (until_triangles = 20000, "
        "m = 5, ...); other options given on the command line win",
    )
    g = run.add_argument_group("model (eq. (1): Ps = exp(-(d/d0)^2 (s/s0)^m / (C-2)^a))")
    g.add_argument(
        "--grid",
        type=_grid,
        default=(5, 5),
        help="squares along x and y, IxJ, each side in [1, 4096]; or IxJxK, a block of cubes "
        "along x, y and z (the model in 3-D: tetrahedra, Figure 12 as sections)",
    )
    g.add_argument("--m", type=float, default=5.0, help="Weibull modulus m, in (0, 1000]")
    g.add_argument("--a", type=float, default=4.0, help="co-ordination exponent a, in [0, 100]")
    g.add_argument(
        "--sigma0",
        type=float,
        default=1.0,
        help="tensile strength of the initial triangles; every stress is in its unit",
    )
    g.add_argument("--seed", type=int, default=0, help="seed of the random number generator")
    g.add_argument(
        "--boundary",
        choices=["walls", "periodic"],
        default="walls",
        help="walls: the paper's sides, each adding one to the co-ordination of the triangles "
        "along it; periodic: wrap-around (a torus), no side adds anything",
    )
    g.add_argument(
        "--voids",
        type=_positions,
        default=[],
        help="initial triangles that are voids: their positions in the order of "
        "Sample.leaves() on a new sample, comma-separated (e.g. 0,7,19)",
    )
    g = run.add_argument_group("stress stepping")
    g.add_argument(
        "--initial-survival",
        type=float,
        default=None,
        help="survival probability of an initial triangle at the first stress (default: 0.98)",
    )
    g.add_argument(
        "--factor", type=float, default=None, help="stress ratio per increment (default: 1.01)"
    )
    g.add_argument(
        "--tolerance",
        type=float,
        default=None,
        help="passes repeat until fewer than this fraction of triangles fracture (0: none) "
        "(default: 0.02)",
    )
    g.add_argument("--max-passes", type=int, default=10_000, help="cap on passes per increment")
    g.add_argument(
        "--snapshot-every", type=int, default=35, help="increments between size distributions"
    )
    g.add_argument(
        "--sampler",
        choices=["paper", "classes"],
        default=None,
        help="paper: a uniform draw per triangle per pass; classes: a binomial draw per "
        "(size, co-ordination) class, same distribution, cost proportional to fractures "
        "(default: paper)",
    )
    g.add_argument(
        "--strength",
        choices=["paper", "quenched"],
        default=None,
        help="paper: every pass a fresh trial; quenched: each grain draws its strength once "
        "(default: paper)",
    )
    g.add_argument(
        "--stepping",
        choices=["increments", "continuous"],
        default=None,
        help="quenched only: continuous (exact, event-driven; the default) or increments "
        "(passes at each stress until none is past its threshold)",
    )
    _stopping_options(
        run.add_argument_group(
            "stopping (default: --until-triangles 130000 when no other rule is given)"
        ),
        resume=False,
    )
    g = run.add_argument_group("derived quantities (eq. (10))")
    g.add_argument(
        "--k",
        type=float,
        default=None,
        help="K of eq. (10), unit: sigma0 (default: 0.0005 for triangles, 0.00005 for tetrahedra, "
        "the same grains)",
    )
    g.add_argument("--e0", type=float, default=None, help="initial void ratio e0 (default: 0.7)")
    g = run.add_argument_group("output")
    g.add_argument("--out", type=Path, default=Path("fractalcrush-out"), help="output folder")
    g.add_argument(
        "--force",
        action="store_true",
        help="replace the run already in --out (its outputs are removed; other files stay)",
    )
    g.add_argument(
        "--checkpoint-every",
        type=int,
        default=0,
        help="save the sample every N increments (0: only at the end and on Ctrl-C)",
    )
    _figure_options(g)
    g.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    res = sub.add_parser(
        "resume",
        help="continue a run from DIR/checkpoint.fcs; with a stopping rule, extend it",
        formatter_class=_Help,
    )
    res.add_argument("dir", type=Path, help="the --out folder of an earlier run")
    _stopping_options(
        res.add_argument_group(
            "new target (replaces the run's stopping rules; the result is bit-identical to "
            "a single run to it)"
        ),
        resume=True,
    )
    res.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    # No defaults here: figure options given to a finished run ask for its figures again.
    _figure_options(res, defaults=False)
    plo = sub.add_parser(
        "plot",
        help="redraw a run's figures from its files, without re-running (Figure 12 from "
        "checkpoint.fcs, Figure 13 from history.npz)",
        formatter_class=_Help,
    )
    plo.add_argument("dir", type=Path, help="the --out folder of a run")
    plo.add_argument(
        "--out",
        type=Path,
        default=None,
        help="folder to write the figures into (default: DIR itself)",
    )
    _figure_options(plo, none=False)
    plo.add_argument("--quiet", action="store_true", help="no summary line")
    from .sweep import add_parser as add_sweep_parser

    add_sweep_parser(sub)
    from .movie import add_parser as add_animate_parser

    add_animate_parser(sub)
    return p


def _figure_list(text: str) -> tuple[str, ...]:
    if text.strip().lower() == "none":
        return ()
    names = tuple(dict.fromkeys(v.strip() for v in text.split(",")))
    if not names or any(v not in FIGURES for v in names):
        raise argparse.ArgumentTypeError(f"expected 12, 13, 12,13 or none, got {text!r}")
    return names


def _dpi(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 20 <= v <= 2400:
        raise argparse.ArgumentTypeError(f"must be in [20, 2400] dots per inch, got {v}")
    return v


def _figure_options(g, *, defaults: bool = True, none: bool = True) -> None:
    """--figures, --format, --dpi (and --no-figures where drawing none makes sense). Without
    `defaults` they stay None when not given (`_figure_choice` fills them in)."""
    g.add_argument(
        "--figures",
        type=_figure_list,
        default=FIGURES if defaults else None,
        metavar="12,13|none" if none else "12,13",
        help="which of the paper's figures to draw (default: both)"
        + ("" if defaults else "; given to a finished run, they are drawn again from its files"),
    )
    if none:
        g.add_argument(
            "--no-figures",
            dest="figures",
            action="store_const",
            const=(),
            help="draw no figure (the same as --figures none)",
        )
    g.add_argument(
        "--format",
        choices=FORMATS,
        default="png" if defaults else None,
        help="file format of the figures (default: png); pdf and svg draw Figure 12 as "
        "vectors up to 200,000 triangles, as an embedded picture above",
    )
    g.add_argument(
        "--dpi",
        type=_dpi,
        default=None,
        help="resolution of the figures, dots per inch (default: 150 for Figure 12, 120 for "
        "Figure 13); also sets the pixels of Figure 12 drawn as a picture",
    )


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
            if args.command == "animate":
                from .movie import _main as animate_main

                return animate_main(args)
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


# -- run and resume -------------------------------------------------------------------------
def _run(args: argparse.Namespace, session: _Session, scene: dict | None = None) -> int:
    from . import __version__
    from .history import DEFAULT_E0, default_k
    from .sample import PRESETS, Sample

    stop = _stopping_from(args)
    if all(stop[k] is None for k in STOPPING if k != "max_triangles"):
        stop["until_triangles"] = DEFAULT_UNTIL_TRIANGLES
    if args.checkpoint_every < 0:
        raise CliError(f"--checkpoint-every must be >= 0, got {args.checkpoint_every}")
    chosen = {
        k: v
        for k, v in {
            "initial_survival": args.initial_survival,
            "factor": args.factor,
            "tolerance": args.tolerance,
            "sampler": args.sampler,
            "strength": args.strength,
            "stepping": args.stepping,
        }.items()
        if v is not None
    }
    settings = {**(PRESETS[args.preset] if args.preset else {}), **chosen}
    model = {"m": args.m, "a": args.a, "sigma0": args.sigma0}
    if scene is not None:
        model.update(_scene_materials(args.scene, scene, args))
    derived = {
        "k": default_k(len(args.grid)) if args.k is None else args.k,
        "e0": DEFAULT_E0 if args.e0 is None else args.e0,
    }
    figures = _figure_choice(args)
    # matplotlib's import starts here, beside the sample's making and first save too
    preload = _preload_matplotlib() if figures["names"] else None
    try:
        sample = Sample(
            grid=args.grid,
            seed=args.seed,
            **model,
            max_passes=args.max_passes,
            snapshot_every=args.snapshot_every,
            boundary=args.boundary,
            voids=args.voids,
            **settings,
        )
        # The engine's own check of the first increment's stress (within [1e-300, 1e300]
        # for the scene's sigma0, m and initial_survival), asked now rather than met after
        # run.json and the checkpoint are written.
        sample.next_stress  # noqa: B018
        _check_derived(derived)
        _check_stopping(sample, stop, derived)
    except (CliError, ValueError, TypeError, OverflowError) as e:
        raise _in_scene(args, e) from None
    out: Path = args.out
    _make_folder(out)
    with FolderLock(out, "run"):
        _claim(out, force=args.force)
        _remove_stale(out)
        run = {
            "command": "fractalcrush run",
            "package_version": __version__,
            "preset": args.preset,
            "scene": None if scene is None else {"file": str(args.scene), "table": scene},
            "parameters": sample.parameters(),
            "seed": sample.seed,
            "stopping": stop,
            "derived": derived,
            "checkpoint_every": args.checkpoint_every,
            "wall_time_s": 0.0,
            "complete": False,
        }
        # The folder is resumable from here on: the record first (from its parameters alone
        # `resume` can start the run again, to the same result), then a checkpoint.
        session.out = out
        with _held_interrupt():
            _write_json(out / RUN_JSON, run)
            _save(sample, out)
        held = [sample]
        del sample  # (held only by `held`, so that `_drive` can release it)
        return _drive(held, run, out, session, quiet=args.quiet, figures=figures, preload=preload)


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
            finished = (
                f"fractalcrush: {out} is finished (stopped by {f.get('stopped_by', '?')} with "
                f"{f.get('n_triangles', '?')} triangles after {f.get('increments', '?')} "
                "increments)"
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
        # (matplotlib's import beside the load of the checkpoint too)
        preload = _preload_matplotlib() if figures["names"] else None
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
        session.out = out
        held = [sample]
        del sample  # (held only by `held`, so that `_drive` can release it)
        return _drive(
            held,
            run,
            out,
            session,
            quiet=args.quiet,
            figures=figures,
            extended=extend,
            preload=preload,
        )


def _load(out: Path, run: dict):
    """The run's sample: its checkpoint, or, if it has none (a run killed before its first
    save, or a checkpoint removed), a new sample from the recorded parameters, which the
    compression takes to the same result (the seed fixes every draw)."""
    from .sample import Sample

    checkpoint = out / CHECKPOINT
    params = run.get("parameters")
    if checkpoint.is_file():
        try:
            sample = Sample.load(checkpoint)
        except OSError as e:
            raise CliError(f"cannot read {checkpoint}: {e.strerror or e}") from None
        # A checkpoint of another run (two runs into one folder, before the lock) would be
        # continued with the wrong record: refuse it.
        saved = json.loads(json.dumps(sample.parameters()))
        if isinstance(params, dict) and params != saved:
            differ = sorted(k for k in {*params, *saved} if params.get(k) != saved.get(k))
            raise CliError(
                f"{checkpoint} is not the run of {out / RUN_JSON}: they differ in "
                f"{', '.join(differ)}"
            )
        return sample
    if not isinstance(params, dict):
        raise CliError(f"{out} holds no {CHECKPOINT} and its {RUN_JSON} no parameters")
    print(
        f"fractalcrush: {out} holds no {CHECKPOINT}; starting the run again from the "
        f"parameters in {RUN_JSON} (same seed, same result)",
        file=sys.stderr,
    )
    return Sample(**params)


def _figure_choice(args: argparse.Namespace) -> dict:
    """The figures asked for: names, format and dpi (not given: both figures, png)."""
    names = FIGURES if args.figures is None else args.figures
    return {"names": names, "format": args.format or "png", "dpi": args.dpi}


# -- plot ------------------------------------------------------------------------------------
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
    from .history import History
    from .sample import Sample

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
        drawn = _figure12_source(sample, figures)
        del sample
    if history is None or not len(history):
        raise CliError(f"the run in {out} has made no increment: there is nothing to draw")
    _write_figures(drawn, history, dest, figures, **run["derived"])
    return [f"figure{name}.{figures['format']}" for name in figures["names"]]


def _stopping_from(args: argparse.Namespace) -> dict:
    return {k: getattr(args, k) for k in STOPPING}


def _drive(
    held: list,
    run: dict,
    out: Path,
    session: _Session,
    *,
    quiet: bool,
    figures: dict,
    extended: bool = False,
    preload: threading.Thread | None = None,
) -> int:
    """Compress the sample (`held`, a list holding only it) to the run's stopping rule,
    checkpointing as asked; write every output. The time of each stage goes into run.json
    (``timings``) and the summary. A sample drawn as a picture is released (taken out of
    `held`) once it is saved and its picture taken, before matplotlib is imported: the figures
    then cost no memory on top of the sample's."""
    sample = held.pop()
    stop = run["stopping"]
    timings = {"compression_s": 0.0}
    # matplotlib is imported on a thread (`preload`, if the caller has not started it) while
    # the engine compresses (it releases the GIL), on the core the compression leaves idle;
    # only when a figure is asked. (A daemon: a failure or Ctrl-C before the figures ends
    # the process without waiting for it.)
    if preload is None and figures["names"]:
        preload = _preload_matplotlib()
    derived = run["derived"]
    stopped_by = _reached(sample, stop, derived, extended)
    interrupted = False
    if stopped_by is None:
        start = time.perf_counter()
        try:
            stopped_by = _compress(sample, stop, derived, out, int(run["checkpoint_every"]), quiet)
        except KeyboardInterrupt:
            interrupted = True
            stopped_by = "interrupted"
        finally:
            timings["compression_s"] = time.perf_counter() - start
            run["wall_time_s"] = float(run.get("wall_time_s", 0.0)) + timings["compression_s"]
    history = sample.history
    # The sample and its record first, together: whatever happens next, `resume` can finish.
    start = time.perf_counter()
    with _held_interrupt():
        _save(sample, out)
        timings["checkpoint_s"] = time.perf_counter() - start
        run["complete"] = False
        run["final"] = _final(sample, history, derived, stopped_by)
        run["warnings"] = session.warnings
        _write_json(out / RUN_JSON, run)
    if interrupted:
        print(
            f"fractalcrush: interrupted after {len(history)} increments; checkpoint saved. "
            f"Continue with: fractalcrush resume {out}",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    start = time.perf_counter()
    with _held_interrupt():
        _write_history(history, out, **derived)
    timings["history_s"] = time.perf_counter() - start
    start = time.perf_counter()
    described = str(sample)
    if figures["names"]:
        # Drawing a large sample takes a while, so it stays interruptible; the outputs
        # already written and the record say the run is not complete until it is done.
        drawn = _figure12_source(sample, figures)
        del sample  # a picture, or a small sample still referred to by `drawn`
        _end_preload(preload)
        _write_figures(drawn, history, out, figures, **derived)
    timings["figures_s"] = time.perf_counter() - start
    run["timings"] = timings
    run["complete"] = True
    run["warnings"] = session.warnings
    with _held_interrupt():
        _write_json(out / RUN_JSON, run)
    if not quiet:
        _print_summary(described, run, out)
    return 0


def _compress(sample, stop: dict, derived: dict, out: Path, every: int, quiet: bool) -> str:
    """Run `Sample.compress` to `stop`; returns what stopped it."""
    remaining = None if stop["increments"] is None else stop["increments"] - sample.n_increments
    show = not quiet and sys.stderr.isatty()
    bar = _bar(show, sample, stop)

    def after_increment(s) -> None:
        n = s.n_increments
        if every and n % every == 0:
            _save(s, out)
        if bar is not None:
            if stop["until_triangles"]:
                bar.update(min(s.n_in_sample, bar.total) - bar.n)
            else:
                bar.update(1)
            bar.set_postfix(stress=f"{s.stress:.4g}", triangles=s.n_in_sample)

    callback = after_increment if (every or bar is not None) else None
    rules = {
        "until_triangles": stop["until_triangles"],
        "until_stress": stop["until_stress"],
        "max_triangles": stop["max_triangles"],
        "callback": callback,
    }
    try:
        target = stop.get("until_void_ratio")
        if target is None:
            return sample.compress(increments=remaining, **rules).stopped_by
        # Sample.compress has no rule on the void ratio, so the run goes one increment per
        # call and looks at eq. (10) after each. A compression in pieces is bit-identical to
        # one in a single call (the random stream and the stress grid carry over).
        while True:
            if remaining is not None and remaining <= 0:
                return "increments"
            h = sample.compress(increments=1, **rules)
            if h.stopped_by != "increments":
                return h.stopped_by
            if remaining is not None:
                remaining -= 1
            if h._void_ratio(derived["k"], derived["e0"])[-1] <= target:
                return "until_void_ratio"
    finally:
        if bar is not None:
            bar.close()


def _reached(sample, stop: dict, derived: dict, extended: bool) -> str | None:
    """The rule `sample` already meets (a run interrupted after its last increment, say while
    its figures were drawn), or None. Such a run is not compressed again: even a call that
    makes no increment could, at a memory cap, draw random numbers."""
    if sample.n_increments == 0:
        return None
    h = sample.history
    if stop["until_triangles"] is not None and sample.n_in_sample >= stop["until_triangles"]:
        return "until_triangles"
    if stop["until_stress"] is not None and sample.next_stress > stop["until_stress"]:
        return "until_stress"
    if stop["increments"] is not None and sample.n_increments >= stop["increments"]:
        return "increments"
    target = stop.get("until_void_ratio")
    if target is not None and h._void_ratio(derived["k"], derived["e0"])[-1] <= target:
        return "until_void_ratio"
    if h.stopped_by == "max_triangles" and not extended:
        return "max_triangles"
    return None


def _bar(show: bool, sample, stop: dict):
    if not show:
        return None
    from tqdm import tqdm

    if stop["until_triangles"]:
        return tqdm(
            total=stop["until_triangles"],
            initial=min(sample.n_in_sample, stop["until_triangles"]),
            unit="tri",
            unit_scale=True,
            desc="compressing",
        )
    return tqdm(total=stop["increments"], initial=sample.n_increments, unit="incr")


# -- checks made before anything is written --------------------------------------------------
def _real(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CliError(f"{name} must be a number, got {value!r}")
    return float(value)


def _check_derived(d: dict) -> None:
    k, e0 = _real("--k", d["k"]), _real("--e0", d["e0"])
    if not (math.isfinite(k) and k >= 0):
        raise CliError(f"--k must be a finite number >= 0, got {d['k']}")
    if not math.isfinite(e0):
        raise CliError(f"--e0 must be finite, got {d['e0']}")


def _check_stopping(sample, stop: dict, derived: dict) -> None:
    """Refuse a stopping rule that the run could never meet, or that it meets before its
    first increment (which would write a run of nothing)."""
    from .sample import MAX_TRIANGLES

    n = sample.n_in_sample
    done = sample.n_increments
    ut, us, inc = stop["until_triangles"], stop["until_stress"], stop["increments"]
    cap, uv = stop["max_triangles"], stop.get("until_void_ratio")
    have = f"the sample {'already has' if done else 'starts with'} {n} triangles"
    if ut is not None:
        if not 0 < ut <= MAX_TRIANGLES:
            raise CliError(f"--until-triangles must be in [1, {MAX_TRIANGLES}], got {ut}")
        if ut <= n:
            raise CliError(f"--until-triangles {ut} is already met: {have}")
    if us is not None:
        if not (math.isfinite(us) and us > 0):
            raise CliError(f"--until-stress must be a finite stress > 0, got {us}")
        nxt = sample.next_stress
        if us < nxt:
            which = "next" if done else "first"
            raise CliError(
                f"--until-stress {us:g} is below the {which} stress, {nxt:.6g} (unit: sigma0): "
                "the run would make no increment"
            )
    if inc is not None:
        if inc < 1:
            raise CliError(f"--increments must be at least 1, got {inc}")
        if inc <= done:
            raise CliError(
                f"--increments {inc} is already met: the run has made {done} (the count is "
                "from its start)"
            )
    if cap is not None:
        if not 0 < cap <= MAX_TRIANGLES:
            raise CliError(f"--max-triangles must be in [1, {MAX_TRIANGLES}], got {cap}")
        if cap <= n:
            raise CliError(f"--max-triangles {cap} leaves no room to fracture: {have}")
        if ut is not None and cap < ut:
            raise CliError(
                f"--max-triangles {cap} is below --until-triangles {ut}: the run could never "
                "reach its target"
            )
    if uv is not None:
        if not math.isfinite(uv):
            raise CliError(f"--until-void-ratio must be finite, got {uv}")
        if derived["k"] == 0:
            raise CliError(
                "--until-void-ratio needs --k > 0: with K = 0 the void ratio never falls"
            )
        h = sample.history
        e_now = h._void_start(derived["e0"]) if done == 0 else h._void_ratio(**derived)[-1]
        if uv >= e_now:
            raise CliError(
                f"--until-void-ratio {uv:g} is already met: the void ratio is {e_now:.4g}"
            )


# -- the folder ------------------------------------------------------------------------------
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
        return json.loads((out / RUN_JSON).read_text()).get("complete") is True
    except (OSError, ValueError, AttributeError):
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
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    hit: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: hit.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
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


def _read_run(out: Path) -> dict:
    path = out / RUN_JSON
    try:
        run = json.loads(path.read_text())
    except FileNotFoundError:
        raise CliError(f"{out} holds no {RUN_JSON}: not the output folder of a run") from None
    except OSError as e:
        raise CliError(f"cannot read {path}: {e.strerror or e}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise CliError(f"{path} is not valid JSON: {e}") from None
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
    _check_derived(derived)
    return run


def _check_recorded_ranges(path: Path, run: dict) -> None:
    """The ranges of what `resume` acts on, checked before it compresses or writes anything:
    the stopping rules (as `_check_stopping` bounds them on the command line), the checkpoint
    interval, the wall time it adds to, and the record of the end it reports."""
    from .sample import MAX_TRIANGLES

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


# -- the outputs -----------------------------------------------------------------------------
def _final(sample, history, derived: dict, stopped_by: str) -> dict:
    n = len(history)
    e = history.void_ratio(initial=True, **derived)
    end = history.void_ratio_exhausted(**derived)
    fit = history.fractal_dimension()
    return {
        "n_triangles": sample.n_in_sample,
        "n_elements": sample.n_elements,
        "increments": n,
        "passes": int(history.passes.sum()),
        "stopped_by": stopped_by,
        "stress": float(history.stress[-1]) if n else None,
        "counts_by_size_order": _final_counts(sample, history),
        "fractal_dimension": {
            "is_fractal": fit.is_fractal,
            "reason": fit.reason,
            "dimension": fit.dimension if fit.is_fractal else None,
            "r_min": fit.r_min,
            "r_max": fit.r_max,
            "points": fit.points,
            "populated": fit.populated,
            "r2": fit.r2 if math.isfinite(fit.r2) else None,
            "text": str(fit),
        },
        "uniformity_coefficient": float(history.uniformity_coefficient(initial=True)[-1]),
        "void_ratio": float(e[-1]),
        "void_ratio_below_zero": None
        if end is None
        else {
            "increment": end + 1,
            "stress": float(history.stress[end]),
            "void_ratio": float(e[end + 1]),
        },
        "increments_at_max_passes": int(history.hit_max_passes.sum()),
    }


def _final_counts(sample, history) -> list[int]:
    """Triangles per size order at the end, from the history (its cost does not grow with the
    triangles) when it has increments, else from the sample (before any, the grid)."""
    counts = history.counts(-1) if len(history) else sample.counts_by_order()
    last = int(np.flatnonzero(counts)[-1]) + 1 if counts.any() else 1
    return [int(v) for v in counts[:last]]


def _print_summary(described: str, run: dict, out: Path) -> None:
    f = run["final"]
    stress = "-" if f["stress"] is None else f"{f['stress']:.4g}"
    end = f["void_ratio_below_zero"]
    past = (
        "" if end is None else f" (below 0 from stress {end['stress']:.4g}: eq. (10) past its end)"
    )
    t = run.get("timings", {})
    rest = sum(v for k, v in t.items() if k != "compression_s")
    stages = ", ".join(
        f"{k.removesuffix('_s').replace('_', ' ')} {v:.2f} s"
        for k, v in t.items()
        if k != "compression_s"
    )
    print(
        f"{described}\nstopped by {f['stopped_by']} at stress {stress}: "
        f"{f['n_triangles']:,} triangles after {f['increments']:,} increments "
        f"({f['passes']:,} passes) in {run['wall_time_s']:.2f} s of compression\n"
        f"outputs written in {rest:.2f} s ({stages})\n"
        f"fractal dimension: {f['fractal_dimension']['text']}\n"
        f"U_c = {f['uniformity_coefficient']:.3g}, void ratio e = {f['void_ratio']:.4g}{past}\n"
        f"results in {out}/"
    )


def _write_json(path: Path, data: dict) -> None:
    # allow_nan=False: a NaN would make the file invalid JSON; none is meant to get there.
    text = json.dumps(data, indent=2, allow_nan=False) + "\n"
    with _atomic(path) as fh:
        fh.write(text.encode())


def _write_history(history, out: Path, k: float, e0: float) -> None:
    """history.csv: row 0 the initial sample (stress 0: no load yet), then one row per
    increment; history.npz: the raw record (one row per increment). Columns and keys are
    listed in docs/outputs.md."""
    n = len(history)
    splits = np.vstack([np.zeros((1, history.splits.shape[1]), np.int64), history.splits])
    cols = {
        "increment": np.arange(0, n + 1),
        "stress": np.concatenate([[0.0], history.stress]),
        "n_triangles": np.concatenate([[history.initial_counts.sum()], history.n_triangles]),
        "passes": np.concatenate([[0], history.passes]),
        "fractured": splits.sum(axis=1),
        "hit_max_passes": np.concatenate([[0], history.hit_max_passes.astype(int)]),
        "void_ratio": history.void_ratio(k=k, e0=e0, initial=True),
        "uniformity_coefficient": history.uniformity_coefficient(initial=True),
        "d10_over_d0": history.dxx(10.0, initial=True) / history.d0,
        "d60_over_d0": history.dxx(60.0, initial=True) / history.d0,
    }
    for r in range(splits.shape[1]):
        cols[f"splits_r{r}"] = splits[:, r]
    lines = [",".join(cols)]
    lines += [",".join(_fmt(v) for v in row) for row in zip(*cols.values(), strict=False)]
    with _atomic(out / "history.csv") as fh:
        fh.write(("\n".join(lines) + "\n").encode())
    with _atomic(out / "history.npz") as fh:
        history.save(fh, k=k, e0=e0)


def _fmt(v) -> str:
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return str(int(v))


def _figure12_source(sample, figures: dict):
    """What Figure 12 is drawn from: the sample itself up to `plot.VECTOR_LIMIT` triangles (a
    drawing of every triangle), above it a `plot.Picture` of it (no arrays kept), or None
    when Figure 12 is not asked for."""
    from . import plot  # (numpy only: plot imports matplotlib inside its functions)

    if "12" not in figures["names"] or not sample.n_increments:
        return None
    if getattr(sample, "dimension", 2) == 3:
        return sample  # drawn as sections (fractalcrush.sections), whatever its size
    if sample.n_in_sample <= plot.VECTOR_LIMIT:
        return sample
    ext = figures["format"]
    dpi = figures["dpi"] or DEFAULT_DPI["12"]
    if ext != "png":
        print(
            f"fractalcrush: note: figure12.{ext} shows {sample.n_in_sample:,} "
            f"triangles as an embedded picture ({dpi} dpi); it is drawn as vectors "
            f"up to {plot.VECTOR_LIMIT:,} triangles",
            file=sys.stderr,
        )
    # One picture pixel per printed pixel of the axes (about 5.6 inches wide).
    return plot.Picture.of(sample, pixels=max(200, round(5.6 * dpi)))


def _import_matplotlib() -> None:
    """Import what drawing a figure needs (matplotlib with its Agg canvas, the figure and the
    ticker), so that a forked figure child inherits it rather than importing it again."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.backends.backend_agg
    import matplotlib.figure
    import matplotlib.ticker  # noqa: F401


def _preload_matplotlib() -> threading.Thread:
    """A thread importing matplotlib (`_import_matplotlib`) meanwhile. A failed import is
    left to the drawing, which imports again and reports the failure where it is met."""

    def target() -> None:
        with contextlib.suppress(BaseException):
            _import_matplotlib()

    thread = threading.Thread(target=target, name="fractalcrush-import-matplotlib", daemon=True)
    # The compression takes the GIL back after every increment (to record it): at the
    # default switch interval (5 ms) each increment would wait that long for the import.
    thread.switch_interval = sys.getswitchinterval()  # type: ignore[attr-defined]
    sys.setswitchinterval(_PRELOAD_SWITCH_INTERVAL_S)
    thread.start()
    return thread


#: The interpreter's switch interval (s) while matplotlib is imported beside the compression.
_PRELOAD_SWITCH_INTERVAL_S = 0.0002

#: Longest wait, in seconds, for a joined thread to leave the operating system's list of the
#: process's threads (Python's join returns just before the thread's last C-level steps):
#: until then the figure child is not forked (see `_fork`).
_THREAD_EXIT_WAIT_S = 0.5


def _end_preload(thread: threading.Thread | None) -> None:
    """Wait for the import thread to end, and to be gone from the process's threads."""
    if thread is None:
        return
    thread.join()
    sys.setswitchinterval(thread.switch_interval)  # type: ignore[attr-defined]
    deadline = time.monotonic() + _THREAD_EXIT_WAIT_S
    while _THREADS_AT_IMPORT is not None and time.monotonic() < deadline:
        threads = _os_threads()
        if threads is None or threads <= _THREADS_AT_IMPORT:
            return
        time.sleep(0.001)


def _write_figures(drawn, history, out: Path, figures: dict, k: float, e0: float) -> None:
    """Figures 12 (of `drawn`: a small sample or a `plot.Picture`) and 13 (of the history).
    matplotlib is imported here (or by `_preload_matplotlib` meanwhile), and only when a
    figure is drawn. The drawing is shared with forked copies of this process, one per part
    after the first: Figure 12, and Figure 13 in PNG as its two halves (`plot.FIGURE13_HALVES`,
    each about as long to draw as Figure 12), so that a machine's two cores share the three;
    in PDF or SVG Figure 13 is one part. The copies hand back their bytes (a half: its piece
    of the PNG), and this process writes every file, in order. Where no copy can be forked
    every figure is drawn here, whole."""
    if not len(history):
        return
    _import_matplotlib()  # (before the fork: the child inherits it)
    from . import plot

    ext = figures["format"]

    def draw(part: str, fh) -> None:
        name, _, half = part.partition(":")
        dpi = figures["dpi"] or DEFAULT_DPI[name]
        source = drawn if name == "12" else history
        if name == "12" and getattr(source, "dimension", 2) == 3:
            from . import sections

            return sections.write_figure12(source, fh, fmt=ext, dpi=dpi)
        kw = {"half": int(half)} if half else {}
        plot._write_figure(name, source, fh, fmt=ext, dpi=dpi, k=k, e0=e0, **kw)

    names = list(figures["names"])
    halves = ext == "png" and "13" in names
    parts = [n for n in names if n != "13" or not halves] + (["13:0", "13:1"] if halves else [])
    children: dict[str, tuple] = {}
    try:
        for part in parts[1:]:
            child = _fork(draw, part)
            if child is None:
                break
            children[part] = child
        split = halves and bool(children)
        if not split:
            parts = names  # all here: Figure 13 whole, not drawn twice over in halves
        rows = {}
        for part in parts:
            if part in children:
                continue
            if ":" in part:
                buf = io.BytesIO()
                draw(part, buf)
                rows[part] = buf.getvalue()
            else:
                with _atomic(out / f"figure{part}.{ext}") as fh:
                    draw(part, fh)
        for part in list(children):
            data = _join(children[part])
            del children[part]
            if ":" in part:
                rows[part] = data
            else:
                with _atomic(out / f"figure{part}.{ext}") as fh:
                    fh.write(data)
    finally:
        for child in children.values():
            _stop(child)
    if split:
        with _atomic(out / f"figure13.{ext}") as fh:
            if rows["13:0"] and rows["13:1"]:
                pieces = [rows["13:0"], rows["13:1"]]
                fh.write(plot._figure13_png(pieces, figures["dpi"] or DEFAULT_DPI["13"]))
            else:  # something of one half crossed into the other: drawn whole, here
                draw("13", fh)


def _os_threads() -> frozenset[str] | None:
    """The ids of this process's threads as the operating system knows them (Linux:
    ``/proc/self/task``), native ones included (a thread pool of a compiled library, which
    `threading` does not see); None where that cannot be known."""
    try:
        return frozenset(os.listdir("/proc/self/task"))
    except OSError:
        return None


#: The threads of the process when this module was first imported, before it did anything:
#: the interpreter's and those its imports start (numpy's BLAS pool, which OpenBLAS stops
#: itself across a fork). The engine ends its own threads before it returns (a load's walk).
_THREADS_AT_IMPORT = _os_threads()


def _fork(draw, name: str):
    """``(pid, pipe, name)`` of a child process drawing figure `name` into memory, or None
    where forking is not safe: no fork, or threads that might hold a lock, Python's or native
    (an OS thread that was not there when this module was imported), or no way to know. The child
    sends ``b"+"`` and the file's bytes, ``b"!"`` if it was interrupted, or ``b"-"`` and its
    failure as one line."""
    threads = _os_threads()
    if (
        not hasattr(os, "fork")
        or threading.active_count() > 1
        or threads is None
        or _THREADS_AT_IMPORT is None
        or not threads <= _THREADS_AT_IMPORT
    ):
        return None
    read, send = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: draw, send, and leave without running the parent's clean-up
        os.close(read)
        status = 0
        try:
            buf = io.BytesIO()
            draw(name, buf)
            message = b"+" + buf.getvalue()
        except KeyboardInterrupt:  # (Ctrl-C reaches both; a SIGINT to this one alone too)
            status, message = 1, b"!"
        except BaseException as e:  # noqa: BLE001  (every failure is reported, as one line)
            status = 1
            message = b"-" + (" ".join(str(e).split()) or type(e).__name__).encode()
        with contextlib.suppress(OSError), os.fdopen(send, "wb") as fh:
            fh.write(message)
        os._exit(status)
    os.close(send)
    return pid, read, name


def _join(child) -> bytes:
    """The bytes of the child's figure, once it has ended; its failure as a CliError."""
    pid, read, name = child
    with os.fdopen(read, "rb") as fh:
        message = fh.read()
    _, status = os.waitpid(pid, 0)
    if message == b"!":
        raise KeyboardInterrupt
    if os.waitstatus_to_exitcode(status) != 0 or not message.startswith(b"+"):
        said = message[1:].decode(errors="replace")
        raise CliError(said or f"drawing Figure {name.partition(':')[0]} failed (status {status})")
    return message[1:]


def _stop(child) -> None:
    """End a drawing child when this process fails or is interrupted first."""
    pid, read, _ = child
    with contextlib.suppress(OSError):
        os.kill(pid, signal.SIGTERM)
    with contextlib.suppress(OSError):
        os.close(read)
    with contextlib.suppress(OSError):
        os.waitpid(pid, 0)
