"""``fractalcrush run``: the scene checked before anything is written, the compression (one
`Sample.compress` to the run's stopping rules, with checkpoints and progress in its callback),
then the history, ``run.json``, the summary and the figures."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from .._files import FolderLock
from ._common import (
    DEFAULT_UNTIL_TRIANGLES,
    EXIT_INTERRUPTED,
    RUN_JSON,
    STOPPING,
    CliError,
    _atomic,
    _check_derived,
    _claim,
    _fmt,
    _held_interrupt,
    _make_folder,
    _remove_stale,
    _save,
    _Session,
    _write_json,
)
from .figures import _check_figures, _figure12_source, _write_figures
from .options import _figure_choice, _in_scene, _scene_materials, _stopping_from


def _run(args: argparse.Namespace, session: _Session, scene: dict | None = None) -> int:
    from .._core import __version__
    from ..history import DEFAULT_E0, default_k
    from ..sample import PRESETS, Sample

    stop = _stopping_from(args)
    if all(stop[k] is None for k in STOPPING if k != "max_triangles"):
        stop["until_triangles"] = DEFAULT_UNTIL_TRIANGLES
    if args.checkpoint_every < 0:
        raise CliError(f"--checkpoint-every must be >= 0, got {args.checkpoint_every}")
    stepping = ("initial_survival", "factor", "tolerance", "sampler", "strength", "stepping")
    chosen = {k: getattr(args, k) for k in stepping if getattr(args, k) is not None}
    settings = {**(PRESETS[args.preset] if args.preset else {}), **chosen}
    model = {"m": args.m, "a": args.a, "sigma0": args.sigma0}
    if scene is not None:
        model.update(_scene_materials(args.scene, scene, args))
    derived = {
        "k": default_k(len(args.grid)) if args.k is None else args.k,
        "e0": DEFAULT_E0 if args.e0 is None else args.e0,
    }
    figures = _figure_choice(args)
    _check_figures(figures, len(args.grid))  # (a --dpi too large: refused before the work)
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
        return _drive(held, run, out, session, quiet=args.quiet, figures=figures)


def _drive(
    held: list,
    run: dict,
    out: Path,
    session: _Session,
    *,
    quiet: bool,
    figures: dict,
    extended: bool = False,
) -> int:
    """Compress the sample (`held`, a list holding only it) to the run's stopping rule,
    checkpointing as asked; write every output. The time of each stage goes into run.json
    (``timings``) and the summary. A sample drawn as a picture is released (taken out of
    `held`) once it is saved and its picture taken, before matplotlib is imported: the figures
    then cost no memory on top of the sample's."""
    sample = held.pop()
    stop = run["stopping"]
    timings = {"compression_s": 0.0}
    derived = run["derived"]
    # A run the memory cap stopped is not compressed again unless extended: the engine would
    # try the refused pass again (drawing random numbers).
    capped = sample.n_increments > 0 and sample.history.stopped_by == "max_triangles"
    stopped_by = "max_triangles" if capped and not extended else None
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
        drawn = _figure12_source(sample, figures, run)
        del sample  # a picture, or a small sample still referred to by `drawn`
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
    """Run `Sample.compress` to the run's stopping rules (the engine's: a rule the run already
    meets, say after an interrupt in its last increment, stops it before any increment),
    checkpointing every `every` increments; returns what stopped it."""
    done = sample.n_increments  # (the run's --increments counts from its start)
    remaining = None if stop["increments"] is None else max(0, stop["increments"] - done)
    ut, bar = stop["until_triangles"], None
    if not quiet and sys.stderr.isatty():
        from tqdm import tqdm

        if ut:
            n = min(sample.n_in_sample, ut)
            bar = tqdm(total=ut, initial=n, unit="tri", unit_scale=True, desc="compressing")
        else:
            bar = tqdm(total=stop["increments"], initial=done, unit="incr")

    def after_increment(s) -> None:
        n = s.n_increments
        if every and n % every == 0:
            _save(s, out)
        if bar is not None:
            if ut:
                bar.update(min(s.n_in_sample, bar.total) - bar.n)
            else:
                bar.update(1)
            bar.set_postfix(stress=f"{s.stress:.4g}", triangles=s.n_in_sample)

    target = stop.get("until_void_ratio")
    try:
        return sample.compress(
            until_triangles=stop["until_triangles"],
            until_stress=stop["until_stress"],
            increments=remaining,
            max_triangles=stop["max_triangles"],
            callback=after_increment if (every or bar is not None) else None,
            # (eq. (10)'s K and e0 only for its rule: --k 0 is a run's choice otherwise)
            **({} if target is None else {"until_void_ratio": target, **derived}),
        ).stopped_by
    finally:
        if bar is not None:
            bar.close()


def _check_stopping(sample, stop: dict, derived: dict) -> None:
    """Refuse a stopping rule that the run could never meet, or that it meets before its
    first increment (which would write a run of nothing)."""
    from ..sample import MAX_TRIANGLES

    n = sample.n_in_sample
    done = sample.n_increments
    ut, us, inc = stop["until_triangles"], stop["until_stress"], stop["increments"]
    cap, uv = stop["max_triangles"], stop.get("until_void_ratio")
    grains = "tetrahedra" if sample.dimension == 3 else "triangles"
    have = f"the sample {'already has' if done else 'starts with'} {n} {grains}"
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


def _final(sample, history, derived: dict, stopped_by: str) -> dict:
    n = len(history)
    e = history.void_ratio(initial=True, **derived)
    end = history.void_ratio_exhausted(**derived)
    fit = history.fractal_dimension()
    # Triangles per size order at the end, from the history (its cost does not grow with the
    # triangles) when it has increments, else from the sample (before any, the grid).
    counts = history.counts(-1) if len(history) else sample.counts_by_order()
    last = int(np.flatnonzero(counts)[-1]) + 1 if counts.any() else 1
    return {
        "n_triangles": sample.n_in_sample,
        "n_elements": sample.n_elements,
        "increments": n,
        "passes": int(history.passes.sum()),
        "stopped_by": stopped_by,
        "stress": float(history.stress[-1]) if n else None,
        "counts_by_size_order": [int(v) for v in counts[:last]],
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


def _print_summary(described: str, run: dict, out: Path) -> None:
    f = run["final"]
    grains = "tetrahedra" if run.get("parameters", {}).get("dimension") == 3 else "triangles"
    stress = "-" if f["stress"] is None else f"{f['stress']:.4g}"
    end = f["void_ratio_below_zero"]
    past = (
        "" if end is None else f" (below 0 from stress {end['stress']:.4g}: eq. (10) past its end)"
    )
    t = run.get("timings", {})
    others = {k: v for k, v in t.items() if k != "compression_s"}
    rest = sum(others.values())
    stages = ", ".join(
        f"{k.removesuffix('_s').replace('_', ' ')} {v:.2f} s" for k, v in others.items()
    )
    print(
        f"{described}\nstopped by {f['stopped_by']} at stress {stress}: "
        f"{f['n_triangles']:,} {grains} after {f['increments']:,} increments "
        f"({f['passes']:,} passes) in {t.get('compression_s', 0.0):.2f} s of compression\n"
        f"outputs written in {rest:.2f} s ({stages})\n"
        f"fractal dimension: {f['fractal_dimension']['text']}\n"
        f"U_c = {f['uniformity_coefficient']:.3g}, void ratio e = {f['void_ratio']:.4g}{past}\n"
        f"results in {out}/"
    )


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
