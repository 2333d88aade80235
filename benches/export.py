"""Writing VTK files of a large sample against compressing it (issue 30: writing 10^6
triangles costs at most 3x the processor time of compressing them), printed.

    python benches/export.py                       # 10^6 triangles, both samplers
    python benches/export.py --triangles 2e5 --repeats 3

For each sampler (the paper's, the default, and the class sampler, the fastest compression)
one sample of the paper's scene (5 x 5 grid, m = 5, a = 4, seed 0) is compressed to
`--triangles` and the processor time of the compression taken; then, `--repeats` times each,
the processor time of `Sample.to_meshio` (the arrays alone), `Sample.to_vtk` (a binary .vtu
by meshio) and `write_series` of the final increment into a .vtkhdf (h5py), with the bytes per
triangle of each file. Times are processor times of this process (`time.process_time`, every
thread), medians over the repeats, so that the load of a shared machine counts for little; the
load average is printed beside them.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import fractalcrush as fc
from fractalcrush import export

#: The target of issue 30: a file of the sample costs at most this many compressions of it.
TARGET = 3.0


def cpu(fn) -> float:
    start = time.process_time()
    fn()
    return time.process_time() - start


def measure(sampler: str, n: int, repeats: int, folder: Path) -> None:
    """Compress one sample with `sampler` to `n` triangles and print what each write costs
    against that compression."""
    s = fc.Sample((5, 5), m=5.0, a=4.0, seed=0, sampler=sampler)
    compress = cpu(lambda: s.compress(until_triangles=n))
    k = s.n_in_sample
    vtu, hdf = folder / "crush.vtu", folder / "crush.vtkhdf"
    writes = {
        "to_meshio (arrays)": (s.to_meshio, None),
        "to_vtk (.vtu, meshio)": (lambda: s.to_vtk(vtu), vtu),
        "write_series (.vtkhdf, h5py)": (
            lambda: export.write_series(s, hdf, [s.n_increments]),
            hdf,
        ),
    }
    print(
        f"\n{sampler} sampler: {k:,} triangles, compression {compress:.2f} s processor time "
        f"({compress / k * 1e6:.2f} µs per triangle)"
    )
    for name, (write, path) in writes.items():
        t = statistics.median(cpu(write) for _ in range(repeats))
        line = f"  {name:30s} {t:6.2f} s = {t / compress:4.2f} x the compression"
        if path is not None:
            verdict = "ok" if t <= TARGET * compress else "OVER"
            line += (
                f" (target <= {TARGET:g} x: {verdict}), "
                f"{path.stat().st_size / k:.0f} bytes per triangle"
            )
        print(line)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--triangles", type=float, default=1e6, help="triangles in the sample")
    p.add_argument("--repeats", type=int, default=3, help="writes of each file (median)")
    p.add_argument("--samplers", default="paper,classes", help="samplers, comma-separated")
    args = p.parse_args()
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    with tempfile.TemporaryDirectory() as tmp:
        for sampler in args.samplers.split(","):
            measure(sampler, int(args.triangles), args.repeats, Path(tmp))
    print(f"\nload average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
