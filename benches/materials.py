"""What per-triangle materials cost: the paper's scene (one material) with this build against
another build (e.g. the commit before materials), and the checkerboard mélange of docs/scenes.md
against one material, in every formulation.

    python benches/materials.py [--sizes 1e6] [--repeats 5] [--modes paper,classes,quenched]
                                [--python OTHER_PYTHON ...]
    python benches/materials.py --many 1,8,256 --modes paper,classes --repeats 3

Each timing is a fresh process compressing seed 0 to N triangles (median wall time of
`Sample.compress` over the repeats, the processes alternating so that drift of the machine's
speed falls on all alike). `--python` adds interpreters with another build installed (set one
up with ``git worktree add ../base <commit> && python -m venv ../venv-base && ../venv-base/bin/pip
install ../base``); the mélange runs only in this one.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

ONE_RUN = r"""
import json, sys, time
import numpy as np
from fractalcrush import Sample
n, mode, scene = int(sys.argv[1]), sys.argv[2], sys.argv[3]
kw = {"paper": {}, "classes": {"sampler": "classes"}, "quenched": {"strength": "quenched"}}[mode]
grid = (5, 5)
if scene == "melange":
    checker = np.indices((5, 5)).sum(axis=0) % 2
    kw |= {"m": np.where(checker, 10.0, 5.0), "a": np.where(checker, 1.0, 4.0)}
elif scene.startswith("many:"):  # a 16 x 16 grid of K materials differing in the 9th digit of m
    k, grid = int(scene[5:]), (16, 16)
    kw |= {"m": 5.0 + (np.arange(512) % k) * 1e-9}
s = Sample(grid=grid, seed=0, **kw)
t0 = time.perf_counter()
s.compress(until_triangles=n, max_triangles=4 * n)
print(json.dumps({"seconds": time.perf_counter() - t0, "triangles": s.n_in_sample}))
"""

MODES = ("paper", "classes", "quenched")


def _one(python: str, n: int, mode: str, scene: str) -> float:
    out = subprocess.run(
        [python, "-c", ONE_RUN, str(n), mode, scene], capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout)["seconds"]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--sizes", default="1e6", help="comma-separated triangle counts")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--modes", default=",".join(MODES), help="formulations, comma-separated")
    p.add_argument("--python", action="append", default=[], help="another build's interpreter")
    p.add_argument(
        "--many",
        default=None,
        help="instead: a 16 x 16 grid of K materials for each K given (e.g. 1,8,256), this build",
    )
    args = p.parse_args()
    if args.many:
        print("| triangles | formulation | materials | s (median) |\n|---|---|---|---|")
        for n in [int(float(x)) for x in args.sizes.split(",")]:
            for mode in args.modes.split(","):
                for k in args.many.split(","):
                    t = [_one(sys.executable, n, mode, f"many:{k}") for _ in range(args.repeats)]
                    print(f"| {n:.0e} | {mode} | {k} | {statistics.median(t):.3f} |", flush=True)
        return
    sizes = [int(float(x)) for x in args.sizes.split(",")]
    runs = [(sys.executable, "uniform"), (sys.executable, "melange")]
    runs += [(py, "uniform") for py in args.python]
    names = ["this build", "this build, mélange"] + [f"{py} (one material)" for py in args.python]
    print(
        f"| triangles | formulation | {' | '.join(names)} | "
        + " | ".join(f"{x} / this build" for x in names[1:])
        + " |"
    )
    print("|" + "---|" * (2 + 2 * len(names) - 1))
    for n in sizes:
        for mode in args.modes.split(","):
            times: list[list[float]] = [[] for _ in runs]
            for _ in range(args.repeats):
                for k, (py, scene) in enumerate(runs):
                    times[k].append(_one(py, n, mode, scene))
            med = [statistics.median(t) for t in times]
            cells = " | ".join(f"{m:.3f} s" for m in med)
            ratios = " | ".join(f"{m / med[0]:.3f}" for m in med[1:])
            print(f"| {n:.0e} | {mode} | {cells} | {ratios} |".replace("e+0", "·10^"), flush=True)


if __name__ == "__main__":
    main()
