"""Command line of fractalcrush.

    fractalcrush run [options]      run a scene (default: the paper's) and write its results
    fractalcrush resume DIR         continue a run from its checkpoint
    fractalcrush sweep STUDY.toml   a parameter study (fractalcrush.sweep; see its module)

`run` writes into ``--out`` (default ``./fractalcrush-out``): ``figure12.png`` (pattern of
fractured triangles), ``figure13.png`` (the seven panels of the paper's Figure 13),
``history.csv`` and ``history.npz`` (one row per stress increment), ``run.json`` (every
parameter, the seed, the package version, the wall time, the final counts) and
``checkpoint.fcs`` (the whole sample, for `resume`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
CHECKPOINT = "checkpoint.fcs"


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


def _grid(text: str) -> tuple[int, int]:
    try:
        i, j = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"grid must look like 5x5, got {text!r}") from None
    return i, j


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
    g = run.add_argument_group("model (eq. (1): Ps = exp(-(d/d0)^2 (s/s0)^m / (C-2)^a))")
    g.add_argument(
        "--grid",
        type=_grid,
        default=(5, 5),
        help="squares along x and y, IxJ, each side in [1, 4096]",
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
    g = run.add_argument_group("stopping (default: --until-triangles 130000)")
    g.add_argument("--until-triangles", type=int, help="stop once the sample has this many")
    g.add_argument(
        "--until-stress", type=float, help="stop before exceeding this stress (unit: sigma0)"
    )
    g.add_argument("--increments", type=int, help="stop after this many increments")
    g.add_argument(
        "--max-triangles",
        type=int,
        help="memory cap: stop, sample intact, before a pass would exceed it "
        "(default: max(2 x until-triangles, 10^6))",
    )
    g = run.add_argument_group("derived quantities (eq. (10))")
    g.add_argument(
        "--k", type=float, default=None, help="K of eq. (10), unit: sigma0 (default: 0.0005)"
    )
    g.add_argument("--e0", type=float, default=None, help="initial void ratio e0 (default: 0.7)")
    g = run.add_argument_group("output")
    g.add_argument("--out", type=Path, default=Path("fractalcrush-out"), help="output folder")
    g.add_argument(
        "--checkpoint-every",
        type=int,
        default=0,
        help="save the sample every N increments (0: only at the end and on Ctrl-C)",
    )
    g.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    g.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    res = sub.add_parser("resume", help="continue a run from DIR/checkpoint.fcs")
    res.add_argument("dir", type=Path, help="the --out folder of an earlier run")
    res.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    res.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    from .sweep import add_parser as add_sweep_parser

    add_sweep_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "run":
            return _run(args)
        if args.command == "sweep":
            from .sweep import _main as sweep_main

            return sweep_main(args)
        return _resume(args)
    except (ValueError, TypeError, OverflowError, OSError, MemoryError, RuntimeError) as e:
        print(f"fractalcrush: error: {e}", file=sys.stderr)
        return EXIT_USAGE if isinstance(e, (ValueError, TypeError)) else 1


def _run(args: argparse.Namespace) -> int:
    from . import __version__
    from .history import DEFAULT_E0, DEFAULT_K
    from .sample import PRESETS, Sample

    if args.until_triangles is None and args.until_stress is None and args.increments is None:
        args.until_triangles = 130_000
    if args.checkpoint_every < 0:
        raise ValueError(f"--checkpoint-every must be >= 0, got {args.checkpoint_every}")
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
    sample = Sample(
        grid=args.grid,
        m=args.m,
        a=args.a,
        seed=args.seed,
        sigma0=args.sigma0,
        max_passes=args.max_passes,
        snapshot_every=args.snapshot_every,
        **settings,
    )
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    run = {
        "command": "fractalcrush run",
        "package_version": __version__,
        "preset": args.preset,
        "parameters": sample.parameters(),
        "seed": sample.seed,
        "stopping": {
            "until_triangles": args.until_triangles,
            "until_stress": args.until_stress,
            "increments": args.increments,
            "max_triangles": args.max_triangles,
        },
        "derived": {
            "k": DEFAULT_K if args.k is None else args.k,
            "e0": DEFAULT_E0 if args.e0 is None else args.e0,
        },
        "checkpoint_every": args.checkpoint_every,
        "wall_time_s": 0.0,
        "complete": False,
    }
    _check_derived(run["derived"])
    _write_json(out / "run.json", run)
    return _drive(sample, run, out, quiet=args.quiet, figures=not args.no_figures)


def _resume(args: argparse.Namespace) -> int:
    from .sample import Sample

    out: Path = args.dir
    try:
        run = json.loads((out / "run.json").read_text())
    except FileNotFoundError:
        raise ValueError(f"{out} holds no run.json: not the output folder of a run") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{out / 'run.json'} is not valid JSON: {e}") from None
    missing = [k for k in ("stopping", "checkpoint_every", "derived") if k not in run]
    if missing:
        raise ValueError(f"{out / 'run.json'} lacks {', '.join(missing)}: not a run's record")
    checkpoint = out / CHECKPOINT
    if not checkpoint.exists():
        raise ValueError(f"{out} holds no {CHECKPOINT}: the run saved no checkpoint")
    sample = Sample.load(checkpoint)
    return _drive(sample, run, out, quiet=args.quiet, figures=not args.no_figures)


def _drive(sample, run: dict, out: Path, *, quiet: bool, figures: bool) -> int:
    """Compress to the run's stopping rule, checkpointing as asked; write every output."""
    stop = run["stopping"]
    every = int(run["checkpoint_every"])
    done_before = sample.n_increments
    remaining = None if stop["increments"] is None else max(stop["increments"] - done_before, 0)
    show = not quiet and sys.stderr.isatty()
    bar = _bar(show, sample, stop)

    def after_increment(s) -> None:
        n = s.n_increments
        if every and n % every == 0:
            s.save(out / CHECKPOINT)
        if bar is not None:
            if stop["until_triangles"]:
                bar.update(min(s.n_in_sample, bar.total) - bar.n)
            else:
                bar.update(1)
            bar.set_postfix(stress=f"{s.stress:.4g}", triangles=s.n_in_sample)

    start = time.perf_counter()
    interrupted = False
    try:
        sample.compress(
            until_triangles=stop["until_triangles"],
            until_stress=stop["until_stress"],
            increments=remaining,
            max_triangles=stop["max_triangles"],
            callback=after_increment if (every or bar is not None) else None,
        )
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if bar is not None:
            bar.close()
    run["wall_time_s"] = float(run.get("wall_time_s", 0.0)) + time.perf_counter() - start
    sample.save(out / CHECKPOINT)
    history = sample.history
    run["complete"] = not interrupted
    run["final"] = _final(sample, history, run["derived"])
    if interrupted:
        _write_json(out / "run.json", run)
        print(
            f"fractalcrush: interrupted after {len(history)} increments; checkpoint saved. "
            f"Continue with: fractalcrush resume {out}",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    _write_history(history, out, **run["derived"])
    if figures and len(history):
        _write_figures(sample, history, out, **run["derived"])
    _write_json(out / "run.json", run)
    if not quiet:
        f = run["final"]
        print(
            f"{sample}\nstopped by {f['stopped_by']} at stress {f['stress']:.4g}: "
            f"{f['n_triangles']} triangles after {f['increments']} increments "
            f"({f['passes']} passes) in {run['wall_time_s']:.2f} s\n"
            f"fractal dimension {f['fractal_dimension']['text']}\n"
            f"U_c = {f['uniformity_coefficient']:.3g}, void ratio e = {f['void_ratio']:.4g}\n"
            f"results in {out}/"
        )
    return 0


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


def _check_derived(d: dict) -> None:
    if not (math.isfinite(d["k"]) and d["k"] >= 0):
        raise ValueError(f"--k must be a finite number >= 0, got {d['k']}")
    if not math.isfinite(d["e0"]):
        raise ValueError(f"--e0 must be finite, got {d['e0']}")


def _final(sample, history, derived: dict) -> dict:
    final = {
        "n_triangles": sample.n_in_sample,
        "n_elements": sample.n_elements,
        "increments": len(history),
        "passes": int(history.passes.sum()),
        "stopped_by": history.stopped_by,
        "stress": float(history.stress[-1]) if len(history) else None,
        "counts_by_size_order": [int(v) for v in sample.counts_by_order()],
        "fractal_dimension": None,
        "uniformity_coefficient": None,
        "void_ratio": None,
        "increments_at_max_passes": int(history.hit_max_passes.sum()),
    }
    if len(history):
        try:
            fit = history.fractal_dimension()
            final["fractal_dimension"] = {
                "dimension": fit.dimension,
                "r_min": fit.r_min,
                "r_max": fit.r_max,
                "r2": fit.r2,
                "text": str(fit),
            }
        except ValueError as e:  # too few size classes yet
            final["fractal_dimension"] = {"dimension": None, "text": str(e)}
        final["uniformity_coefficient"] = float(history.uniformity_coefficient()[-1])
        final["void_ratio"] = float(history.void_ratio(**derived)[-1])
    else:
        final["fractal_dimension"] = {"dimension": None, "text": "no increment was made"}
        final["uniformity_coefficient"] = 1.0
        final["void_ratio"] = derived["e0"]
    return final


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(tmp, path)


def _write_history(history, out: Path, k: float, e0: float) -> None:
    e = history.void_ratio(k=k, e0=e0)
    uc = history.uniformity_coefficient()
    d10 = history.dxx(10.0) / history.d0 if len(history) else np.zeros(0)
    d60 = history.dxx(60.0) / history.d0 if len(history) else np.zeros(0)
    fractured = history.splits.sum(axis=1)
    cols = {
        "increment": np.arange(1, len(history) + 1),
        "stress": history.stress,
        "n_triangles": history.n_triangles,
        "passes": history.passes,
        "fractured": fractured,
        "hit_max_passes": history.hit_max_passes.astype(int),
        "void_ratio": e,
        "uniformity_coefficient": uc,
        "d10_over_d0": d10,
        "d60_over_d0": d60,
    }
    for r in range(history.splits.shape[1]):
        cols[f"splits_r{r}"] = history.splits[:, r]
    names = list(cols)
    with open(out / "history.csv", "w") as fh:
        fh.write(",".join(names) + "\n")
        for row in zip(*cols.values()):
            fh.write(",".join(_fmt(v) for v in row) + "\n")
    np.savez_compressed(
        out / "history.npz",
        stress=history.stress,
        n_triangles=history.n_triangles,
        passes=history.passes,
        splits=history.splits,
        hit_max_passes=history.hit_max_passes,
        initial_counts=history.initial_counts,
        d0=history.d0,
        snapshot_increments=history.snapshot_increments,
        snapshots=history.snapshots,
        void_ratio=e,
        uniformity_coefficient=uc,
        k=k,
        e0=e0,
    )


def _fmt(v) -> str:
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return str(int(v))


def _write_figures(sample, history, out: Path, k: float, e0: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import plot

    fig = plot.figure12(sample)
    fig.savefig(out / "figure12.png", dpi=150)
    plt.close(fig)
    fig = plot.figure13(history, k=k, e0=e0)
    fig.savefig(out / "figure13.png", dpi=120)
    plt.close(fig)
