"""The crush as a movie: Figure 12 at each chosen increment beside the compression curve (the
void ratio of Figure 13(e) against log stress) with the current point marked, and the stress,
the triangle count and the fractal dimension written on each frame; the first frame is the
grid before any crushing (increment 0). `animate` returns a `FuncAnimation`; `write` writes a
GIF through Pillow's ``save_all`` or an MP4 through imageio-ffmpeg's ``write_frames``.

A frame costs what changed since the last: the tree keeps its elements in the order of their
splits, so the sample after increment ``k`` is the prefix of its first ``E_k`` elements, and
the engine paints the new leaves (``E_(k-1) .. E_k``) over the last frame's picture
(``Engine.paint``, beside `Sample.raster`): children exactly cover their parent and are finer,
so they win its pixels. Coloured by co-ordination, the sample as it was (`Sample.replay`)
gives the triangles whose ``C`` grew, painted again. One colour map and one norm serve the
whole movie (the final sample's range: orders and a survivor's ``C`` only grow).
"""

from __future__ import annotations

import itertools
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..history import DEFAULT_E0, check_increments, default_k
from . import _toolkit as tk
from .panels import void_ratio

if TYPE_CHECKING:
    import matplotlib.animation
    from matplotlib.figure import Figure

    from ..history import History
    from ..sample import Sample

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
    """The increments ``k`` (0 … n: the state after ``k`` increments) of `frames` frames: the
    grid before any crushing (0) first, then the others spaced evenly in log stress from the
    first increment to the last (for each stress so spaced, the first increment reaching it,
    moved on to the next where two would show the same). One frame: the last increment.
    All of 0 … n when ``frames > n``."""
    if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 1:
        raise ValueError(f"frames must be an integer >= 1, got {frames!r}")
    tk.require_increments(history)
    n = len(history)
    if frames > n:
        return np.arange(0, n + 1)
    if frames == 1:
        return np.array([n])
    rest = frames - 1
    log_s = np.log(np.maximum.accumulate(history.stress))
    chosen = np.searchsorted(log_s, np.linspace(log_s[0], log_s[-1], rest), side="left")
    chosen[-1] = n - 1
    # distinct and in order, each leaving room for those after it
    for j in range(1, rest):
        chosen[j] = max(chosen[j], chosen[j - 1] + 1)
    for j in range(rest - 1, -1, -1):
        chosen[j] = min(chosen[j], n - 1 - (rest - 1 - j))
    return np.concatenate([[0], chosen.astype(np.int64) + 1])


def read_run_folder(folder: Sample | str | os.PathLike) -> tuple[Sample, float, float]:
    """(sample, K, e0) of a run folder: its ``checkpoint.fcs``, and eq. (10)'s K and e0 from
    its ``run.json`` (read through the guarded reader: a FIFO or a device there is refused,
    not waited on). A `Sample` is taken as it is, with the default K and e0."""
    from .._files import read_json
    from ..history import eq10_fields
    from ..sample import Sample

    if isinstance(folder, Sample):
        return folder, default_k(folder.dimension), DEFAULT_E0
    if not isinstance(folder, (str, os.PathLike)):
        raise TypeError(f"expected a Sample or the folder of a run, got {type(folder).__name__}")
    out = Path(folder)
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
    k = derived.get("k", default_k(sample.dimension))
    e0 = derived.get("e0", DEFAULT_E0)
    return sample, float(k), float(e0)


class Movie:
    """The frames of a movie of `sample`'s compression, drawn one after another into one
    matplotlib figure (`figure`) by updating its artists: `show` (k) paints the picture for
    increment ``k`` over the last one and moves the curve's marker and the text; ``values``
    is then that picture as `Sample.raster` gives it (size order or C per pixel, −1 where none).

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
        if color_by not in ("size", "coordination"):
            raise ValueError(f"color_by must be 'size' or 'coordination', got {color_by!r}")
        if isinstance(dpi, bool) or not isinstance(dpi, (int, np.integer)) or not 20 <= dpi <= 600:
            raise ValueError(f"dpi must be an integer in [20, 600] dots per inch, got {dpi!r}")
        history = sample.history
        tk.require_increments(history)
        if sample.dimension == 3:
            raise ValueError(
                "a movie draws the plane grid's Figure 12; a block of tetrahedra is drawn by its "
                "sections (plot.figure12_sections), frame by frame with Sample.replay"
            )
        self.sample, self.history, self.color_by, self.dpi = sample, history, color_by, dpi
        self.ends = sample.increment_elements()  # E_k: the elements after increment k
        self.window = tk.window(sample, extent)
        self.x = history.stress / tk.sigma0(history)
        k = default_k(history.dimension) if k is None else k
        self.e = history._void_ratio(k, e0)
        self._lut, mappable, (self.lo, self.hi) = tk.colour_table(sample, color_by)
        if figure is None:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            figure = Figure(figsize=MOVIE_SIZE)
            FigureCanvasAgg(figure)
        self.figure = figure
        self.figure.set_dpi(dpi)  # (before the layout: the picture's pixels follow from it)
        self._layout(mappable, k, e0)
        self._restart()
        self._asked = 0  # the increment `Sample.replay` goes to next: the frame shown
        #: Coloured by C: the triangles of the last frame painted again because their C grew.
        self.repainted = 0
        self.shown: int | None = None

    # -- the figure, laid out once ---------------------------------------------------------
    def _layout(self, mappable, k: float, e0: float) -> None:
        fig, s, h = self.figure, self.sample, self.history
        gs = fig.add_gridspec(1, 2, width_ratios=(1.15, 1.0))
        self.ax = ax = fig.add_subplot(gs[0])
        self.curve_ax = cax = fig.add_subplot(gs[1])
        self.image = ax.imshow(
            np.zeros((1, 1, 4), dtype=np.uint8),
            origin="lower",
            extent=self.window,
            interpolation="nearest",
        )
        cb = tk.over_picture(ax, s, self.window, mappable, self.color_by, self.lo, self.hi)
        self.colorbar = cb.ax
        void_ratio(h, cax, k=k, e0=e0, snapshots=False)
        cax.get_lines()[0].set_color("0.72")
        (self.path,) = cax.plot([], [], "-", color="black", lw=1.8, label="so far")
        (self.marker,) = cax.plot([], [], "o", color="tab:red", ms=8, zorder=5, gid=MARKER_GID)
        cax.set_title("compression curve (Figure 13(e))", loc="left", fontsize="medium")
        title = (
            f"Figure 12: {s.grid[0]} × {s.grid[1]} grid, {tk.model_text(s.parameters())}, "
            f"seed {s.seed}" + (", wrap-around" if s.boundary == "periodic" else "")
        )
        ax.set_title(tk.wrap(title, 56), loc="left", fontsize="medium")
        legend = ax.get_legend()
        if legend is not None:  # the materials' key, clear of the x label
            legend.set_bbox_to_anchor((0.5, -0.13), transform=ax.transAxes)
        self.state = fig.text(
            0.5, 0.975, "", ha="center", va="top", fontsize="x-large", gid=STATE_GID
        )
        # Lay out once, then freeze: every frame has the same artists in the same places.
        # (wspace: room between the colour bar's label and the curve's axis label)
        fig.set_layout_engine("constrained", rect=(0, 0, 1, 0.93), wspace=0.12)
        fig.canvas.draw()
        fig.set_layout_engine("none")
        box = ax.get_window_extent()
        self.pixels = (max(1, round(box.width)), max(1, round(box.height)))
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

    def _restart(self) -> None:
        """Back to the initial grid: the engine's working keys of `Sample.raster` (uint64 per
        pixel, row 0 at the base), painted frame over frame, and no replay."""
        self._keys = np.zeros((self.pixels[1], self.pixels[0]), dtype=np.uint64)
        self._end = 0  # elements painted so far: the prefix ..end
        self._replay: Any = None
        self._coordination: np.ndarray | None = None

    def _paint_prefix(self, sample: Sample, end: int) -> None:
        """The leaves of the prefix ``..end`` made since the last call (``sample``: the final
        sample, or the sample as it was then)."""
        sample._engine.paint(self._keys, self.window, self._end, int(end), None)
        self._end = int(end)

    # -- one frame ---------------------------------------------------------------------------
    def state_text(self, k: int) -> str:
        """What frame ``k`` says: the stress, the triangles and D after increment ``k`` (at 0:
        the grid before any crushing)."""
        h = self.history
        if k == 0:
            n0 = len(self.sample.initial_triangles())
            return f"before any crushing     {n0:,} triangles     (increment 0 of {len(h)})"
        fit = h.fractal_dimension(k - 1)
        d = f"D = {fit.dimension:.2f}" if fit.is_fractal else "D: no fractal range"
        return (
            f"σ/σ₀ = {self.x[k - 1]:.4g}     {int(h.n_triangles[k - 1]):,} triangles     "
            f"{d}     (increment {k} of {len(h)})"
        )

    def show(self, k: int) -> None:
        """Draw the state after increment ``k`` (0 … n) into the figure's artists."""
        n = len(self.history)
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k <= n:
            raise ValueError(f"increment must be an integer in [0, {n}], got {k!r}")
        k = int(k)
        if self.shown is not None and k < self.shown:
            self._restart()
        # what `Sample.raster` returns: the size order (or C) per pixel, −1 where none
        keys = self._keys
        if self.color_by == "size":
            self._paint_prefix(self.sample, self.ends[k])
            values = (keys >> np.uint64(32)).astype(np.int64) - 1
        else:
            self._paint_replayed(k)
            values = (keys & np.uint64(0xFFFF_FFFF)).astype(np.int64)
            values[keys == 0] = -1
        self.values = values
        self.image.set_data(tk.coloured(self._lut, values))
        self.path.set_data(self.x[:k], self.e[:k])
        self.marker.set_data(self.x[max(k - 1, 0) : k], self.e[max(k - 1, 0) : k])
        self.state.set_text(self.state_text(k))
        self.shown = k

    def _paint_replayed(self, k: int) -> None:
        """Coloured by C: the sample as it was after increment ``k`` (`Sample.replay`), its new
        leaves and those whose C grew since the last frame."""
        from .._core import IN_SAMPLE

        if self._replay is None:
            # (increments asked one at a time: an endless iterator of the frame to show next)
            self._replay = iter(self.sample.replay(iter(lambda: self._asked, None)))
        self._asked = k
        then = next(self._replay)  # (the one replayed sample, advanced in place to k)
        first = self._end
        if self._coordination is not None:
            now = then.coordination[:first]
            in_sample = then.flags[:first] == IN_SAMPLE
            grew = np.flatnonzero((now != self._coordination) & in_sample)
            if len(grew):
                self.repainted = then._engine.paint(self._keys, self.window, 0, 0, grew)
            else:
                self.repainted = 0
        self._paint_prefix(then, self.ends[k])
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
    ``HTML(anim.to_jshtml())``; ``anim.save("crush.gif")`` holds every frame in memory).

    `sample_or_dir` is a compressed plane sample, or the folder of a run (its
    ``checkpoint.fcs``, and eq. (10)'s K and e0 from its ``run.json``). `frames`: the grid
    before any crushing, then the rest spaced evenly in log stress (`frame_increments`), unless
    `increments` (ascending, 0 … n) are given. `fps` in [0.1, 100] frames per second; `dpi` in
    [20, 600] (a frame is 11 × 5 inches: 1100 × 500 pixels at 100 dpi; Figure 12 is drawn at
    the pixels it fills). `color_by`: "size" (order ``r``) or "coordination" (``C``, log scale,
    through `Sample.replay`). `extent`: the region of Figure 12, (x0, x1, y0, y1) in the unit
    of the grid of unit area. ``anim.movie`` is the `Movie` drawing the frames (``shown``: the
    increment on show; ``state_text(k)``: what frame ``k`` says). A block of tetrahedra is a
    ValueError.
    """
    from matplotlib.animation import FuncAnimation

    sample, k, e0 = read_run_folder(sample_or_dir)
    incs = _chosen(sample.history, frames, increments)
    fps = _fps(fps)
    fig = tk.pyplot().figure(figsize=MOVIE_SIZE)
    movie = Movie(sample, k=k, e0=e0, color_by=color_by, extent=extent, dpi=dpi, figure=fig)

    def update(inc):
        movie.show(int(inc))
        return (movie.image, movie.path, movie.marker, movie.state)

    anim = FuncAnimation(
        fig, update, frames=list(incs), interval=1000.0 / fps, cache_frame_data=False
    )
    anim.movie = movie  # type: ignore[attr-defined]
    return anim


def _chosen(history: History, frames: int, increments: Any) -> np.ndarray:
    if increments is None:
        return frame_increments(history, frames)
    return check_increments(increments, len(history))


def _fps(fps: Any) -> float:
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not 0.1 <= fps <= 100:
        raise ValueError(f"fps must be a number in [0.1, 100] frames per second, got {fps!r}")
    return float(fps)


def check_out(out: str | os.PathLike) -> Path:
    """The movie's path checked before any frame is drawn: a ``.gif`` or ``.mp4`` in an
    existing folder, not a folder itself."""
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise ValueError(f"out must end in .gif or .mp4, got {str(out)!r}")
    if out.is_dir():
        raise ValueError(f"out: {out} is a folder; give the movie's file name")
    if not out.parent.is_dir():
        raise ValueError(f"out: {out.parent} is not a folder to write {out.name} into")
    return out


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
    """Write the movie of `animate` (same parameters) to `out`: a ``.gif`` (Pillow's
    ``save_all``, on frames mapped to one palette that holds every colour of the colour map
    exactly, so a colour means one size order in every frame) or an ``.mp4`` (H.264 by
    imageio-ffmpeg's ``write_frames``: ``pip install fractalcrush[movie]``). Written to a
    temporary name and renamed when complete. `progress`: a tqdm bar on stderr. Returns the
    frames written.

    Memory: an MP4 streams, one frame at a time; Pillow keeps a GIF's frames (one byte a
    pixel, cropped to what changed) until it writes them, about 60 MB for 240 frames of
    1100 × 500 pixels (docs/howto/movie.md)."""
    from tqdm import tqdm

    from .._files import tmp_name

    out = check_out(out)
    fps = _fps(fps)
    if out.suffix.lower() == ".mp4":
        _imageio_ffmpeg()  # before the work, not after it
    sample, k, e0 = read_run_folder(sample_or_dir)
    incs = _chosen(sample.history, frames, increments)
    movie = Movie(sample, k=k, e0=e0, color_by=color_by, extent=extent, dpi=dpi)

    def rendered():
        for inc in incs:
            movie.show(int(inc))
            yield movie.frame()
            bar.update()

    tmp = tmp_name(out)
    with tqdm(total=len(incs), unit="frame", desc="animating", disable=not progress) as bar:
        try:
            if out.suffix.lower() == ".gif":
                _write_gif(tmp, rendered(), fps, movie._lut)
            else:
                _write_mp4(tmp, rendered(), fps)
            os.replace(tmp, out)
        finally:
            tmp.unlink(missing_ok=True)
    return len(incs)


def _write_gif(path: Path, frames, fps: float, lut: np.ndarray) -> None:
    """Pillow's ``save_all`` on palette frames: the palette holds the colour map's colours,
    white and black exactly, and the first frame's other colours (text, curves) by Pillow's
    quantiser; each pixel takes its own colour's index, or the nearest (anti-aliasing)."""
    from PIL import Image

    first = next(frames)
    fixed = list(
        dict.fromkeys([tuple(int(v) for v in c[:3]) for c in lut] + [(255, 255, 255), (0, 0, 0)])
    )[:200]
    extra = Image.fromarray(first).quantize(256 - len(fixed), dither=Image.Dither.NONE)
    rest = np.asarray(extra.getpalette()[: 3 * (256 - len(fixed))]).reshape(-1, 3)
    palette = np.concatenate([np.asarray(fixed), rest]).astype(np.int64)
    flat = palette.astype(np.uint8).ravel().tolist()

    def indexed(rgb: np.ndarray) -> Image.Image:
        code = (rgb.astype(np.int32) * np.array([65536, 256, 1], np.int32)).sum(axis=2)
        colours, where = np.unique(code, return_inverse=True)
        rgb_u = np.stack([colours >> 16, (colours >> 8) & 255, colours & 255], axis=1)
        nearest = ((rgb_u[:, None, :] - palette[None, :, :]) ** 2).sum(axis=2).argmin(axis=1)
        im = Image.fromarray(nearest.astype(np.uint8)[where.reshape(code.shape)], mode="P")
        im.putpalette(flat)
        return im

    indexed(first).save(
        path,
        format="GIF",
        save_all=True,
        append_images=(indexed(rgb) for rgb in frames),
        duration=round(1000.0 / fps),
        loop=0,
        optimize=False,
    )


def _imageio_ffmpeg():
    try:
        import imageio_ffmpeg
    except ImportError:
        raise ValueError(
            "an .mp4 needs imageio-ffmpeg: pip install 'fractalcrush[movie]' (or write a .gif)"
        ) from None
    return imageio_ffmpeg


def _write_mp4(path: Path, frames, fps: float) -> None:
    """imageio-ffmpeg's ``write_frames``: H.264 at crf 18, frames padded with white to even
    sides (which yuv420p needs)."""
    first = next(frames)
    h, w = first.shape[:2]
    size = (w + w % 2, h + h % 2)
    writer = _imageio_ffmpeg().write_frames(
        str(path),
        size,
        fps=fps,
        codec="libx264",
        quality=None,
        macro_block_size=2,
        ffmpeg_log_level="error",
        output_params=["-crf", "18", "-movflags", "+faststart", "-f", "mp4"],
    )
    writer.send(None)
    try:
        for rgb in itertools.chain([first], frames):
            padded = np.full((size[1], size[0], 3), 255, dtype=np.uint8)
            padded[:h, :w] = rgb
            writer.send(padded)
    finally:
        writer.close()
