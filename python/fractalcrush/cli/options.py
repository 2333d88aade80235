"""The command line's options: the parser of every command, the scene file's options and
materials applied over them, and the parsers of grids, counts, figure lists and dpi."""

from __future__ import annotations

import argparse
import difflib
import math
import re
from pathlib import Path

from ._common import EXIT_USAGE, FIGURES, FORMATS, STOPPING, CliError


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
_NOT_IN_SCENES = {"command", "scene", "out", "force", "quiet", "no_figures", "help"}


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

    from .._files import read_text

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
        known = sorted({*actions, *_SCENE_ONLY})
        # A typo of a key ("unitl_triangles") is named with the key it most resembles.
        near = {
            k: difflib.get_close_matches(k.replace("-", "_"), known, n=1, cutoff=0.7)
            for k in unknown
        }
        said = [f"{k} (did you mean {near[k][0]}?)" if near[k] else k for k in unknown]
        raise CliError(
            f"the scene {path} sets {', '.join(said)}, which are not options of run "
            f"(known: {', '.join(known)})"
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
    integers = isinstance(value, list) and all(
        isinstance(v, int) and not isinstance(v, bool) for v in value
    )
    if action.dest == "grid":
        if isinstance(value, str):
            return _grid(value)
        if integers and len(value) in (2, 3):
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
        if integers:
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
    named = sorted(k for k in keys if _names(text, k))
    if getattr(args, "scene_materials", False) and "(initial triangle" in text:
        named.append("[materials]")  # the engine names the initial triangle, not the table
    if args.scene is None or not named:
        return error if isinstance(error, CliError) else CliError(text)
    return CliError(f"the scene {args.scene}, key {', '.join(named)}: {text}")


def _names(text: str, key: str) -> bool:
    """Whether `text` names the parameter `key`: as ``key must``, ``key=`` or its option
    ``--key-name``, not as a letter of another word (a scene's ``a`` is not the "a" of "a
    finite number")."""
    flag = re.escape("--" + key.replace("_", "-"))
    return (
        re.search(rf"(?<![\w-])(?:{re.escape(key)}(?= must|=)|{flag}(?![\w-]))", text) is not None
    )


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
    args.scene_materials = True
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
        default="5x5",  # (argparse reads a default string with `type`: (5, 5))
        help="squares along x and y, IxJ, each side in [1, 4096]; or IxJxK, a block of cubes "
        "along x, y and z, each side in [1, 256] (the model in 3-D: tetrahedra, Figure 12 as "
        "sections)",
    )
    g.add_argument("--m", type=float, default=5.0, help="Weibull modulus m, in (0, 1000]")
    g.add_argument("--a", type=float, default=4.0, help="co-ordination exponent a, in [0, 100]")
    g.add_argument(
        "--sigma0",
        type=float,
        default=1.0,
        help="tensile strength of the initial triangles, in [1e-300, 1e300]; every stress is "
        "in its unit",
    )
    g.add_argument(
        "--seed", type=int, default=0, help="seed of the random number generator, in [0, 2^64 - 1]"
    )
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
        help="survival probability of an initial triangle at the first stress, in (0, 1) "
        "(default: 0.98)",
    )
    g.add_argument(
        "--factor",
        type=float,
        default=None,
        help="stress ratio per increment, in (1, 100] (default: 1.01)",
    )
    g.add_argument(
        "--tolerance",
        type=float,
        default=None,
        help="passes repeat until fewer than this fraction of triangles fracture, in [0, 1] "
        "(0: none) (default: 0.02)",
    )
    g.add_argument(
        "--max-passes", type=int, default=10_000, help="cap on passes per increment, at least 1"
    )
    g.add_argument(
        "--snapshot-every",
        type=int,
        default=35,
        help="increments between size distributions, at least 1",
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
    from .animate import add_parser as add_animate_parser

    add_animate_parser(sub, _Help)
    from .export import add_parser as add_export_parser

    add_export_parser(sub)
    from .calibrate import add_parser as add_calibrate_parser

    add_calibrate_parser(sub)
    # (so that a bare `fractalcrush` names the commands, not the destination "command")
    sub.metavar = "{" + ",".join(sub.choices) + "}"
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


def _figure_choice(args: argparse.Namespace) -> dict:
    """The figures asked for: names, format and dpi (not given: both figures, png)."""
    names = FIGURES if args.figures is None else args.figures
    return {"names": names, "format": args.format or "png", "dpi": args.dpi}


def _stopping_from(args: argparse.Namespace) -> dict:
    return {k: getattr(args, k) for k in STOPPING}
