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
import tracemalloc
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


def series_memory(n: int, frames: list[int], folder: Path) -> None:
    """The peak of the memory numpy and Python allocate (tracemalloc: the frames' arrays;
    the engine's own arrays are the replayed sample's, one whatever the frames) while
    `write_series` writes a run into each format, for each count of frames: a stream holds
    one frame, so the peak does not grow with the frames."""
    from fractalcrush.plot import frame_increments

    s = fc.Sample((5, 5), m=5.0, a=4.0, seed=0)
    s.compress(until_triangles=n)
    print(f"\nmemory of a series of the paper's scene at {s.n_in_sample:,} triangles:")
    for suffix in export.SERIES_FORMATS:
        for count in frames:
            incs = frame_increments(s.history, count)
            tracemalloc.start()
            start = time.process_time()
            export.write_series(s, folder / f"series{suffix}", incs)
            t = time.process_time() - start
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            print(
                f"  {suffix:8s} {len(incs):3d} frames: peak {peak / 1e6:7.1f} MB, "
                f"{t:6.2f} s processor time"
            )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--triangles", type=float, default=1e6, help="triangles in the sample")
    p.add_argument("--repeats", type=int, default=3, help="writes of each file (median)")
    p.add_argument("--samplers", default="paper,classes", help="samplers, comma-separated")
    p.add_argument(
        "--series-frames",
        default="1,30",
        help="frame counts of the series whose memory is measured (none: skip)",
    )
    args = p.parse_args()
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    with tempfile.TemporaryDirectory() as tmp:
        for sampler in args.samplers.split(","):
            measure(sampler, int(args.triangles), args.repeats, Path(tmp))
        if args.series_frames != "none":
            counts = [int(v) for v in args.series_frames.split(",")]
            series_memory(int(args.triangles), counts, Path(tmp))
    print(f"\nload average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
