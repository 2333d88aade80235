"""Figure 12 as a PNG: the engine's picture of the edges (`Sample.edge_coverage`, what
`plot.figure12` draws into a raster format up to `plot.PICTURE_LINE_LIMIT`) against Agg's
stroking of the same one-path drawing (``engine_picture=False``), at the output's resolution.

    python benches/figure12_picture.py [--triangles 130000] [--dpi 72,150,300,600]
                                       [--linewidth 0.1] [--repeats 1] [--save DIR]

For each dpi prints, per channel over the whole figure, the mean and 99th percentile of the
absolute difference in levels (0-255) and the fraction of values off by more than 16, with
the processor time of drawing and saving each (the median of `--repeats`, alternated; PNG at
zlib level 1, as the command line writes it). ``--save DIR`` writes both PNGs and a crop of
each at 1:1 and zoomed 5x (the densest 80 x 80 pixels), to look at.
"""

from __future__ import annotations

import argparse
import io
import statistics
import time
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from PIL import Image

from fractalcrush import Sample, plot


def png(sample: Sample, dpi: int, **kw) -> tuple[np.ndarray, float]:
    start = time.process_time()
    # (at the dpi it is saved at: the engine's picture is made at the figure's dpi)
    fig = Figure(figsize=(7.0, 7.0), dpi=dpi, layout="constrained")
    plot.figure12(sample, fig=fig, one_path=True, **kw)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, pil_kwargs={"compress_level": 1})
    took = time.process_time() - start
    with Image.open(buf) as im:
        return np.asarray(im.convert("RGB")), took


def densest(a: np.ndarray, side: int = 80) -> tuple[int, int]:
    """Top-left corner of the `side`-pixel square holding the most ink (on a 10-pixel grid)."""
    ink = 255.0 - a[..., 0].astype(float)
    best, at = -1.0, (0, 0)
    for r in range(0, a.shape[0] - side, 10):
        for c in range(0, a.shape[1] - side, 10):
            v = ink[r : r + side, c : c + side].sum()
            if v > best:
                best, at = v, (r, c)
    return at


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--triangles", type=float, default=130_000)
    p.add_argument("--dpi", default="72,150,300,600")
    p.add_argument("--linewidth", type=float, default=0.1, help="points")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--repeats", type=int, default=1, help="timings per side (median)")
    p.add_argument("--save", type=Path, help="folder for the PNGs and crops")
    args = p.parse_args()
    s = Sample(seed=args.seed)
    s.compress(until_triangles=int(args.triangles))
    print(f"{s.n_in_sample:,} triangles, lines {args.linewidth} pt, one path:")
    for dpi in (int(v) for v in args.dpi.split(",")):
        times: dict[str, list[float]] = {"vectors": [], "picture": []}
        for _ in range(args.repeats):  # alternated: a load falls on both alike
            vectors, t = png(s, dpi, linewidth=args.linewidth, engine_picture=False)
            times["vectors"].append(t)
            picture, t = png(s, dpi, linewidth=args.linewidth, engine_picture=True)
            times["picture"].append(t)
        tv, tp = (statistics.median(v) for v in times.values())
        d = np.abs(vectors.astype(np.int16) - picture.astype(np.int16))
        px = args.linewidth * dpi / 72.0
        drawn = "picture" if px <= plot.PICTURE_LINE_LIMIT else "vectors (too wide)"
        print(
            f"  {dpi:>4} dpi (lines {px:.2f} px, {drawn}): mean |d| {d.mean():.2f}, "
            f"99th percentile {np.percentile(d, 99):.0f}, > 16: {100 * (d > 16).mean():.2f} % "
            f"of values; drawn and saved in {tv:.2f} s (vectors), {tp:.2f} s (picture) of "
            f"processor time"
        )
        if args.save:
            args.save.mkdir(parents=True, exist_ok=True)
            Image.fromarray(vectors).save(args.save / f"vectors-{dpi}.png")
            Image.fromarray(picture).save(args.save / f"picture-{dpi}.png")
            r, c = densest(vectors)
            gap = np.full((80, 2, 3), 128, np.uint8)
            crop = np.concatenate(
                [vectors[r : r + 80, c : c + 80], gap, picture[r : r + 80, c : c + 80]], axis=1
            )
            Image.fromarray(crop).save(args.save / f"crop-{dpi}.png")
            Image.fromarray(crop).resize((crop.shape[1] * 5, 400), Image.NEAREST).save(
                args.save / f"crop-{dpi}-zoom5.png"
            )


if __name__ == "__main__":
    main()
