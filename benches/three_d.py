"""The model in three dimensions against the 2-D model and against real crushed materials: the
fractal dimension of tetrahedra for the paper's m = 5, a = 4 and over a and m, that of planar
sections through them beside the 2-D model's, and how large a sample must be for D to settle.
The numbers of docs/three-d.md.

    python benches/three_d.py [--seeds 20] [--tetrahedra 200000] [--grid 5x5x5]
                              [--sweep-tetrahedra 50000] [--settle-to 1000000]
                              [--settle-seeds 5] [--json docs/three-d.json]
                              [--figure docs/three-d-sections.png]

Every run is the paper's formulation (paper strengths, the class sampler, walls) unless the
table says otherwise; D is `History.fractal_dimension`'s default fit and rule, the D of a
section `fractalcrush.sections.section_dimension` of the three orthogonal mid-planes. Prints
Markdown tables (mean ± sd over the seeds; "k/n fractal" when some fits are not).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from fractalcrush import Sample
from fractalcrush.history import DEFAULT_E0, DEFAULT_K
from fractalcrush.plot import figure12_sections
from fractalcrush.sections import sample_fit, section_dimension, slice_sample


def _grid(text: str) -> tuple[int, ...]:
    return tuple(int(x) for x in text.lower().split("x"))


def _stat(values: list[float]) -> str:
    if not values:
        return "–"
    if len(values) == 1:
        return f"{values[0]:.3f}"
    return f"{statistics.mean(values):.3f} ± {statistics.stdev(values):.3f}"


def _fractal(values: list, n: int) -> str:
    ds = [v for v in values if v is not None]
    tail = "" if len(ds) == n else f" ({len(ds)}/{n} fractal)"
    return _stat(ds) + tail


def _sections(s: Sample) -> list[float | None]:
    """D of the grains cut by the three mid-planes, over the sample's own fit range."""
    out: list[float | None] = []
    for axis in range(3):
        ff = section_dimension(slice_sample(s, axis), fit=sample_fit(s))
        out.append(ff.dimension if ff.is_fractal else None)
    return out


def _every_order(h) -> float | None:
    present = np.flatnonzero(h.counts(-1))
    ff = h.fractal_dimension(fit=(int(present[0]), int(present[-1])))
    return ff.dimension if ff.is_fractal else None


def _run(grid, seed, until, **kw) -> tuple[Sample, float]:
    s = Sample(grid=grid, seed=seed, **kw)
    t0 = time.perf_counter()
    s.compress(until_triangles=until)
    return s, time.perf_counter() - t0


def paper_scene(args, report) -> None:
    rows: dict[str, list] = {
        "D (3-D)": [],
        "D (3-D), every populated order": [],
        "D of sections": [],
        "D (2-D, 5 × 5, 130,000 triangles)": [],
        "D (2-D), every populated order": [],
    }
    extra = {"r2": [], "orders": [], "uc": [], "stress": [], "seconds": [], "n": []}
    for seed in range(args.seeds):
        s, dt = _run(args.grid, seed, args.tetrahedra)
        h = s.history
        ff = h.fractal_dimension()
        rows["D (3-D)"].append(ff.dimension if ff.is_fractal else None)
        rows["D of sections"].extend(_sections(s))
        extra["r2"].append(ff.r2)
        extra["orders"].append(f"{ff.r_min}..{ff.r_max}")
        extra["uc"].append(float(h.uniformity_coefficient()[-1]))
        extra["stress"].append(float(h.stress[-1]))
        extra["seconds"].append(dt)
        extra["n"].append(int(s.n_in_sample))
        rows["D (3-D), every populated order"].append(_every_order(h))
        h2 = Sample(seed=seed).compress(until_triangles=130_000)
        two = h2.fractal_dimension()
        rows["D (2-D, 5 × 5, 130,000 triangles)"].append(two.dimension if two.is_fractal else None)
        rows["D (2-D), every populated order"].append(_every_order(h2))
    grid = " × ".join(map(str, args.grid))
    print(f"\n### The paper's m = 5, a = 4 on {grid} cubes, {args.tetrahedra:,} tetrahedra\n")
    print(f"{args.seeds} seeds; sections: x, y and z mid-planes of each ({3 * args.seeds}).\n")
    print("| quantity | value |\n|---|---|")
    counts = {"D of sections": 3 * args.seeds}
    print(f"| tetrahedra per initial one | {args.tetrahedra / (6 * np.prod(args.grid)):.0f} |")
    for name, values in rows.items():
        print(f"| {name} | {_fractal(values, counts.get(name, args.seeds))} |")
    print(f"| R² of the 3-D fit | min {min(extra['r2']):.4f} |")
    print(f"| fit orders (seed 0) | {extra['orders'][0]} |")
    print(f"| U_c at the end | {_stat(extra['uc'])} |")
    print(f"| σ/σ0 at the end | {_stat(extra['stress'])} |")
    print(f"| seconds per compression | {_stat(extra['seconds'])} |")
    report["paper_scene"] = {
        "grid": list(args.grid),
        "tetrahedra": args.tetrahedra,
        **rows,
        **extra,
    }


def sweep(args, report) -> None:
    cases = [("a", a, {"m": 5.0, "a": a}) for a in (0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 10.0)]
    cases += [("m", m, {"m": m, "a": 4.0}) for m in (1.0, 2.0, 10.0, 20.0)]
    print(f"\n### Over a and m ({args.sweep_tetrahedra:,} tetrahedra, {args.seeds} seeds)\n")
    print("| m | a | D (3-D) | D of sections | reason when not fractal (seed 0) |")
    print("|---|---|---|---|---|")
    out = []
    for _, _, kw in cases:
        d3, ds, why = [], [], ""
        for seed in range(args.seeds):
            s, _ = _run(args.grid, seed, args.sweep_tetrahedra, **kw)
            ff = s.history.fractal_dimension()
            d3.append(ff.dimension if ff.is_fractal else None)
            if seed == 0 and not ff.is_fractal:
                why = ff.reason
            ds.extend(_sections(s))
        print(
            f"| {kw['m']:g} | {kw['a']:g} | {_fractal(d3, args.seeds)} | "
            f"{_fractal(ds, 3 * args.seeds)} | {why} |"
        )
        out.append({**kw, "D": d3, "D_sections": ds})
    report["sweep"] = out


def settle(args, report) -> None:
    per_initial = [3, 10, 30, 100, 300, 1000, 3000]
    grids = [(2, 2, 2), (3, 3, 3), args.grid, (8, 8, 8)]
    print(f"\n### How large a sample must be ({args.settle_seeds} seeds)\n")
    print(
        "D (3-D) when the sample first holds n tetrahedra per initial tetrahedron (one "
        f"compression per seed, up to {args.settle_to:,} tetrahedra).\n"
    )
    print("| grid | " + " | ".join(f"n = {n:,}" for n in per_initial) + " |")
    print("|---|" + "---|" * len(per_initial))
    out = {}
    for grid in grids:
        initial = 6 * int(np.prod(grid))
        marks = [n * initial for n in per_initial if n * initial <= args.settle_to]
        per_mark: list[list[float | None]] = [[] for _ in marks]
        for seed in range(args.settle_seeds if marks else 0):
            s, _ = _run(grid, seed, marks[-1])
            h = s.history
            for k, n in enumerate(marks):
                at = int(np.searchsorted(h.n_triangles, n))
                ff = h.fractal_dimension(min(at, len(h) - 1))
                per_mark[k].append(ff.dimension if ff.is_fractal else None)
        name = " × ".join(map(str, grid))
        cells = [_fractal(v, args.settle_seeds) for v in per_mark]
        cells += ["–"] * (len(per_initial) - len(cells))
        print(f"| {name} | " + " | ".join(cells) + " |")
        out[name] = per_mark
    report["settle"] = {"per_initial": per_initial, **out}


def void_ratio(args, report) -> None:
    """Eq. (8) in 3-D: the void ratio at the end for the default K and for K/10, the same
    grains as the 2-D default (docs/model.md), and where eq. (10) ends."""
    rows = []
    for k in (DEFAULT_K, DEFAULT_K / 10):
        e, end = [], []
        for seed in range(args.seeds):
            s, _ = _run(args.grid, seed, args.tetrahedra)
            h = s.history
            e.append(float(h._void_ratio(k, DEFAULT_E0)[-1]))
            at = h.void_ratio_exhausted(k)
            end.append(None if at is None else int(h.n_triangles[at]))
        rows.append({"k": k, "e": e, "below_zero_at": end})
    print(f"\n### Void ratio (eq. (8) in 3-D), {args.tetrahedra:,} tetrahedra\n")
    print("| K/σ0 | e at the end | tetrahedra when e < 0 |\n|---|---|---|")
    for row in rows:
        ends = [n for n in row["below_zero_at"] if n is not None]
        where = "never"
        if ends:
            spread = f" ± {statistics.stdev(ends):,.0f}" if len(ends) > 1 else ""
            where = f"{statistics.mean(ends):,.0f}{spread} ({len(ends)}/{args.seeds} seeds)"
        print(f"| {row['k']:g} | {_stat(row['e'])} | {where} |")
    report["void_ratio"] = rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--grid", type=_grid, default=(5, 5, 5))
    p.add_argument("--tetrahedra", type=int, default=200_000)
    p.add_argument("--sweep-tetrahedra", type=int, default=50_000)
    p.add_argument("--settle-to", type=int, default=1_000_000)
    p.add_argument("--settle-seeds", type=int, default=5)
    p.add_argument("--only", choices=["paper", "sweep", "settle", "void"], default=None)
    p.add_argument("--json", default=None, help="write every number to this file")
    p.add_argument("--figure", default=None, help="draw seed 0's sections to this file")
    args = p.parse_args()
    report: dict = {"seeds": args.seeds}
    t0 = time.perf_counter()
    if args.only in (None, "paper"):
        paper_scene(args, report)
    if args.only in (None, "sweep"):
        sweep(args, report)
    if args.only in (None, "settle"):
        settle(args, report)
    if args.only in (None, "void"):
        void_ratio(args, report)
    if args.figure:
        s, _ = _run(args.grid, 0, args.tetrahedra)
        figure12_sections(s).savefig(args.figure, dpi=110)
    print(f"\n({time.perf_counter() - t0:.0f} s in all)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=1)


if __name__ == "__main__":
    main()
