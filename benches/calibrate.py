"""The cost of a calibration: 25 (m, a) x 4 seeds at 6·10^4 triangles on a local process pool,
then the fits (issue 29: "under a minute on 2 cores").

    python benches/calibrate.py [--workers 2] [--triangles 60000] [--seeds 4]

Prints the processor time (this process and its pool's workers, from `resource.getrusage`),
the wall time of the runs (the pool) and of the fits, and the load average before and after:
on a shared machine the wall time says little without it. The data are synthetic: the model
at m = 5, a = 2 and seed 1000 (not one of the calibration's), with noise 0.003 on e and 1 % on
the grading.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
import warnings

import numpy as np

import fractalcrush as fc
from fractalcrush.calibrate import CalibrationWarning, _fit, _runs_from_curves


def synthetic(triangles: int, rng: int = 0):
    """15 points of the model's e–log σ at m = 5, a = 2 (σ0 = 2000, K = 0.8, e0 = 0.75) and
    its grading at the last point, with noise."""
    rng = np.random.default_rng(rng)
    h = fc.Sample(m=5.0, a=2.0, seed=1000).compress(until_triangles=triangles)
    x = np.geomspace(h.stress[0] * 1.2, h.stress[-1] * 0.9, 15)
    i = np.searchsorted(h.stress, x, side="right") - 1
    e = h.void_ratio(k=0.8 / 2000.0, e0=0.75)[i] + rng.normal(0.0, 0.003, len(x))
    d, p = h.percent_smaller_by_mass(int(i[-1]))
    sizes = d[:12] / h.d0
    finer = np.interp(np.log(sizes), np.log(d[::-1] / h.d0), p[::-1])
    return x * 2000.0, e, (sizes, np.clip(finer + rng.normal(0.0, 1.0, 12), 0, 100))


def cpu() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--triangles", type=int, default=60_000)
    ap.add_argument("--seeds", type=int, default=4)
    args = ap.parse_args()
    s, e, g = synthetic(args.triangles)
    m, a = [3.0, 5.0, 7.0, 9.0, 11.0], [0.0, 1.0, 2.0, 3.0, 4.0]
    cells = [(mm, aa) for mm in m for aa in a]
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as out:
        c0, w0 = cpu(), time.perf_counter()
        fc.sweep(
            [{"m": mm, "a": aa} for mm, aa in cells],
            range(args.seeds),
            workers=args.workers,
            out=out,
            curves=True,
            progress=False,
            until_triangles=args.triangles,
        )
        c1, w1 = cpu(), time.perf_counter()
        runs, curves = fc.read_sweep(out, curves=True)
        per_cell = _runs_from_curves(curves, runs, cells, list(range(args.seeds)), 0.7, 5e-4)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", CalibrationWarning)
            cal = _fit(s, e, g, 1.0, cells, per_cell, 2, 0.95, None, "both", {}, range(4))
        c2, w2 = cpu(), time.perf_counter()
    load1 = os.getloadavg()
    n = len(cells) * args.seeds
    print(
        f"{len(cells)} (m, a) x {args.seeds} seeds = {n} runs to {args.triangles:,} triangles "
        f"on {args.workers} workers"
    )
    print(f"runs (the pool): {c1 - c0:.1f} s of processor, {w1 - w0:.1f} s wall")
    print(f"fits (25 cells): {c2 - c1:.1f} s of processor, {w2 - w1:.1f} s wall")
    print(f"total: {c2 - c0:.1f} s of processor, {w2 - w0:.1f} s wall")
    print(f"load average (1 min) before {load0[0]:.2f}, after {load1[0]:.2f}")
    print(f"best: m = {cal.m:g}, a = {cal.a:g} (truth 5, 2), separated: {cal.separated}")


if __name__ == "__main__":
    main()
