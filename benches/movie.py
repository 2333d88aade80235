"""What a frame of ``fractalcrush animate`` costs, and what a movie holds in memory.

    python benches/movie.py [--triangles 1000000] [--frames 60] [--repeats 3]

Runs the paper's scene to ``--triangles`` once (into a temporary run folder), then measures:

1. per frame, the median and range over the movie's frames (the median of ``--repeats``
   movies, alternated): the engine's painting of the new leaves over the last frame, the
   matplotlib drawing of the changing artists over the kept background, and the GIF's
   palette mapping and Pillow's ``save_all``; and, for comparison, the same frames with the
   picture drawn from scratch (`Sample.raster` of the whole sample at the frame's pixels,
   which is what the final frame of an incremental movie saves at every frame) and one frame
   of Figure 12 as vectors (one ``PolyCollection`` of 10^5 triangles, the size
   `plot.VECTOR_LIMIT` allows);
2. the peak resident memory (``ru_maxrss``) of ``fractalcrush animate`` in fresh processes
   writing ``--frames`` and four times as many frames, GIF and MP4: an MP4 streams one frame
   at a time; Pillow holds a GIF's frames (a byte a pixel, cropped to what changed) until it
   writes them.

Prints one table; wall times are of a machine that may be loaded (each median is of
alternated runs).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _frames_cost(run: Path, frames: int) -> dict:
    from fractalcrush.plot import movie as movies

    sample, k, e0 = movies.read_run_folder(run)
    movie = movies.Movie(sample, k=k, e0=e0)
    incs = movies.frame_increments(sample.history, frames)
    paint, draw, total, rendered = [], [], [], []
    for inc in incs:
        t0 = time.perf_counter()
        movie.show(int(inc))
        t1 = time.perf_counter()
        rendered.append(movie.frame())
        t2 = time.perf_counter()
        paint.append(t1 - t0)
        draw.append(t2 - t1)
        total.append(t2 - t0)
    # The GIF of those frames (palette mapping and Pillow's save_all), per frame.
    t0 = time.perf_counter()
    movies._write_gif(run / "bench.gif", iter(rendered), 10, movie)
    encode = [(time.perf_counter() - t0) / len(rendered)]
    # From scratch: the whole picture of the final sample at the frame's pixels, per frame.
    scratch = []
    for _ in range(5):
        t0 = time.perf_counter()
        sample.raster("size", pixels=movie.pixels)
        scratch.append(time.perf_counter() - t0)
    # the first frame also renders the background: report the others
    return {
        "show (engine paint + artists)": paint[1:],
        "draw (blit of the changing artists)": draw[1:],
        "GIF (palette + save_all), per frame": encode,
        "frame drawn in all": total[1:],
        "first frame (background too)": total[:1],
        "picture from scratch, final sample": scratch,
        "pixels": movie.pixels,
        "triangles": sample.n_in_sample,
    }


def _vector_frame(n: int) -> float:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from fractalcrush import Sample, plot

    s = Sample(seed=0)
    s.compress(until_triangles=n)
    fig = Figure(figsize=(5.5, 5.0), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    plot.fracture_pattern(s, ax=ax, color_by="size", raster=False)
    t0 = time.perf_counter()
    fig.canvas.draw()
    return time.perf_counter() - t0


def _peak_rss(run: Path, out: Path, frames: int) -> float:
    """Peak resident memory (MB) of ``fractalcrush animate`` in a fresh process."""
    code = (
        "import resource, sys; from fractalcrush.cli import main; "
        "rc = main(sys.argv[1:]); "
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss); sys.exit(rc)"
    )
    args = [str(run), "--out", str(out), "--frames", str(frames), "--quiet"]
    r = subprocess.run(
        [sys.executable, "-c", code, "animate", *args], capture_output=True, text=True, check=True
    )
    return int(r.stdout.split()[-1]) / 1024.0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--triangles", type=int, default=1_000_000)
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--json", type=Path, default=None, help="also write the figures here")
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        subprocess.run(
            [
                sys.executable,
                "-m",
                "fractalcrush",
                "run",
                "--out",
                str(run),
                "--until-triangles",
                str(a.triangles),
                "--no-figures",
                "--quiet",
            ],
            check=True,
        )
        runs = [_frames_cost(run, a.frames) for _ in range(a.repeats)]
        print(
            f"paper's scene, {runs[0]['triangles']:,} triangles, {a.frames} frames, picture "
            f"{runs[0]['pixels'][0]} x {runs[0]['pixels'][1]} px; median of each movie's "
            f"frames, then the median (range) over {a.repeats} movies, seconds"
        )
        out: dict = {"triangles": runs[0]["triangles"], "frames": a.frames}
        for key in runs[0]:
            if key in ("pixels", "triangles"):
                continue
            medians = [statistics.median(r[key]) for r in runs]
            out[key] = statistics.median(medians)
            print(
                f"  {key:40s} {statistics.median(medians):.4f}  "
                f"({min(medians):.4f} .. {max(medians):.4f})"
            )
        vec = _vector_frame(100_000)
        out["vector Figure 12, 10^5 triangles, one render"] = vec
        print(f"  {'vector Figure 12, 10^5 triangles, render':40s} {vec:.4f}")
        print("peak resident memory of `fractalcrush animate` (MB):")
        for suffix in (".gif", ".mp4"):
            for frames in (a.frames, 4 * a.frames):
                rss = _peak_rss(run, Path(tmp) / f"m{frames}{suffix}", frames)
                out[f"peak RSS MB, {frames} frames, {suffix}"] = rss
                size = (Path(tmp) / f"m{frames}{suffix}").stat().st_size / 1e6
                print(f"  {suffix} {frames:4d} frames: {rss:7.1f} MB  (file {size:.2f} MB)")
        if a.json is not None:
            a.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
