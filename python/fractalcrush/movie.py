"""The crush as a movie: Figure 12 after each chosen increment beside the compression curve
(the void ratio of Figure 13(e) against log stress) with the current point marked, and the
stress, the triangle count and the fractal dimension written on each frame.

    fractalcrush animate DIR --out crush.gif     from a run folder alone (its checkpoint.fcs)

`animate` returns the movie as a `matplotlib.animation.FuncAnimation` (for a notebook:
``HTML(anim.to_jshtml())``); `write` streams it into a GIF (Pillow) or an MP4 (imageio-ffmpeg,
the ``fractalcrush[movie]`` extra), one frame in memory at a time.

How a frame is drawn. The tree keeps its elements in the order of their splits (each split
appends its two children), and the record says how many splits each increment made, so the
sample after increment ``k`` is the prefix of the first ``E_k`` elements. The engine paints
each frame's new leaves (elements ``E_(k-1) .. E_k``) over the last frame's picture
(``Engine.paint``, beside `Sample.raster`): the children exactly cover their parent and are
finer, so they win its pixels, and a frame costs what changed since the last one, not the
sample. Coloured by co-ordination, a frame needs the sample as it was then (`Sample.replay`):
the triangles whose ``C`` grew since the last frame are painted again too.

Colours keep their meaning from frame to frame: one colour map and one norm for the whole
movie, from the final sample's range (size orders only grow, and so does a survivor's ``C``),
and the colour bar drawn once.

Figure 12 is drawn as the engine's picture in every frame, whatever the triangle count: one
``PolyCollection`` of 10^5 triangles takes about a second to render, five times the budget
of a frame (``benches/movie.py`` measures both).
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ._files import read_json
from .history import DEFAULT_E0, default_k, eq10_fields

if TYPE_CHECKING:
    import matplotlib.animation
    from matplotlib.figure import Figure

    from .history import History
    from .sample import Sample

__all__ = ["DEFAULT_FPS", "DEFAULT_FRAMES", "MOVIE_DPI", "Movie", "animate", "frame_increments"]

#: Frames of a movie by default, and frames per second.
DEFAULT_FRAMES = 60
DEFAULT_FPS = 10
#: Dots per inch of a frame by default (a frame is `MOVIE_SIZE` inches: 1100 × 500 pixels).
MOVIE_DPI = 100
MOVIE_SIZE = (11.0, 5.0)
#: The formats `write` knows, by file suffix.
FORMATS = (".gif", ".mp4")

#: The artists a test (or a user) finds the current point by.
MARKER_GID = "movie-marker"
STATE_GID = "movie-state"


def frame_increments(history: History, frames: int = DEFAULT_FRAMES) -> np.ndarray:
    """The increments ``k`` (1 … n: the state after ``k`` increments) of `frames` frames spaced
    evenly in log stress from the first increment to the last: for each of `frames` stresses
    evenly spaced in ``log σ``, the first increment that reaches it, moved on to the next one
    where two would show the same increment. All n when ``frames >= n``."""
    if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 1:
        raise ValueError(f"frames must be an integer >= 1, got {frames!r}")
    n = len(history)
    if n == 0:
        raise ValueError("the history has no increments: compress the sample first")
    if frames >= n:
        return np.arange(1, n + 1)
    log_s = np.log(np.maximum.accumulate(history.stress))
    chosen = np.searchsorted(log_s, np.linspace(log_s[0], log_s[-1], frames), side="left")
    chosen[-1] = n - 1
    # distinct and in order, each leaving room for those after it
    for j in range(1, frames):
        chosen[j] = max(chosen[j], chosen[j - 1] + 1)
    for j in range(frames - 1, -1, -1):
        chosen[j] = min(chosen[j], n - 1 - (frames - 1 - j))
    return chosen.astype(np.int64) + 1


def _colour_table(sample: Sample, color_by: str, cmap: Any = None):
    """(RGBA bytes per value 0 … hi, a mappable for the colour bar, (lo, hi)): one colour map
    and one norm for every picture of `sample` (size orders from 0 to the finest present;
    co-ordination from 3 to the largest, on a log scale), so that a colour means one value
    in every frame and every view."""
    from matplotlib.cm import ScalarMappable

    from . import plot

    if color_by == "size":
        counts = sample.counts_by_order()
        lo, hi = 0, int(np.flatnonzero(counts)[-1]) if counts.any() else 0
    else:
        leaves = sample.leaves()
        lo, hi = 3, max(4, int(sample.coordination[leaves].max()) if len(leaves) else 4)
    cm, norm, _ = plot._colour_scale(color_by, cmap, lo, hi)
    lut = cm(norm(np.arange(0, hi + 1)), bytes=True)
    return lut, ScalarMappable(norm=norm, cmap=cm), (lo, hi)


class _Canvas:
    """Figure 12's picture of one window painted frame over frame by the engine: the working
    keys of `Sample.raster` (uint64 per pixel, row 0 at the base), kept between frames."""

    def __init__(self, sample: Sample, window: tuple, size: tuple[int, int]) -> None:
        self.window = tuple(float(v) for v in window)
        self.keys = np.zeros((size[1], size[0]), dtype=np.uint64)
        self.sample = sample
        self.end = 0  # elements painted so far: the prefix ..end

    def paint_prefix(self, sample: Sample, end: int) -> int:
        """The leaves of the prefix ``..end`` made since the last call (``sample``: the final
        sample, or the sample as it was then)."""
        painted = sample._engine.paint(self.keys, self.window, self.end, int(end), None)
        self.end = int(end)
        return painted

    def paint_elements(self, sample: Sample, elements: np.ndarray) -> int:
        if len(elements) == 0:
            return 0
        return sample._engine.paint(
            self.keys, self.window, 0, 0, np.ascontiguousarray(elements, dtype=np.int64)
        )

    def values(self, color_by: str) -> np.ndarray:
        """What `Sample.raster` returns: the size order (or C) per pixel, −1 where none."""
        k = self.keys
        if color_by == "size":
            v = (k >> np.uint64(32)).astype(np.int64) - 1
        else:
            v = (k & np.uint64(0xFFFF_FFFF)).astype(np.int64)
            v[k == 0] = -1
        return v.astype(np.int32)


def _source(sample_or_dir: Any) -> tuple[Sample, float, float]:
    """(sample, K, e0): a `Sample` (eq. (10)'s defaults), or a run folder (its checkpoint and
    run.json's K and e0)."""
    from .sample import Sample

    if isinstance(sample_or_dir, Sample):
        return sample_or_dir, default_k(sample_or_dir.dimension), DEFAULT_E0
    if not isinstance(sample_or_dir, (str, os.PathLike)):
        raise TypeError(
            f"expected a Sample or the folder of a run, got {type(sample_or_dir).__name__}"
        )
    out = Path(sample_or_dir)
    checkpoint = out / "checkpoint.fcs"
    if not checkpoint.is_file():
        raise FileNotFoundError(
            f"{checkpoint}: no such file (a movie is drawn from a run folder's checkpoint)"
        )
    derived: dict = {}
    run_json = out / "run.json"
    if run_json.exists():  # (read, not tested, by the guarded reader: a FIFO is refused)
        derived = eq10_fields(read_json(run_json, "the run's record").get("derived"), run_json)
    sample = Sample.load(checkpoint)
    return (
        sample,
        float(derived.get("k", default_k(sample.dimension))),
        float(derived.get("e0", DEFAULT_E0)),
    )


class Movie:
    """The frames of a movie of `sample`'s compression, drawn one after another into one
    matplotlib figure (`figure`) by updating its artists: `show` (k) paints the picture for
    increment ``k`` over the last one and moves the curve's marker and the text.

    Parameters are those of `animate`. ``show`` must be given increments in ascending order
    (as a movie plays); an earlier one starts the picture again from the initial grid."""

    def __init__(
        self,
        sample: Sample,
        *,
        k: float | None = None,
        e0: float = DEFAULT_E0,
        color_by: str = "size",
        extent: tuple[float, float, float, float] | None = None,
        dpi: int = MOVIE_DPI,
        figure: Figure | None = None,
    ) -> None:
        from . import plot

        if color_by not in ("size", "coordination"):
            raise ValueError(f"color_by must be 'size' or 'coordination', got {color_by!r}")
        if isinstance(dpi, bool) or not isinstance(dpi, (int, np.integer)) or not 20 <= dpi <= 600:
            raise ValueError(f"dpi must be an integer in [20, 600] dots per inch, got {dpi!r}")
        history = sample.history
        plot._require_increments(history)
        if sample.dimension == 3:
            raise ValueError(
                "a movie draws the plane grid's Figure 12; a block of tetrahedra is drawn by its "
                "sections (plot.figure12_sections), frame by frame with Sample.replay"
            )
        self.sample, self.history, self.color_by, self.dpi = sample, history, color_by, dpi
        self.ends = sample.increment_elements()  # E_k: the elements after increment k
        i, j = sample.grid
        self.window = plot._check_extent(extent) or (0.0, i * sample.d0, 0.0, j * sample.d0)
        self.sigma0 = plot._sigma0(history)
        self.x = history.stress / self.sigma0
        k = default_k(history.dimension) if k is None else k
        self.e = history._void_ratio(k, e0)
        self._lut, mappable, (lo, hi) = _colour_table(sample, color_by)
        self.lo, self.hi = lo, hi
        self.figure = figure if figure is not None else _new_figure()
        self.figure.set_dpi(dpi)  # (before the layout: the picture's pixels follow from it)
        self._layout(mappable, k, e0)
        self._replay: Any = None
        self._asked = _Asked()
        self._coordination: np.ndarray | None = None
        #: Coloured by C: the triangles of the last frame painted again because their C grew.
        self.repainted = 0
        self.shown: int | None = None

    def _rgba(self, values: np.ndarray) -> np.ndarray:
        rgba = self._lut[np.clip(values, 0, len(self._lut) - 1)]
        rgba[values < 0] = 0  # no triangle: transparent
        return rgba

    # -- the figure, laid out once ---------------------------------------------------------
    def _layout(self, mappable, k: float, e0: float) -> None:
        from . import plot

        fig, s, h = self.figure, self.sample, self.history
        gs = fig.add_gridspec(1, 2, width_ratios=(1.15, 1.0))
        self.ax = ax = fig.add_subplot(gs[0])
        self.curve_ax = cax = fig.add_subplot(gs[1])
        x0, x1, y0, y1 = self.window
        self.image = ax.imshow(
            np.zeros((1, 1, 4), dtype=np.uint8),
            origin="lower",
            extent=self.window,
            interpolation="nearest",
        )
        tri = s.initial_triangles()
        if len(tri) <= plot.GRID_EDGE_LIMIT:
            plot._initial_grid_edges(ax, s.vertices(tri), 0.4)
        plot._voids(s.vertices(s.void_elements()), ax, "0.25", "black", None)
        plot._outline_materials(plot._material_outlines(s), ax)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_xlabel("x (grid of unit area)")
        ax.set_ylabel("y (grid of unit area)")
        label = plot._colour_scale(self.color_by, None, self.lo, self.hi)[2]
        plot._colour_bar(ax, mappable, self.color_by, label, self.lo, self.hi)
        self.colorbar = fig.axes[-1]
        plot.void_ratio(h, cax, k=k, e0=e0, snapshots=False)
        whole = cax.get_lines()[0]
        whole.set_color("0.72")
        (self.path,) = cax.plot([], [], "-", color="black", lw=1.8, label="so far")
        (self.marker,) = cax.plot([], [], "o", color="tab:red", ms=8, zorder=5, gid=MARKER_GID)
        cax.set_title("compression curve (Figure 13(e))", loc="left", fontsize="medium")
        title = (
            f"Figure 12: {s.grid[0]} × {s.grid[1]} grid, {plot._model_text(s.parameters())}, "
            f"seed {s.seed}" + (", wrap-around" if s.boundary == "periodic" else "")
        )
        ax.set_title(plot._wrap(title, 56), loc="left", fontsize="medium")
        legend = ax.get_legend()
        if legend is not None:  # the materials' key, clear of the x label
            legend.set_bbox_to_anchor((0.5, -0.13), transform=ax.transAxes)
        self.state = fig.text(
            0.5, 0.975, "", ha="center", va="top", fontsize="x-large", gid=STATE_GID
        )
        # Lay out once, then freeze: every frame has the same artists in the same places, and
        # the layout engine would measure them all again at each frame.
        # (wspace: room between the colour bar's label and the curve's axis label)
        fig.set_layout_engine("constrained", rect=(0, 0, 1, 0.93), wspace=0.12)
        fig.canvas.draw()
        fig.set_layout_engine("none")
        box = ax.get_window_extent()
        self.pixels = (max(1, round(box.width)), max(1, round(box.height)))
        self._canvas = _Canvas(s, self.window, self.pixels)
        # What changes from frame to frame, and what lies over it in the picture's axes
        # (the grid's edges, the voids, the outlines, the spines): drawn over a background
        # rendered once (blitting), the rest of the figure being the same in every frame.
        over = [a for a in ax.get_children() if a.get_zorder() > self.image.get_zorder()]
        over = [a for a in over if a is not ax.patch and a not in (ax.xaxis, ax.yaxis)]
        over = [a for a in over if a.get_visible() and not isinstance(a, type(ax.title))]
        self.animated = [self.image, *over, self.path, self.marker, self.state]
        for a in self.animated:
            a.set_animated(True)
        self._background = None

    # -- one frame ---------------------------------------------------------------------------
    def state_text(self, k: int) -> str:
        """What frame ``k`` says: the stress, the triangles and D after increment ``k``."""
        h = self.history
        fit = h.fractal_dimension(k - 1)
        d = f"D = {fit.dimension:.2f}" if fit.is_fractal else "D: no fractal range"
        return (
            f"σ/σ₀ = {self.x[k - 1]:.4g}     {int(h.n_triangles[k - 1]):,} triangles     "
            f"{d}     (increment {k} of {len(h)})"
        )

    def show(self, k: int) -> None:
        """Draw the state after increment ``k`` (1 … n) into the figure's artists."""
        n = len(self.history)
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= n:
            raise ValueError(f"increment must be an integer in [1, {n}], got {k!r}")
        k = int(k)
        if self.shown is not None and k < self.shown:
            self._canvas = _Canvas(self.sample, self.window, self.pixels)
            self._replay = None
            self._coordination = None
        if self.color_by == "size":
            self._canvas.paint_prefix(self.sample, self.ends[k])
        else:
            self._paint_replayed(k)
        self.image.set_data(self._rgba(self._canvas.values(self.color_by)))
        self.path.set_data(self.x[:k], self.e[:k])
        self.marker.set_data([self.x[k - 1]], [self.e[k - 1]])
        self.state.set_text(self.state_text(k))
        self.shown = k

    def _paint_replayed(self, k: int) -> None:
        """Coloured by C: the sample as it was after increment ``k`` (`Sample.replay`), its new
        leaves and those whose C grew since the last frame."""
        from . import _core

        if self._replay is None:
            self._replay = iter(self.sample.replay(self._asked))
        self._asked.k = k
        then = next(self._replay)  # (the one replayed sample, advanced in place to k)
        first = self._canvas.end
        if self._coordination is not None:
            now = then.coordination[:first]
            in_sample = then.flags[:first] == _core.IN_SAMPLE
            grew = np.flatnonzero((now != self._coordination) & in_sample)
            self.repainted = self._canvas.paint_elements(then, grew)
        self._canvas.paint_prefix(then, self.ends[k])
        self._coordination = then.coordination.copy()

    def frame(self) -> np.ndarray:
        """The figure as it stands, rendered: an RGB array (height × width × 3, uint8). The
        parts that stay are rendered once and kept; each frame draws the changing artists
        over them."""
        fig = self.figure
        canvas = fig.canvas
        if self._background is None:
            canvas.draw()  # (the animated artists are left out)
            self._background = canvas.copy_from_bbox(fig.bbox)
        else:
            canvas.restore_region(self._background)
        for a in self.animated:
            fig.draw_artist(a)
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()


class _Asked:
    """The increments `Sample.replay` goes to, asked one at a time: the frame to show next."""

    k = 0

    def __iter__(self):
        return self

    def __next__(self) -> int:
        return self.k


def _new_figure() -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=MOVIE_SIZE)
    FigureCanvasAgg(fig)
    return fig


def animate(
    sample_or_dir: Sample | str | os.PathLike,
    *,
    frames: int = DEFAULT_FRAMES,
    increments: Any = None,
    fps: float = DEFAULT_FPS,
    dpi: int = MOVIE_DPI,
    color_by: str = "size",
    extent: tuple[float, float, float, float] | None = None,
) -> matplotlib.animation.FuncAnimation:
    """The movie of a compression as a `matplotlib.animation.FuncAnimation` (in a notebook:
    ``HTML(anim.to_jshtml())``; ``anim.save("crush.gif")`` holds every frame in memory: the
    command ``fractalcrush animate`` streams them instead).

    Parameters
    ----------
    sample_or_dir : Sample or path
        A compressed sample, or the folder of a run (``fractalcrush run --out DIR``): its
        ``checkpoint.fcs``, and K and e0 of eq. (10) from its ``run.json``.
    frames : int
        Frames, spaced evenly in log stress (`frame_increments`); ignored with `increments`.
    increments : sequence of int, optional
        The increments shown (1 … n, ascending): frame ``f`` is the state after increment
        ``increments[f]``.
    fps : float
        Frames per second, in [0.1, 100] (the interval between frames is ``1000 / fps`` ms).
    dpi : int
        Dots per inch, in [20, 600]: a frame is 11 × 5 inches (1100 × 500 pixels at 100 dpi),
        and the picture of Figure 12 is drawn at the pixels it fills.
    color_by : "size" or "coordination"
        Size order ``r`` (one colour per order), or co-ordination ``C`` (log scale; needs
        `Sample.replay`).
    extent : (x0, x1, y0, y1), optional
        The region of Figure 12 (unit: grid of unit area; default the whole sample).

    Returns
    -------
    matplotlib.animation.FuncAnimation
        Its ``movie`` attribute is the `Movie` that draws the frames (``movie.shown``: the
        increment on show; ``movie.state_text(k)``: what frame ``k`` says). A plane sample
        only: a block of tetrahedra is a ValueError.
    """
    from matplotlib.animation import FuncAnimation

    sample, k, e0 = _source(sample_or_dir)
    incs = _chosen(sample.history, frames, increments)
    fps = _fps(fps)
    fig = _pyplot_figure()
    movie = Movie(sample, k=k, e0=e0, color_by=color_by, extent=extent, dpi=dpi, figure=fig)

    def update(inc):
        movie.show(int(inc))
        return (movie.image, movie.path, movie.marker, movie.state)

    anim = FuncAnimation(
        fig, update, frames=list(incs), interval=1000.0 / fps, cache_frame_data=False
    )
    anim.movie = movie  # type: ignore[attr-defined]
    return anim


def _pyplot_figure() -> Figure:
    import matplotlib.pyplot as plt

    return plt.figure(figsize=MOVIE_SIZE)


def _chosen(history: History, frames: int, increments: Any) -> np.ndarray:
    if increments is None:
        return frame_increments(history, frames)
    incs = np.asarray(increments)
    n = len(history)
    if (
        incs.ndim != 1
        or not len(incs)
        or not np.issubdtype(incs.dtype, np.integer)
        or incs.min() < 1
        or incs.max() > n
        or np.any(np.diff(incs) <= 0)
    ):
        raise ValueError(
            f"increments must be ascending integers in [1, {n}] (the states after them), "
            f"got {increments!r}"
        )
    return incs.astype(np.int64)


def _fps(fps: Any) -> float:
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not 0.1 <= fps <= 100:
        raise ValueError(f"fps must be a number in [0.1, 100] frames per second, got {fps!r}")
    return float(fps)


def write(
    sample_or_dir: Sample | str | os.PathLike,
    out: str | os.PathLike,
    *,
    frames: int = DEFAULT_FRAMES,
    increments: Any = None,
    fps: float = DEFAULT_FPS,
    dpi: int = MOVIE_DPI,
    color_by: str = "size",
    extent: tuple[float, float, float, float] | None = None,
    progress: bool = False,
) -> int:
    """Write the movie of `animate` (same parameters) to `out`, a ``.gif`` (Pillow) or
    ``.mp4`` (H.264 through imageio-ffmpeg: ``pip install fractalcrush[movie]``), streaming
    the frames into the file (memory: one frame and the sample). `progress`: a tqdm bar on
    stderr. Returns the frames written."""
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"out must end in .gif or .mp4, got {str(out)!r}")
    fps = _fps(fps)
    if suffix == ".mp4":
        _imageio_ffmpeg()  # before the work, not after it
    sample, k, e0 = _source(sample_or_dir)
    incs = _chosen(sample.history, frames, increments)
    movie = Movie(sample, k=k, e0=e0, color_by=color_by, extent=extent, dpi=dpi)
    writer = (_GifWriter if suffix == ".gif" else _Mp4Writer)(out, fps)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(incs), unit="frame", desc="animating")
    try:
        for inc in incs:
            movie.show(int(inc))
            writer.add(movie.frame(), movie)
            if bar is not None:
                bar.update()
    finally:
        if bar is not None:
            bar.close()
        writer.close()
    return len(incs)


#: The palette index of a GIF frame's pixels that stay as the last frame left them.
_GIF_UNCHANGED = 255


class _GifWriter:
    """A GIF written frame by frame (Pillow's GIF encoder, one frame at a time): one global
    palette for the whole movie, holding every colour of the colour map exactly (so that a
    colour means one size order in every frame), and each frame only the rectangle in which
    it differs from the last (the rest left in place).

    Pixels are mapped to the palette here, not by Pillow's quantiser (which matches colours
    at reduced precision, and so moved the colour map's own colours to neighbours): a colour
    of the palette maps to itself, any other (anti-aliasing) to the nearest, each distinct
    colour computed once in a 2^24-entry table."""

    def __init__(self, path: Path, fps: float) -> None:
        self.path = path
        self.tmp = path.with_name(path.name + ".part")
        self.fh = open(self.tmp, "wb")  # noqa: SIM115 (closed by close)
        self.duration = round(1000.0 / fps)
        self.previous: np.ndarray | None = None
        self.palette: np.ndarray | None = None
        self.table = np.zeros(1 << 24, dtype=np.uint8)
        self.known = np.zeros(1 << 24, dtype=bool)

    def _make_palette(self, rgb: np.ndarray, movie: Movie) -> np.ndarray:
        from PIL import Image

        fixed = [tuple(int(v) for v in c[:3]) for c in movie._lut]
        fixed = list(dict.fromkeys([*fixed, (255, 255, 255), (0, 0, 0)]))[:200]
        # (the last entry is kept for "unchanged": see `add`)
        free = _GIF_UNCHANGED - len(fixed)
        rest = Image.fromarray(rgb).quantize(free, dither=Image.Dither.NONE)
        extra = np.asarray(rest.getpalette()[: 3 * free]).reshape(-1, 3)
        unchanged = np.array([[255, 0, 255]])
        return np.concatenate([np.asarray(fixed), extra, unchanged]).astype(np.uint8)

    def _indices(self, rgb: np.ndarray) -> np.ndarray:
        assert self.palette is not None
        codes = (
            (rgb[..., 0].astype(np.uint32) << 16)
            | (rgb[..., 1].astype(np.uint32) << 8)
            | rgb[..., 2].astype(np.uint32)
        )
        new = np.unique(codes[~self.known[codes]])
        if len(new):
            colours = np.stack([(new >> 16) & 255, (new >> 8) & 255, new & 255], axis=1)
            pal = self.palette[:_GIF_UNCHANGED].astype(np.int64)
            for start in range(0, len(new), 4096):
                part = colours[start : start + 4096].astype(np.int64)
                d = ((part[:, None, :] - pal[None, :, :]) ** 2).sum(axis=2)
                self.table[new[start : start + 4096]] = np.argmin(d, axis=1)
            self.known[new] = True
        return self.table[codes]

    def add(self, rgb: np.ndarray, movie: Movie) -> None:
        from PIL import GifImagePlugin, Image

        if self.palette is None:
            self.palette = self._make_palette(rgb, movie)
        palette = self.palette.ravel().tolist()
        index = self._indices(rgb)
        if self.previous is None:
            first = Image.fromarray(index, mode="P")
            first.putpalette(palette)
            header, _ = GifImagePlugin.getheader(first, palette, {"loop": 0, "optimize": False})
            for chunk in header:
                self.fh.write(chunk)
            box = (0, 0, index.shape[1], index.shape[0])
        else:
            changed = index != self.previous
            rows = np.flatnonzero(changed.any(axis=1))
            cols = np.flatnonzero(changed.any(axis=0))
            box = (
                (int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1)
                if len(rows)
                else (0, 0, 1, 1)
            )
        crop = index[box[1] : box[3], box[0] : box[2]].copy()
        params: dict[str, Any] = {"duration": self.duration, "disposal": 1, "optimize": False}
        if self.previous is not None:
            # Within the rectangle too, the pixels that stay are left to the last frame
            # (transparent over it): long runs of one index, which LZW packs to little.
            same = crop == self.previous[box[1] : box[3], box[0] : box[2]]
            crop[same] = _GIF_UNCHANGED
            params["transparency"] = _GIF_UNCHANGED
        part = Image.fromarray(crop, mode="P")
        part.putpalette(palette)
        for chunk in GifImagePlugin.getdata(part, offset=box[:2], **params):
            self.fh.write(chunk)
        self.previous = index

    def close(self) -> None:
        try:
            if self.previous is not None:
                self.fh.write(b";")  # the GIF trailer
        finally:
            self.fh.close()
        if self.previous is not None:
            os.replace(self.tmp, self.path)
        else:
            self.tmp.unlink(missing_ok=True)


def _imageio_ffmpeg():
    try:
        import imageio_ffmpeg
    except ImportError:
        raise ValueError(
            "an .mp4 needs imageio-ffmpeg: pip install 'fractalcrush[movie]' (or write a .gif)"
        ) from None
    return imageio_ffmpeg


class _Mp4Writer:
    """An H.264 MP4 written frame by frame by the ffmpeg that imageio-ffmpeg's wheel carries,
    raw RGB frames piped to it (padded with white to even sides, which yuv420p needs)."""

    def __init__(self, path: Path, fps: float) -> None:
        self.path, self.fps = path, fps
        self.tmp = path.with_name(path.name + ".part.mp4")
        self.proc: Any = None
        self.size: tuple[int, int] | None = None

    def add(self, rgb: np.ndarray, movie: Movie) -> None:  # noqa: ARG002
        import subprocess

        h, w = rgb.shape[:2]
        if self.proc is None:
            self.size = (w + w % 2, h + h % 2)
            cmd = [
                _imageio_ffmpeg().get_ffmpeg_exe(),
                "-y",
                "-loglevel",
                "error",
                "-f",
                "rawvideo",
                "-pix_fmt",
                "rgb24",
                "-s",
                f"{self.size[0]}x{self.size[1]}",
                "-r",
                f"{self.fps:g}",
                "-i",
                "-",
                "-an",
                "-c:v",
                "libx264",
                "-pix_fmt",
                "yuv420p",
                "-crf",
                "18",
                "-movflags",
                "+faststart",
                str(self.tmp),
            ]
            self.proc = subprocess.Popen(
                cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
            )
        assert self.size is not None
        padded = np.full((self.size[1], self.size[0], 3), 255, dtype=np.uint8)
        padded[:h, :w] = rgb
        try:
            self.proc.stdin.write(padded.tobytes())
        except BrokenPipeError:
            self.close()  # raises with ffmpeg's message

    def close(self) -> None:
        if self.proc is None:
            return
        proc, self.proc = self.proc, None
        if not proc.stdin.closed:
            proc.stdin.close()
        err = proc.stderr.read().decode(errors="replace").strip()
        proc.stderr.close()
        if proc.wait() != 0:
            self.tmp.unlink(missing_ok=True)
            raise RuntimeError(f"ffmpeg failed to write {self.path}: {err or proc.returncode}")
        os.replace(self.tmp, self.path)


# -- the command ---------------------------------------------------------------------------
def _extent(text: str) -> tuple[float, float, float, float]:
    import argparse

    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected x0,x1,y0,y1 (four numbers), got {text!r}")
    x0, x1, y0, y1 = values
    if not (x0 < x1 and y0 < y1):
        raise argparse.ArgumentTypeError(f"expected x0 < x1 and y0 < y1, got {text!r}")
    return values  # type: ignore[return-value]


def _positive(text: str) -> int:
    import argparse

    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def add_parser(sub) -> None:
    """The ``animate`` command on the command line's sub-parsers."""
    from .cli.options import _Help

    p = sub.add_parser(
        "animate",
        help="a movie of a run's compression (Figure 12 beside the compression curve, one "
        "frame per chosen increment), from the run's folder alone",
        formatter_class=_Help,
    )
    p.add_argument("dir", type=Path, help="the --out folder of a run")
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        help="the movie to write: a .gif, or an .mp4 (needs the fractalcrush[movie] extra)",
    )
    p.add_argument(
        "--frames",
        type=_positive,
        default=DEFAULT_FRAMES,
        help="frames, spaced evenly in log stress (at most one per increment)",
    )
    p.add_argument("--fps", type=float, default=DEFAULT_FPS, help="frames per second")
    p.add_argument(
        "--dpi",
        type=int,
        default=MOVIE_DPI,
        help="dots per inch of a frame (11 x 5 inches; in [20, 600])",
    )
    p.add_argument(
        "--color-by",
        choices=("order", "coordination"),
        default="order",
        help="colour Figure 12 by size order r, or by co-ordination number C",
    )
    p.add_argument(
        "--extent",
        type=_extent,
        default=None,
        metavar="x0,x1,y0,y1",
        help="the region of Figure 12 (unit: grid of unit area; default the whole sample)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary line")


def _main(args) -> int:
    """``fractalcrush animate DIR --out MOVIE``."""
    import time

    from .cli._common import CHECKPOINT, CliError, _drawing, _sources

    out: Path = args.dir
    if not out.is_dir():
        raise CliError(f"{out}: no such folder" if not out.exists() else f"{out} is a file")
    if args.out.suffix.lower() not in FORMATS:
        raise CliError(f"--out must end in .gif or .mp4, got {str(args.out)!r}")
    start = time.perf_counter()
    with _drawing(out, [args.out], "--out") as run:
        _sources(out, run, {CHECKPOINT: "the movie"})  # of this run, whole
        written = write(
            out,
            args.out,
            frames=args.frames,
            fps=args.fps,
            dpi=args.dpi,
            color_by="size" if args.color_by == "order" else "coordination",
            extent=args.extent,
            progress=not args.quiet and sys.stderr.isatty(),
        )
    if not args.quiet:
        print(
            f"fractalcrush: wrote {args.out} ({written} frames, "
            f"{args.out.stat().st_size / 1e6:.2f} MB) in {time.perf_counter() - start:.1f} s"
        )
    return 0
