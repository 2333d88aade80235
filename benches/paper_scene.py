"""The paper's scene (5 × 5 grid, m = 5, a = 4, to about 130,000 triangles) over many seeds:
fractal dimension (mean ± sd) for several fit ranges, final uniformity coefficient, void ratio
and stress, and the wall time of one compression.

    python benches/paper_scene.py [--seeds 10] [--until-triangles 130000] [--tolerance 0.02]

Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from fractalcrush import Sample


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--until-triangles", type=int, default=130_000)
    p.add_argument("--tolerance", type=float, default=0.02)
    p.add_argument("--factor", type=float, default=1.01)
    p.add_argument("--a", type=float, default=4.0)
    args = p.parse_args()

    fits: dict[str, list[float]] = {}
    ranges: dict[str, list[tuple[int, int]]] = {}
    not_fractal: dict[str, list[str]] = {}
    uc, e, stress, times, incs = [], [], [], [], []
    for seed in range(args.seeds):
        s = Sample(a=args.a, seed=seed, tolerance=args.tolerance, factor=args.factor)
        t0 = time.perf_counter()
        h = s.compress(until_triangles=args.until_triangles)
        times.append(time.perf_counter() - t0)
        counts = h.counts(-1)
        r_first, r_last = (int(r) for r in np.nonzero(counts)[0][[0, -1]])
        for label, fit in [
            ("default (orders 0 .. order of d10)", None),
            ("orders 0-8 (d0 .. d0/16)", (0, 8)),
            ("orders 2-12", (2, 12)),
            ("orders 0-14", (0, 14)),
            ("all populated orders", (r_first, r_last)),
        ]:
            try:
                f = h.fractal_dimension(fit=fit)
            except ValueError as err:  # a fixed range outside this sample's populated orders
                not_fractal.setdefault(label, []).append(f"seed {seed}: {err}")
                continue
            fits.setdefault(label, [])
            ranges.setdefault(label, []).append((f.r_min, f.r_max))
            if f.is_fractal:
                fits[label].append(f.dimension)
            else:
                not_fractal.setdefault(label, []).append(f"seed {seed}: {f.reason}")
        uc.append(h.uniformity_coefficient()[-1])
        e.append(h.void_ratio()[-1])
        stress.append(h.stress[-1])
        incs.append(len(h))

    def ms(v):
        return f"{statistics.mean(v):.3f} ± {statistics.stdev(v) if len(v) > 1 else 0:.3f}"

    def dims(label):
        """D over the seeds whose fit is a fractal dimension, and how many they are."""
        v, n = fits.get(label, []), args.seeds
        if not v:
            return "no fractal range"
        return ms(v) + ("" if len(v) == n else f" ({len(v)} of {n} seeds)")

    print(
        f"Paper's scene: 5 x 5, m = 5, a = {args.a:g}, tolerance {args.tolerance:g}, factor "
        f"{args.factor:g}, to {args.until_triangles} triangles, seeds 0..{args.seeds - 1}\n"
    )
    print("| fit range | fractal dimension D (mean ± sd) | orders used (min..max over seeds) |")
    print("|---|---|---|")
    for label in {**fits, **not_fractal}:
        rr = ranges.get(label) or [("–", "–")]
        lo = f"{min(r[0] for r in rr)}..{max(r[0] for r in rr)}"
        hi = f"{min(r[1] for r in rr)}..{max(r[1] for r in rr)}"
        print(f"| {label} | {dims(label)} | r_min {lo}, r_max {hi} |")
    print()
    for label, why in not_fractal.items():
        print(f"{label}: no fractal range in {len(why)} seeds ({'; '.join(why)})")
    if not_fractal:
        print()
    print("| quantity at the end | mean ± sd |")
    print("|---|---|")
    print(f"| uniformity coefficient U_c | {ms(uc)} |")
    print(f"| void ratio (K = default, e0 = 0.7) | {ms(e)} |")
    print(f"| stress σ/σ0 | {ms(stress)} |")
    print(f"| increments | {ms(incs)} |")
    print(f"| wall time of `compress` (s), median | {statistics.median(times):.3f} |")


if __name__ == "__main__":
    main()
