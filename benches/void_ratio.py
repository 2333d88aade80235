"""The void ratio of eq. (10) in boxes of different size, at equal crushing: the same grains
(m, a, σ0, the same initial triangle) in 5 × 5, 10 × 10, 20 × 20 and 6 × 10 grids, each
compressed to the same stress with the same seeds. Prints, per box, the triangles per initial
triangle and the void ratio as eq. (10) counted it before it was made intensive (new surface
per unit area of the grid, whatever the number of grains in it) and as `History.void_ratio`
counts it now (new surface per solid area in units of d0²), mean ± standard deviation over
the seeds.

    python benches/void_ratio.py [--stress 4.7] [--seeds 3] [--sampler classes]
"""

from __future__ import annotations

import argparse

import numpy as np

from fractalcrush import Sample
from fractalcrush.history import DEFAULT_E0, DEFAULT_K

BOXES = ((5, 5), (10, 10), (20, 20), (6, 10))


def per_grid_area(h, k: float = DEFAULT_K, e0: float = DEFAULT_E0) -> float:
    """Eq. (10) as it was: ``e0 − Σ (K/σ) Σ_r B_r (d_r/d0)`` per unit area of the grid."""
    surface = h.splits @ (h.sizes / h.d0)
    return float(e0 - np.sum(k * surface / h.stress))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stress", type=float, default=4.7, help="final stress (σ0)")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--sampler", default="classes", choices=("paper", "classes"))
    parser.add_argument("--boundary", default="walls", choices=("walls", "periodic"))
    args = parser.parse_args()
    print(
        f"stress {args.stress:g} σ0, seeds 0..{args.seeds - 1}, sampler {args.sampler}, "
        f"boundary {args.boundary}, K = {DEFAULT_K:g}, e0 = {DEFAULT_E0:g}"
    )
    print("| box | triangles per initial triangle | e before (per grid area) | e now (intensive) |")
    print("|---|---|---|---|")
    for i, j in BOXES:
        per, before, now = [], [], []
        for seed in range(args.seeds):
            s = Sample(grid=(i, j), seed=seed, sampler=args.sampler, boundary=args.boundary)
            h = s.compress(until_stress=args.stress, max_triangles=2**31 - 1)
            per.append(s.n_in_sample / (2 * i * j))
            before.append(per_grid_area(h))
            now.append(float(h._void_ratio(DEFAULT_K, DEFAULT_E0)[-1]))

        def ms(v: list[float], fmt: str = ".3f") -> str:
            return f"{np.mean(v):{fmt}} ± {np.std(v, ddof=1) if len(v) > 1 else 0:{fmt}}"

        print(f"| {i} × {j} | {ms(per, '.0f')} | {ms(before)} | {ms(now)} |")


if __name__ == "__main__":
    main()
