"""The model in three dimensions against the plane: processor time and memory of the paper's
compression to N grains, tetrahedra (a block of 5 x 5 x 5 cubes) beside triangles (the paper's
5 x 5 grid), m = 5, a = 4.

    python benches/scaling_3d.py [--sizes 1e5,1e6,1e7] [--repeats 3] [--sampler classes]

Each run is a fresh process, so that its peak resident memory is its own; the 2-D and 3-D runs
alternate (2-D, 3-D, 2-D, ...) so that a load on a shared machine falls on both. Time is the
thread's processor time during `Sample.compress` (`time.thread_time`), so that other work on
the machine does not count. Prints a Markdown table: the median seconds over the repeats
(seeds 0, 1, ...), the 3-D/2-D ratio of the medians, and bytes per grain at peak RSS above the
interpreter's own footprint (measured before the sample grows); with --json, one JSON line per
run as well.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

ONE_RUN = r"""
import json, resource, sys, time
from fractalcrush import Sample
n, grid, seed, sampler = int(sys.argv[1]), json.loads(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
s = Sample(grid=grid, seed=seed, sampler=sampler)
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
c0 = time.thread_time()
h = s.compress(until_triangles=n, max_triangles=4 * n)
cpu = time.thread_time() - c0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(json.dumps({"grid": grid, "cpu_seconds": cpu, "grains": s.n_in_sample,
                  "elements": s.n_elements, "peak": peak, "base": base,
                  "increments": s.n_increments}))
"""

GRIDS = {2: [5, 5], 3: [5, 5, 5]}


def one(n: int, dimension: int, seed: int, sampler: str) -> dict:
    args = [sys.executable, "-c", ONE_RUN, str(n), json.dumps(GRIDS[dimension])]
    out = subprocess.run([*args, str(seed), sampler], capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(out.stderr)
    return json.loads(out.stdout)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--sizes", default="1e5,1e6,1e7", help="comma-separated grain counts")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--sampler", default="paper", choices=["paper", "classes"])
    p.add_argument("--json", action="store_true", help="also one JSON line per run")
    args = p.parse_args()
    sizes = [int(float(x)) for x in args.sizes.split(",")]
    print("| N | sampler | 2-D s | 3-D s | 3-D / 2-D | 2-D B/triangle | 3-D B/tetrahedron |")
    print("|---|---|---|---|---|---|---|")
    for n in sizes:
        runs: dict[int, list[dict]] = {2: [], 3: []}
        for seed in range(args.repeats):
            for dimension in (2, 3):
                r = one(n, dimension, seed, args.sampler)
                runs[dimension].append(r)
                if args.json:
                    print(json.dumps({"n": n, "dimension": dimension, "seed": seed, **r}))
        sec = {d: statistics.median(r["cpu_seconds"] for r in runs[d]) for d in runs}
        per = {
            d: statistics.median((r["peak"] - r["base"]) / r["grains"] for r in runs[d])
            for d in runs
        }
        print(
            f"| {n:.0e} | {args.sampler} | {sec[2]:.2f} | {sec[3]:.2f} | {sec[3] / sec[2]:.2f} "
            f"| {per[2]:.0f} | {per[3]:.0f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
