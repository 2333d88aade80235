"""The paper's next scenes, measured (docs/scenes.md): the wall effect its discussion worried
about (walls against wrap-around boundaries), explicit voids against the dense scene, a mélange
of two materials against each alone, and the speed-up of a = 0, where the engine keeps no
co-ordination.

    python benches/scenes.py --out docs            # 20 seeds, 130,000 triangles, 10^6 and 10^7
    python benches/scenes.py --quick    # 3 seeds, 5,000 triangles, 10^5, into fractalcrush-out/

Writes ``scenes.md`` (the tables), ``scenes.png`` (Figure 12 of one seed of each scene and
the size distributions) and ``melange.png`` (the mélange's Figure 12 and size distributions)
into the folder given by ``--out`` (``fractalcrush-out`` unless given), and prints the tables.

Definitions. A triangle "touches a side" when one of its edges lies on x = 0, x = W, y = 0 or
y = H (the same triangles on walls and on a torus). "Broken" initial triangles: those of the
initial grid split at least once; "fragments" per initial triangle: the triangles of the final
sample descended from it. Intervals are 95 % (Student's t over the seeds).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import time

import numpy as np

from fractalcrush import Sample, plot

WALL_HEADER = (
    "| boundary | initial triangles broken, on a side | … inside "
    "| fragments per initial triangle, on a side | … inside "
    "| mean C at the end, triangles on a side | … inside | D | U_c | final σ/σ0 |\n"
    "|---|---|---|---|---|---|---|---|---|---|"
)

#: Student's t, two-sided 95 %, by degrees of freedom (the seeds used here).
_T95 = {1: 12.706, 2: 4.303, 4: 2.776, 9: 2.262, 19: 2.093}


def _interval(values: list[float]) -> str:
    n = len(values)
    m = statistics.fmean(values)
    if n < 2:
        return f"{m:.3f}"
    t = _T95.get(n - 1, 2.0)
    half = t * statistics.stdev(values) / math.sqrt(n)
    return f"{m:.3f} ± {half:.3f}"


def _side_mask(s: Sample, triangles: np.ndarray) -> np.ndarray:
    """Which of `triangles` have an edge on a side of the sample."""
    v = s.vertices(triangles)
    i, j = s.grid
    w, h = i * s.d0, j * s.d0
    eps = 1e-9 * max(w, h)
    mask = np.zeros(len(triangles), dtype=bool)
    for k in range(3):
        p, q = v[:, k], v[:, (k + 1) % 3]
        for axis, line in ((0, 0.0), (0, w), (1, 0.0), (1, h)):
            mask |= (np.abs(p[:, axis] - line) < eps) & (np.abs(q[:, axis] - line) < eps)
    return mask


def _initial_ancestor(s: Sample, elements: np.ndarray) -> np.ndarray:
    """The initial-grid triangle each element descends from (itself for one)."""
    parents, orders = s.parents, s.size_orders
    out = elements.astype(np.int64)
    while True:
        deep = orders[out] > 0
        if not deep.any():
            return out
        out[deep] = parents[out[deep]]


def wall_effect(seeds: int, n: int) -> tuple[list[str], dict]:
    rows = []
    kept = {}
    for boundary in ("walls", "periodic"):
        stats: dict[str, list[float]] = {
            k: [] for k in ("broken_side", "broken_in", "frag_side", "frag_in")
        }
        stats |= {k: [] for k in ("c_side", "c_in", "D", "Uc", "sigma")}
        for seed in range(seeds):
            s = Sample(seed=seed, boundary=boundary)
            grid = s.leaves()
            grid_side = _side_mask(s, grid)
            h = s.compress(until_triangles=n)
            leaves = s.leaves()
            side = _side_mask(s, leaves)
            c = s.coordination[leaves].astype(float)
            stats["c_side"].append(float(c[side].mean()))
            stats["c_in"].append(float(c[~side].mean()))
            broken = s.flags[grid] == 0
            stats["broken_side"].append(float(broken[grid_side].mean()))
            stats["broken_in"].append(float(broken[~grid_side].mean()))
            roots = _initial_ancestor(s, leaves)
            counts = {int(g): 0 for g in grid}
            for r, k in zip(*np.unique(roots, return_counts=True), strict=True):
                counts[int(r)] = int(k)
            frag = np.array([counts[int(g)] for g in grid], dtype=float)
            stats["frag_side"].append(float(frag[grid_side].mean()))
            stats["frag_in"].append(float(frag[~grid_side].mean()))
            fit = h.fractal_dimension()
            stats["D"].append(fit.dimension)
            stats["Uc"].append(float(h.uniformity_coefficient()[-1]))
            stats["sigma"].append(float(h.stress[-1] / s.sigma0))
            if seed == 0:
                kept[boundary] = (s, h)
        rows.append(
            f"| {boundary} | {_interval(stats['broken_side'])} | {_interval(stats['broken_in'])} "
            f"| {_interval(stats['frag_side'])} | {_interval(stats['frag_in'])} "
            f"| {_interval(stats['c_side'])} | {_interval(stats['c_in'])} "
            f"| {_interval(stats['D'])} | {_interval(stats['Uc'])} | {_interval(stats['sigma'])} |"
        )
    return rows, kept


def voids(seeds: int, n: int) -> tuple[list[str], dict]:
    rows = []
    kept = {}
    for name in ("dense", "10 % voids"):
        ds, es, sig, es_grain = [], [], [], []
        for seed in range(seeds):
            holes = []
            if name != "dense":
                rng = np.random.default_rng(1000 + seed)
                holes = sorted(int(v) for v in rng.choice(50, size=5, replace=False))
            s = Sample(seed=seed, voids=holes)
            h = s.compress(until_triangles=n)
            ds.append(h.fractal_dimension().dimension)
            e = h.void_ratio()
            es.append(float(e[-1]))
            es_grain.append(float(e[-1] - h.void_area / (1 - h.void_area)))
            sig.append(float(h.stress[-1] / s.sigma0))
            if seed == 0:
                kept[name] = (s, h)
        rows.append(
            f"| {name} | {_interval(ds)} | {_interval(es)} | {_interval(es_grain)} "
            f"| {_interval(sig)} |"
        )
    return rows, kept


#: The mélange: a checkerboard of two materials, per square [x, y] (x from the left, y from the
#: base); the square at the bottom-left corner has the first.
CHECKER = np.indices((5, 5)).sum(axis=0) % 2
MATERIALS = {"A": {"m": 5.0, "a": 4.0}, "B": {"m": 10.0, "a": 1.0}}
MELANGE = {
    "m = 5, a = 4 alone": MATERIALS["A"],
    "m = 10, a = 1 alone": MATERIALS["B"],
    "checkerboard of both": {
        k: np.where(CHECKER, MATERIALS["B"][k], MATERIALS["A"][k]) for k in ("m", "a")
    },
}


def melange(seeds: int, n: int) -> tuple[list[str], dict]:
    """The checkerboard against each pure material: D, U_c and the final stress, and in the
    checkerboard the fragments per initial triangle of each material."""
    rows = []
    kept = {}
    for name, kw in MELANGE.items():
        ds, ucs, sig, frag = [], [], [], {0: [], 1: []}
        for seed in range(seeds):
            s = Sample(seed=seed, **kw)
            h = s.compress(until_triangles=n)
            fit = h.fractal_dimension()
            if fit.is_fractal:  # (a slope outside a fractal range means nothing)
                ds.append(fit.dimension)
            ucs.append(float(h.uniformity_coefficient()[-1]))
            sig.append(float(h.stress[-1] / s.initial_stress()))
            if len(s.materials) > 1:
                per_leaf = np.bincount(s.material[s.leaves()], minlength=2)
                per_initial = np.bincount(s.material_map, minlength=2)
                for k in (0, 1):  # 0: m = 5, a = 4; 1: m = 10, a = 1
                    index = [mat.m for mat in s.materials].index(MATERIALS["AB"[k]]["m"])
                    frag[k].append(float(per_leaf[index] / per_initial[index]))
            if seed == 0:
                kept[name] = (s, h)
        split = " | ".join(_interval(frag[k]) if frag[k] else "–" for k in (0, 1))
        d = f"{_interval(ds)} ({len(ds)} of {seeds} fractal)" if ds else f"none of {seeds} fractal"
        rows.append(f"| {name} | {d} | {_interval(ucs)} | {_interval(sig)} | {split} |")
    return rows, kept


def melange_figure(kept: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(15, 7), layout="constrained")
    s, _h = kept["checkerboard of both"]
    # (fracture_pattern outlines each material's region and keys it in a legend)
    plot.fracture_pattern(s, ax=left, linewidth=0.1)
    left.set_title(f"checkerboard, seed 0: {s.n_in_sample:,} triangles", fontsize="medium")
    for name, (_s, h) in kept.items():
        d, p = h.percent_larger_by_number()
        right.plot(d / h.d0, p, "o-", ms=3, label=f"{name} (seed 0)")
    right.set_xscale("log")
    right.set_yscale("log")
    right.set_xlabel("$d/d_0$")
    right.set_ylabel("percentage by number larger than $d$ (%)")
    right.set_title(f"size distributions at {s.n_in_sample:,} triangles", fontsize="medium")
    right.legend()
    fig.savefig(path, dpi=110)
    plt.close(fig)


ONE_RUN = r"""
import json, sys, time
from fractalcrush import Sample
n, a, sampler = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
s = Sample(seed=0, a=a, sampler=sampler)
t0 = time.perf_counter()
s.compress(until_triangles=n, max_triangles=4 * n)
print(json.dumps({"seconds": time.perf_counter() - t0, "triangles": s.n_in_sample}))
"""


def speed(sizes: list[int], repeats: int) -> list[str]:
    """a = 0 (no co-ordination kept) against a = 1e-300, the same model to the last bit
    ((C − 2)^a rounds to 1) that keeps it: the same draws with the paper's sampler, so the same
    run, with and without the search. Fresh processes, alternating."""
    import json

    rows = []
    for n in sizes:
        times: dict[float, list[float]] = {0.0: [], 1e-300: []}
        for _ in range(repeats):
            for a in times:
                out = subprocess.run(
                    [sys.executable, "-c", ONE_RUN, str(n), repr(a), "paper"],
                    capture_output=True,
                    text=True,
                    check=True,
                )
                times[a].append(json.loads(out.stdout)["seconds"])
        fast, kept = statistics.median(times[0.0]), statistics.median(times[1e-300])
        rows.append(
            f"| {n:.0e} | {kept:.3f} | {fast:.3f} | {kept / fast:.2f}× | {repeats} |".replace(
                "e+0", "·10^"
            )
        )
    return rows


def figure(walls: dict, holes: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(15, 10), layout="constrained")
    grid = fig.add_gridspec(2, 3)
    scenes = [
        ("walls", *walls["walls"]),
        ("periodic", *walls["periodic"]),
        ("10 % voids", *holes["10 % voids"]),
    ]
    for k, (name, s, _h) in enumerate(scenes):
        ax = fig.add_subplot(grid[0, k])
        plot.fracture_pattern(s, ax=ax, linewidth=0.1)
        ax.set_title(f"{name}, seed 0: {s.n_in_sample:,} triangles", fontsize="medium")
    ax = fig.add_subplot(grid[1, :])
    for name, (_s, h) in [*walls.items(), *holes.items()]:
        if name == "dense":
            continue
        d, p = h.percent_larger_by_number()
        label = "walls, dense" if name == "walls" else name
        ax.plot(d / h.d0, p, "o-", ms=3, label=f"{label} (seed 0)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("$d/d_0$")
    ax.set_ylabel("percentage by number larger than $d$ (%)")
    ax.legend()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--out", default=None, help="folder to write into (default: fractalcrush-out)")
    p.add_argument("--quick", action="store_true", help="3 seeds, 5,000 triangles, 10^5")
    args = p.parse_args()
    seeds, n = (3, 5000) if args.quick else (20, 130_000)
    sizes, repeats = ([100_000], 1) if args.quick else ([1_000_000, 10_000_000], 3)
    out = args.out or "fractalcrush-out"
    os.makedirs(out, exist_ok=True)
    t0 = time.perf_counter()
    wall_rows, walls = wall_effect(seeds, n)
    void_rows, holes = voids(seeds, n)
    melange_rows, mixed = melange(seeds, n)
    speed_rows = speed(sizes, repeats)
    figure(walls, holes, os.path.join(out, "scenes.png"))
    melange_figure(mixed, os.path.join(out, "melange.png"))
    text = f"""# The paper's next scenes, measured

Made by `python benches/scenes.py --out docs` ({seeds} seeds of the paper's scene, 5 × 5,
m = 5, a = 4, paper sampler, to {n:,} triangles; {time.perf_counter() - t0:.0f} s). Intervals:
95 % over the seeds. The definitions are in the script's docstring; docs/model.md says how each
scene is built.

## The wall effect: walls against wrap-around boundaries

{WALL_HEADER}
{chr(10).join(wall_rows)}

## Voids: 10 % of the initial triangles (5 of 50, chosen per seed)

e is the void ratio with K = 5·10^−4 σ0 and e0 = 0.7, the explicit voids included
(docs/model.md); "grains only" is its part from eq. (10).

| scene | D | e at the end | e, grains only | final σ/σ0 |
|---|---|---|---|---|
{chr(10).join(void_rows)}

## A mélange: a checkerboard of two materials

The discussion's second scene: the 25 squares alternate between m = 5, a = 4 (the paper's
material, the square at the bottom-left corner among them) and m = 10, a = 1, both triangles
of a square alike (`Sample(m=map, a=map)` with i × j maps; in a scene file, `[materials]`
and `material_map`). Each run stops at {n:,} triangles like the others; the stress is given
in units of the first stress σ_1 of each run (the checkerboard's is the weaker material's, so
its σ_1 is that of m = 5).

| scene | D | U_c | final σ/σ_1 | fragments per initial triangle, m = 5, a = 4 | … m = 10, a = 1 |
|---|---|---|---|---|---|
{chr(10).join(melange_rows)}

How to read it. m = 10, a = 1 alone is a narrow strength distribution with little cushioning by
neighbours: its grains break nearly all together, size order after size order, so its
distribution is a steep front, not a power law (no seed has a fractal range; its stress is the
same increment for every seed). In the checkerboard the two materials do not meet in between:
the m = 10 squares take nearly all the fragments and crush to that front while the m = 5
squares, cushioned (a = 4) and broader in strength, stay coarse, and the sum of the two
populations is no power law either (a D fitted to it would mean nothing, so the table gives
none). Its uniformity coefficient is large again, near that of m = 5 alone, because the two
ends of the grading lie in different materials: the m = 10 squares (12 of the 25, all fine)
hold d10 and the coarse m = 5 squares d60. A mélange is thus a mixture of its materials'
distributions, each formed in its own squares at the common stress, and not a new fractal.

![the mélange](melange.png)

## What a = 0 saves: no co-ordination kept

The paper's scene with a = 0 against a = 1e-300, the same model to the last bit ((C − 2)^a
rounds to 1) that keeps co-ordination: the same draws, so the same run, with and without the
search (seed 0, paper sampler, median wall time of `Sample.compress`, fresh processes,
alternating; this machine is shared and noisy).

| triangles | a = 1e-300 (kept), s | a = 0 (skipped), s | speed-up | runs each |
|---|---|---|---|---|
{chr(10).join(speed_rows)}

![the scenes](scenes.png)
"""
    with open(os.path.join(out, "scenes.md"), "w") as fh:
        fh.write(text)
    print(text)


if __name__ == "__main__":
    main()
