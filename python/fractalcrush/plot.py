"""Matplotlib figures of a sample and of its compression: the paper's Figure 12 (the pattern of
fractured triangles) and the seven panels of Figure 13 (particle-size distributions, void ratio,
uniformity coefficient and d10 against stress).

The engine never imports this module, and it imports matplotlib only inside its functions. Each
panel function takes ``ax=None`` (a new figure and axes when None) and returns the axes; the
``figure*`` functions return a `matplotlib.figure.Figure`. Nothing calls ``plt.show()``.

`figure13` also takes a ``history.npz`` or a run folder (what ``fractalcrush run`` wrote), and
`figure_sweep` a sweep's store folder or a summary/runs file, so that figures can be drawn again
without re-running; ``fractalcrush plot DIR`` does it for a run folder.

Units: lengths are in the engine's unit, in which the grid has unit area (so a square grid has
side 1 and the initial triangles have equal sides ``d0 = 1 / sqrt(i j)``); the size axes show
``d / d0`` unless ``relative=False``. Stress is shown as ``σ / σ0``.

>>> from fractalcrush import Sample, plot
>>> s = Sample(seed=0)
>>> h = s.compress(until_triangles=130_000)
>>> plot.figure12(s).savefig("fig12.png", dpi=200)  # doctest: +SKIP
>>> plot.figure13(h).savefig("fig13.png")  # doctest: +SKIP
"""

from __future__ import annotations

import json
import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .history import DEFAULT_E0, default_k

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .history import History
    from .sample import Sample

__all__ = [
    "GRID_EDGE_LIMIT",
    "MATERIAL_LEGEND_LIMIT",
    "PICTURE_LINE_LIMIT",
    "RASTER_PIXELS",
    "VECTOR_LIMIT",
    "Picture",
    "d10",
    "figure12",
    "figure13",
    "figure_sweep",
    "fracture_pattern",
    "log_number_larger",
    "log_percent_larger",
    "percent_larger_by_number",
    "percent_smaller_by_mass",
    "uniformity_coefficient",
    "void_ratio",
]

#: Colormap of the snapshot curves, sampled from light (low stress) to dark (high stress), so
#: that the last snapshot, the one the fractal dimension is fitted to, stands out.
SNAPSHOT_CMAP = "viridis"
_SNAPSHOT_RANGE = (0.85, 0.0)

#: The labels are plain Unicode, not mathtext: the first mathtext label of a process builds
#: its parser (pyparsing), which cost a third of the time Figure 13 took to save.
_STRESS_LABEL = "macroscopic stress σ/σ₀ (log scale)"
_FIT_GID = "fractal-fit"
_VOID_END_GID = "void-ratio-end"


# -- helpers --------------------------------------------------------------------------------
def _pyplot():
    import matplotlib.pyplot as plt

    return plt


def _new_axes(ax: Axes | None, figsize: tuple[float, float] = (6.0, 4.5)) -> Axes:
    if ax is not None:
        return ax
    _, ax = _pyplot().subplots(figsize=figsize, layout="constrained")
    return ax


def _history_of(source: Any) -> tuple[History, dict]:
    """The history to draw and eq. (10)'s ``k``, ``e0`` recorded with it (empty when none is):
    `source` is a `History`, a `Sample` (its history), a ``history.npz`` (`History.load`;
    its ``k`` and ``e0``) or a run folder (its ``history.npz``)."""
    from .history import History

    if isinstance(source, History):
        return source, {}
    if not isinstance(source, (str, os.PathLike)):
        history = getattr(source, "history", None)
        if isinstance(history, History):
            return history, {}
        raise TypeError(
            "expected a History, a Sample, a history.npz or a run folder, got "
            f"{type(source).__name__}"
        )
    path = Path(source)
    if path.is_dir():
        path = path / "history.npz"
    if not path.exists():
        raise FileNotFoundError(
            f"{path}: no such file (a history.npz, or the folder of a run holding one)"
        )
    history = History.load(path)
    import numpy as np

    with np.load(path) as npz:
        derived = {key: float(npz[key]) for key in ("k", "e0") if key in npz.files}
    return history, derived


def _require_increments(history: History) -> None:
    if len(history) == 0:
        raise ValueError("the history has no increments: compress the sample first")


def _sigma0(history: History) -> float:
    """The stress unit of the axes: σ0, or with several materials the least σ0 among the
    initial triangles that are not voids."""
    p = history.parameters
    s0 = p.get("sigma0", 1.0)
    if isinstance(s0, list):
        voids = set(p.get("voids", ()))
        return float(min(v for k, v in enumerate(s0) if k not in voids))
    return float(s0)


def _model_text(p: dict) -> str:
    """``m = 5, a = 4`` from `Sample.parameters`, or for several materials each distinct set
    of the initial triangles that are not voids (with σ0 where it differs between them)."""
    m, a, s0 = p.get("m", float("nan")), p.get("a", float("nan")), p.get("sigma0", 1.0)
    if not isinstance(m, list):
        return f"m = {m:g}, a = {a:g}"
    voids = set(p.get("voids", ()))
    sets = sorted({(m[k], a[k], s0[k]) for k in range(len(m)) if k not in voids})
    sigma = len({x[2] for x in sets}) > 1
    text = "; ".join(
        f"m = {x:g}, a = {y:g}" + (f", σ0 = {z:g}" if sigma else "") for x, y, z in sets
    )
    return f"{len(sets)} material{'' if len(sets) == 1 else 's'}: {text}"


def _snapshot_colors(n: int) -> np.ndarray:
    import matplotlib

    cmap = matplotlib.colormaps[SNAPSHOT_CMAP]
    lo, hi = _SNAPSHOT_RANGE
    return cmap(np.linspace(lo, hi, n)) if n > 1 else cmap([hi])


def _snapshot_label(history: History, increment: int) -> str:
    return f"σ/σ₀ = {history.stress[increment] / _sigma0(history):.3g}"


def _snapshots(history: History):
    """``(increment, colour, label, populated)`` for each snapshot, ``populated`` the mask of
    the size orders holding at least one triangle (the only classes drawn)."""
    _require_increments(history)
    incs = history.snapshot_increments
    for inc, color in zip(incs, _snapshot_colors(len(incs)), strict=False):
        inc = int(inc)
        yield inc, color, _snapshot_label(history, inc), history.counts(inc) > 0


def _size_axis(history: History, d: np.ndarray, relative: bool) -> np.ndarray:
    return d / history.d0 if relative else d


def _size_label(relative: bool, log2: bool = False) -> str:
    if relative:
        return "log₂(d/d₀)" if log2 else "particle size d/d₀ (log scale)"
    unit = "length unit: grid of unit area"
    return f"log₂ d ({unit})" if log2 else f"particle size d ({unit}; log scale)"


def _integer_ticks(axis) -> None:
    from matplotlib.ticker import MaxNLocator

    axis.set_major_locator(MaxNLocator(integer=True, steps=[1, 2, 5, 10]))


def _log_stress_axis(ax: Axes) -> None:
    """Stress on a log scale, labelled at 1, 2, 5 per decade. No minor ticks: each tick is
    a handful of artists (two lines, two labels), and the minor ones were most of those
    Figure 13 made."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator

    ax.set_xscale("log")
    ax.xaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.set_xlabel(_STRESS_LABEL)


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _power_of_ten(x: float, _pos=None) -> str:
    """``10⁻³`` at a decade, else the value (``0.5``): a log axis's labels in Unicode
    (matplotlib's default labels are mathtext, whose parser costs a few tenths of a second
    to build)."""
    e = np.log10(x) if x > 0 else np.nan
    if not np.isfinite(e) or abs(e - round(e)) > 1e-9:
        return f"{x:g}"
    return "1" if round(e) == 0 else "10" + str(int(round(e))).translate(_SUPERSCRIPT)


def _log_size_axis(ax: Axes, lo: float, hi: float) -> None:
    """Sizes from `lo` to `hi` on a log scale: labelled at the decades, or at 1, 2, 5 per
    decade when they span less than two. No minor ticks (as on the stress axes: they were
    most of the ticks of Figure 13, and each tick costs a handful of artists)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator

    ax.set_xscale("log")
    subs = (1.0,) if hi > 100.0 * lo else (1.0, 2.0, 5.0)
    ax.xaxis.set_major_locator(LogLocator(base=10.0, subs=subs))
    ax.xaxis.set_major_formatter(FuncFormatter(_power_of_ten))
    ax.xaxis.set_minor_locator(NullLocator())


def _mark_snapshots(ax: Axes, history: History, x: np.ndarray, y: np.ndarray) -> None:
    """Dots on a curve against stress at the snapshots of panels (a)-(d), in their colours."""
    incs = history.snapshot_increments
    ax.scatter(x[incs], y[incs], c=_snapshot_colors(len(incs)), s=22, zorder=3, linewidths=0)


def _wrap(text: str, width: int) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width))


def _legend(ax: Axes, loc: str, **kw: Any) -> None:
    ax.legend(loc=loc, fontsize="small", frameon=False, handlelength=1.8, **kw)


# -- Figure 12 ------------------------------------------------------------------------------
#: Up to this many in-sample triangles Figure 12 is drawn exactly, one polygon per triangle;
#: above it as a picture from the engine (`Sample.raster`), whose cost grows with the
#: triangles plus the pixels and needs no Python object per triangle.
VECTOR_LIMIT = 200_000

#: Pixels along the longer side of the window in a raster drawing (by default).
RASTER_PIXELS = 1400

#: The edges of the initial grid are overlaid on a raster drawing up to this many initial
#: triangles (beyond it they would cover the picture).
GRID_EDGE_LIMIT = 20_000

#: Widest line, in pixels of the output, at which the one-path drawing of the triangles'
#: edges (``one_path``, what the command line draws) saved to a raster format (PNG) is the
#: engine's picture of it (`Sample.edge_coverage`: the ink of every stroke per pixel) rather
#: than Agg's stroking of every edge. Measured on the paper's scene, 0.1 pt lines, at 72-600
#: dpi (lines 0.1-0.83 pixels wide): within 0.1-0.7 grey levels of the strokes on average,
#: 99 % of the pixels within 1-16 levels, at most 1 % off by more than 16
#: (docs/performance.md). Wider lines are stroked: the picture leaves out the joins of the
#: segments, which grow with the width. The drawings with a face per triangle are always
#: vectors: each face covers part of the earlier triangles' edges, which summed ink does not
#: reproduce (3.4 levels off on average, 7 % of the pixels by more than 16).
PICTURE_LINE_LIMIT = 1.0


def _check_extent(extent) -> tuple[float, float, float, float] | None:
    if extent is None:
        return None
    try:
        x0, x1, y0, y1 = (float(v) for v in extent)
    except (TypeError, ValueError):
        raise ValueError(f"extent must be (x0, x1, y0, y1), got {extent!r}") from None
    if not all(np.isfinite((x0, x1, y0, y1))) or not (x0 < x1 and y0 < y1):
        raise ValueError(f"extent must be finite with x0 < x1 and y0 < y1, got {extent!r}")
    return x0, x1, y0, y1


def _colour_scale(color_by: str, cmap: Any, lo: int, hi: int):
    """(colormap, norm, colour-bar label) of a Figure 12 coloured by size order (one colour
    per order present) or by co-ordination (log scale)."""
    import matplotlib
    from matplotlib.colors import BoundaryNorm, LogNorm

    if color_by == "size":
        # turbo: neighbouring orders get distinct hues even with 20-30 orders present
        cm = matplotlib.colormaps[cmap or "turbo"] if not hasattr(cmap, "N") else cmap
        cm = cm.resampled(hi - lo + 1)
        norm = BoundaryNorm(np.arange(lo - 0.5, hi + 1.0), cm.N)
        return cm, norm, "size order r   (d/d₀ = 2^(−r/2))"
    cm = matplotlib.colormaps[cmap or "plasma"] if not hasattr(cmap, "N") else cmap
    return cm, LogNorm(vmin=3, vmax=max(hi, 4)), "co-ordination number C (log scale)"


def _colour_bar(ax: Axes, mappable, color_by: str, label: str, lo: int, hi: int) -> None:
    from matplotlib.ticker import FixedLocator, FuncFormatter

    cb = ax.figure.colorbar(mappable, ax=ax, shrink=0.85, pad=0.02)
    cb.set_label(label)
    if color_by == "size":
        step = max(1, int(np.ceil((hi - lo + 1) / 12)))
        cb.set_ticks(np.arange(lo, hi + 1, step))
        cb.minorticks_off()
    else:
        hi = max(hi, 4)
        ticks = [t for t in (3, 4, 5, 6, 8, 10, 20, 50, 100, 200, 500, 1000) if t <= hi]
        cb.ax.yaxis.set_major_locator(FixedLocator(ticks))
        cb.ax.yaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
        cb.ax.yaxis.set_minor_locator(FixedLocator([]))


def _initial_grid_edges(ax: Axes, vertices: np.ndarray, linewidth: float) -> None:
    from matplotlib.collections import PolyCollection

    if len(vertices) == 0:
        return
    ax.add_collection(
        PolyCollection(
            vertices,
            closed=True,
            facecolors="none",
            edgecolors="white",
            linewidths=linewidth,
            alpha=0.6,
            gid="initial-grid",
        ),
        autolim=False,
    )


def fracture_pattern(
    sample: Sample | Picture,
    ax: Axes | None = None,
    *,
    color_by: str | None = None,
    cmap: Any = None,
    linewidth: float | None = None,
    edgecolor: Any = "black",
    facecolor: Any = "white",
    colorbar: bool = True,
    void_color: Any = "0.25",
    extent: tuple[float, float, float, float] | None = None,
    raster: bool | None = None,
    pixels: int | tuple[int, int] | None = None,
    one_path: bool = False,
    engine_picture: bool | None = None,
    **kwargs: Any,
) -> Axes:
    """The pattern of fractured triangles (the paper's Figure 12).

    Up to `VECTOR_LIMIT` triangles (or with ``raster=False``) every in-sample triangle is drawn
    as one `matplotlib.collections.PolyCollection` straight from `Sample.vertices` (the paths
    are in the order of `Sample.leaves`). Above it (or with ``raster=True``) the engine draws a
    picture (`Sample.raster`): each pixel takes the size order (or co-ordination) of the
    triangle under its centre, a pixel holding triangles finer than itself the finest order
    among them, shown with `imshow` and a colour bar, the edges of the initial grid overlaid
    in white; its cost grows with the triangles plus the pixels, about 1 s per 10^7 triangles.

    Parameters
    ----------
    sample : Sample or Picture
        A `Picture` (taken from a sample by `Picture.of`) is drawn as the raster drawing of
        its sample; it brings its own region, pixels and colouring.
    ax : Axes, optional
    color_by : None, "size" or "coordination"
        None: white faces (the paper's figure; a raster drawing, which has no edges to show,
        then colours by size). "size": by size order ``r`` (``d/d0 = 2^(−r/2)``), one colour
        per order. "coordination": by the co-ordination number ``C`` on a log colour scale (a
        few large survivors reach C of a few hundred while most triangles have 3 to 6).
    cmap : colormap or name, optional
        Defaults: "turbo" for size, "plasma" for coordination.
    linewidth, edgecolor, facecolor
        Vector drawing: edges (black; 0.15 pt, 0.1 pt with `one_path`, or 0.05 pt when
        coloured) and the face colour
        used when ``color_by`` is None. Raster drawing: ``linewidth`` is that of the initial
        grid's edges (0.4 pt).
    colorbar : bool
        Add a colour bar when colouring.
    extent : (x0, x1, y0, y1), optional
        Draw only this region (unit: grid of unit area), at full detail: a raster drawing puts
        all its pixels in the region.
    raster : bool, optional
        Force the drawing (None: vector up to `VECTOR_LIMIT` triangles, raster above).
    pixels : int or (width, height), optional
        Raster size; an int is the longer side (default `RASTER_PIXELS`), the other follows
        the region's aspect ratio.
    void_color
        Face colour of the explicit voids (`Sample.voids`), drawn hatched over the grains in
        either drawing.
    one_path : bool
        Vector drawing with no colouring only: the edges of every triangle as one compound
        path (a `matplotlib.collections.PathCollection` of one path, no faces: the axes'
        white shows through), in place of the collection of triangles. The same exact lines,
        each edge that two triangles share drawn once (in the collection it is drawn twice
        and partly covered by the later triangle's white face), 0.1 pt wide by default for
        about the same ink; about 4x faster to render. The command line draws Figure 12 so,
        in every format.
    engine_picture : bool, optional
        With `one_path` only. None (default): saved to a raster format (PNG) with lines at
        most `PICTURE_LINE_LIMIT` pixels wide, the edges are drawn as the engine's picture of
        the same strokes, pixel for pixel at the output's resolution (`Sample.edge_coverage`),
        in the place of stroking every edge, which is most of the time a PNG takes; they are
        indistinguishable at the output's resolution (see `PICTURE_LINE_LIMIT`). PDF and SVG
        keep the exact vectors. False: always the vectors.
    **kwargs
        Passed to `PolyCollection` (vector) or `imshow` (raster).
    """
    if isinstance(sample, Picture):
        given = {"color_by": color_by, "extent": extent, "pixels": pixels}
        if any(v is not None for v in given.values()):
            raise ValueError(
                f"{', '.join(k for k, v in given.items() if v is not None)}: a Picture brings "
                "its own colouring, region and pixels; take another with Picture.of(sample, ...)"
            )
        picture: Picture | None = sample
        color_by = sample.color_by
    else:
        if color_by not in (None, "size", "coordination"):
            raise ValueError(f"color_by must be None, 'size' or 'coordination', got {color_by!r}")
        if raster is None:
            raster = sample.n_in_sample > VECTOR_LIMIT
        picture = (
            Picture.of(sample, color_by=color_by or "size", extent=extent, pixels=pixels)
            if raster
            else None
        )
        color_by = picture.color_by if picture is not None else color_by
    ax = _new_axes(ax, figsize=(6.5, 6.0) if color_by else (6.0, 6.0))
    if picture is not None:
        x0, x1, y0, y1 = picture.window
        mappable, lo, hi = _raster_pattern(picture, ax, cmap, kwargs)
        _initial_grid_edges(ax, picture.grid_edges, 0.4 if linewidth is None else linewidth)
        voids = picture.voids
        materials = picture.materials
    else:
        i, j = sample.grid
        x0, x1, y0, y1 = _check_extent(extent) or (0.0, i * sample.d0, 0.0, j * sample.d0)
        if one_path and color_by is None:
            mappable, lo, hi = _edges_pattern(
                sample, ax, linewidth, edgecolor, kwargs, engine_picture
            )
        else:
            mappable, lo, hi = _vector_pattern(
                sample, ax, color_by, cmap, linewidth, edgecolor, facecolor, kwargs
            )
        voids = sample.vertices(sample.void_elements())
        materials = _material_outlines(sample)
    _voids(voids, ax, void_color, edgecolor, linewidth)
    # A light tint of each region where the faces are white (over colours it would change
    # what the colour bar says): a region enclosed by another is then told apart too.
    tint = _material_tints(sample) if picture is None and color_by is None else ()
    _outline_materials(materials, ax, tint)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (grid of unit area)")
    ax.set_ylabel("y (grid of unit area)")
    if color_by is not None and colorbar:
        _colour_bar(ax, mappable, color_by, _colour_scale(color_by, cmap, lo, hi)[2], lo, hi)
    return ax


def _edges_pattern(sample, ax, linewidth, edgecolor, kwargs, picture=None):
    """Every triangle's edges as one path (``one_path``): Agg strokes one path of 4 n
    vertices in one pass, where a collection costs a Path object, a transform and a fill per
    triangle."""
    from matplotlib.collections import PathCollection
    from matplotlib.path import Path

    def path() -> list:
        verts = sample.vertices()
        closed = np.concatenate([verts, verts[:, :1]], axis=1).reshape(-1, 2)
        step = np.array([Path.MOVETO, Path.LINETO, Path.LINETO, Path.CLOSEPOLY], Path.code_type)
        return [Path(closed, np.tile(step, len(verts)))]

    coll = _pictured(PathCollection)(
        [],
        facecolors="none",
        edgecolors=edgecolor,
        # 0.1 pt: about the ink of the collection's 0.15 pt edges, which the white faces of
        # later triangles partly cover (pixel-wise on the paper's scene at 150 dpi: median
        # difference 0, 95 % of the pixels within 32 of 255 grey levels)
        linewidths=0.1 if linewidth is None else linewidth,
        gid="triangle-edges",
        **kwargs,
    )
    # (autolim off: the limits are the grid's, and computing them from 4 n vertices is slow)
    ax.add_collection(coll, autolim=False)
    # The path is made when it is first asked for: a PNG drawn as the engine's picture never
    # needs it. In one path, where strokes overlap their coverage adds up (Agg's nonzero rule).
    coll._lazy_paths = path
    # (Clipped to the axes, it takes no part in the layout, which would otherwise measure it.)
    coll.set_in_layout(False)
    coll._picture = _EdgePicture(sample) if picture is not False else None
    return coll, 0, 0


def _vector_pattern(sample, ax, color_by, cmap, linewidth, edgecolor, facecolor, kwargs):
    from matplotlib.collections import PolyCollection

    verts = sample.vertices()
    if linewidth is None:
        linewidth = 0.05 if color_by else 0.15
    coll = PolyCollection(
        verts,
        closed=True,
        facecolors=facecolor,
        edgecolors=edgecolor,
        linewidths=linewidth,
        **kwargs,
    )
    lo = hi = 0
    if color_by is not None:
        leaves = sample.leaves()
        name = "size_orders" if color_by == "size" else "coordination"
        values = getattr(sample, name)[leaves].astype(np.int64)
        if len(values):
            lo, hi = int(values.min()), int(values.max())
        cm, norm, _ = _colour_scale(color_by, cmap, lo, hi)
        coll.set_array(values)
        coll.set_cmap(cm)
        coll.set_norm(norm)
    ax.add_collection(coll, autolim=False)
    return coll, lo, hi


#: The collection classes whose drawing into pixels can be the engine's (`_pictured`).
_PICTURED: dict = {}


def _pictured(base):
    """`base`, a matplotlib collection class, made to draw itself into a raster renderer as
    the engine's picture of it when its ``_picture`` (an `_EdgePicture`) allows; in every
    other case (PDF, SVG, lines too wide) as `base` does."""
    cls = _PICTURED.get(base)
    if cls is None:
        from matplotlib.artist import allow_rasterization

        class Pictured(base):  # type: ignore[misc, valid-type]
            _picture = None
            _lazy_paths = None

            def get_paths(self):
                if self._lazy_paths is not None:
                    make, self._lazy_paths = self._lazy_paths, None
                    self.set_paths(make())
                return super().get_paths()

            @allow_rasterization
            def draw(self, renderer):
                picture = self._picture
                if picture is not None and self.get_visible() and picture.draw(self, renderer):
                    return
                super().draw(renderer)

        Pictured.__name__ = Pictured.__qualname__ = f"Pictured{base.__name__}"
        cls = _PICTURED[base] = Pictured
    return cls


@dataclass(frozen=True, eq=False)
class _EdgePicture:
    """How the engine draws the one-path drawing of `sample`'s edges (``one_path``) into
    pixels: the ink of every stroke per pixel (`Sample.edge_coverage`), summed as Agg sums the
    coverage of the strokes of one path, as the opacity of the edge colour."""

    sample: Any

    def draw(self, coll, renderer) -> bool:
        """Draw `coll` as a picture into `renderer` if it is a raster renderer and the
        drawing can be a picture (one edge colour and width, at most `PICTURE_LINE_LIMIT`
        pixels, data coordinates on linear axes); whether it was drawn."""
        from matplotlib.backends.backend_agg import RendererAgg

        ax = coll.axes
        if not isinstance(renderer, RendererAgg) or ax is None:
            return False
        if hasattr(renderer.draw_image, "__wrapped__"):
            # A draw with the renderer's drawing disabled (savefig's first pass, which places
            # the constrained layout): nothing would be drawn.
            return True
        widths = np.unique(coll.get_linewidth())
        edges = np.unique(coll.get_edgecolor(), axis=0)
        if (
            coll.get_transform() is not ax.transData
            or not ax.transData.is_affine
            or len(widths) != 1
            or len(edges) != 1
            or ax.xaxis_inverted()
            or ax.yaxis_inverted()
        ):
            return False
        width = float(renderer.points_to_pixels(widths[0]))
        if width > PICTURE_LINE_LIMIT:
            return False
        # The whole pixels that the axes touch, and the region of the data they show.
        bb = ax.bbox
        c0, c1 = int(np.floor(bb.x0)), int(np.ceil(bb.x1))
        r0, r1 = int(np.floor(bb.y0)), int(np.ceil(bb.y1))
        if not (0 < c1 - c0 <= 8192 and 0 < r1 - r0 <= 8192):
            return False
        (x0, y0), (x1, y1) = ax.transData.inverted().transform([(c0, r0), (c1, r1)])
        image = np.zeros((r1 - r0, c1 - c0, 4), np.uint8)
        colour = edges[0]
        image[..., :3] = np.round(255.0 * colour[:3])
        if width > 0:
            ink = self.sample.edge_coverage(
                width, pixels=(c1 - c0, r1 - r0), extent=(x0, x1, y0, y1)
            )
            image[..., 3] = np.round(np.minimum(ink, 1.0) * np.float32(255.0 * colour[3]))
        # (Agg's draw_image takes the rows from the bottom up, as they are here)
        gc = renderer.new_gc()
        coll._set_gc_clip(gc)
        renderer.draw_image(gc, c0, r0, image)
        gc.restore()
        return True


@dataclass(frozen=True, eq=False)
class Picture:
    """Figure 12 of a sample as a picture (`Sample.raster`), taken from the sample once by
    `Picture.of`: all that the drawing needs, and none of the arrays. `figure12` and
    `fracture_pattern` draw one as they draw the sample it was taken from, so a large run can
    release its sample before matplotlib is imported and the figures are drawn."""

    values: np.ndarray
    """The raster: size order (or co-ordination) per pixel, row 0 at the base; -1 where no
    triangle is."""
    color_by: str
    window: tuple[float, float, float, float]
    """``(x0, x1, y0, y1)`` of the region drawn (unit: grid of unit area)."""
    grid_edges: np.ndarray
    """Vertices of the initial grid's triangles (none beyond `GRID_EDGE_LIMIT`)."""
    voids: np.ndarray
    """Vertices of the explicit voids."""
    title: str
    """What `figure12` says of the sample (grid, materials, seed, triangles, stress)."""
    materials: tuple = ()
    """``(label, segments)`` of each material's outline (`_material_outlines`)."""

    @classmethod
    def of(
        cls,
        sample: Sample,
        *,
        color_by: str = "size",
        extent: tuple[float, float, float, float] | None = None,
        pixels: int | tuple[int, int] | None = None,
    ) -> Picture:
        """The picture of `sample` (arguments as `fracture_pattern`'s)."""
        if color_by not in ("size", "coordination"):
            raise ValueError(f"color_by must be 'size' or 'coordination', got {color_by!r}")
        i, j = sample.grid
        window = _check_extent(extent) or (0.0, i * sample.d0, 0.0, j * sample.d0)
        x0, x1, y0, y1 = window
        if pixels is None:
            pixels = RASTER_PIXELS
        if isinstance(pixels, (int, np.integer)):
            aspect = (x1 - x0) / (y1 - y0)
            n = int(pixels)
            size = (n, max(1, round(n / aspect))) if aspect >= 1 else (max(1, round(n * aspect)), n)
        else:
            size = tuple(int(v) for v in pixels)
        tri = sample.initial_triangles()
        edges = tri if len(tri) <= GRID_EDGE_LIMIT else tri[:0]
        return cls(
            values=sample.raster(color_by, pixels=size, extent=window),
            color_by=color_by,
            window=window,
            grid_edges=sample.vertices(edges),
            voids=sample.vertices(sample.void_elements()),
            title=_figure12_title(sample, raster=True),
            materials=_material_outlines(sample),
        )


def _raster_pattern(picture: Picture, ax, cmap, kwargs):
    values = picture.values
    present = values[values >= 0]
    lo, hi = (int(present.min()), int(present.max())) if present.size else (0, 0)
    cm, norm, _ = _colour_scale(picture.color_by, cmap, lo, hi)
    from matplotlib.cm import ScalarMappable

    # Coloured here, one byte per channel, with no triangle transparent: drawing an image of
    # values makes matplotlib resample it in floating point, twice the memory of these bytes
    # (a large run draws this next to its sample).
    rgba = cm(norm(values), bytes=True)
    rgba[values < 0] = 0
    ax.imshow(
        rgba,
        origin="lower",
        extent=picture.window,
        interpolation="nearest",
        **kwargs,
    )
    return ScalarMappable(norm=norm, cmap=cm), lo, hi


#: Up to this many materials Figure 12 outlines each material's region and keys it in a
#: legend; a map of more (a mélange of hundreds) would be a legend no one can read.
MATERIAL_LEGEND_LIMIT = 10


def _initial_by_position(sample: Sample) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices, material)`` of the initial triangles by position (the order of `leaves` on
    a new sample, which `material_map` and `voids` follow; voids get material −1)."""
    elements = np.sort(np.concatenate([sample.initial_triangles(), sample.void_elements()]))
    which = np.asarray(sample.material_map).astype(np.int64)
    which[list(sample.voids)] = -1
    return sample.vertices(elements), which


def _material_outlines(sample: Sample) -> tuple:
    """``(label, segments)`` per material of a sample of several (none for one, or beyond
    `MATERIAL_LEGEND_LIMIT`): the edges of its initial triangles that no other initial
    triangle of the same material shares, i.e. the outline of its region, voids excluded."""
    mats = sample.materials
    if not 1 < len(mats) <= MATERIAL_LEGEND_LIMIT:
        return ()
    verts, which = _initial_by_position(sample)
    sigma = len({m.sigma0 for m in mats}) > 1
    out = []
    for k, mat in enumerate(mats):
        edges = verts[which == k][:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2, 2)
        # An edge is keyed by its end points rounded (one grid point computed from two
        # triangles may differ in the last bits), in either direction.
        key = np.round(edges, 9).reshape(-1, 4)
        swap = (key[:, 0] > key[:, 2]) | ((key[:, 0] == key[:, 2]) & (key[:, 1] > key[:, 3]))
        key[swap] = key[swap][:, [2, 3, 0, 1]]
        _, first, count = np.unique(key, axis=0, return_index=True, return_counts=True)
        label = f"material {k + 1}: m = {mat.m:g}, a = {mat.a:g}" + (
            f", σ0 = {mat.sigma0:g}" if sigma else ""
        )
        out.append((label, edges[first[count == 1]]))
    return tuple(out)


def _material_tints(sample: Sample) -> tuple:
    """Vertices of each material's initial triangles (voids excluded), as `_material_outlines`
    orders the materials (none for one material, or beyond `MATERIAL_LEGEND_LIMIT`)."""
    mats = sample.materials
    if not 1 < len(mats) <= MATERIAL_LEGEND_LIMIT:
        return ()
    verts, which = _initial_by_position(sample)
    return tuple(verts[which == k] for k in range(len(mats)))


#: Opacity of the tint of each material's region (`_material_tints`).
_TINT_ALPHA = 0.16


def _outline_materials(materials: tuple, ax, tints: tuple = ()) -> None:
    """Each material's region outlined in its own colour (and tinted with it, when `tints`
    are given), with a legend below the axes. Where two regions meet their outlines are
    dashed in turn, so both colours show."""
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.patches import Patch

    if not materials:
        return
    import matplotlib

    colors = matplotlib.colormaps["tab10"].colors
    n = len(materials)
    dash = 4.0
    handles = []
    for k, (label, segments) in enumerate(materials):
        color = colors[k % len(colors)]
        if tints:
            ax.add_collection(
                PolyCollection(
                    tints[k],
                    facecolors=[(*color, _TINT_ALPHA)],
                    edgecolors="none",
                    gid="material-tint",
                    zorder=3,
                ),
                autolim=False,
            )
        ax.add_collection(
            LineCollection(
                segments,
                colors=[color],
                linewidths=2.2,
                linestyles=[(k * dash, (dash, dash * (n - 1)))],
                gid="material-outline",
                zorder=4,
                clip_on=False,  # (whole on the grid's sides, not half cut by the axes)
            ),
            autolim=False,
        )
        face = (*color, _TINT_ALPHA) if tints else "none"
        handles.append(Patch(facecolor=face, edgecolor=color, lw=2.2, label=label))
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.09),
        ncols=min(n, 2),
        fontsize="small",
        frameon=False,
        title="materials (outlines of their regions)",
        title_fontsize="small",
    )


def _voids(voids: np.ndarray, ax, void_color, edgecolor, linewidth):
    """The voids' own collection, over either drawing, so that colouring the grains never
    colours them (they are not in the sample, so a raster leaves them blank)."""
    from matplotlib.collections import PolyCollection

    if len(voids):
        ax.add_collection(
            PolyCollection(
                voids,
                closed=True,
                facecolors=void_color,
                edgecolors=edgecolor,
                linewidths=0.15 if linewidth is None else linewidth,
                hatch="//",
            ),
            autolim=False,
        )


def figure12(sample: Sample | Picture, fig: Figure | None = None, **kw: Any) -> Figure:
    """The paper's Figure 12, "Pattern of fractured triangles at end of analysis", as a figure:
    `fracture_pattern` (``**kw`` go to it) titled with the number of triangles and the last
    stress (and, for a raster drawing, the pixel size in size orders: a pixel is the size of a
    triangle of the order given)."""
    if isinstance(sample, Picture):
        raster, title = True, sample.title
    else:
        raster = kw.get("raster")
        if raster is None:
            raster = sample.n_in_sample > VECTOR_LIMIT
        title = _figure12_title(sample, raster)
    if fig is None:
        fig = _pyplot().figure(figsize=_figure12_size(kw, raster), layout="constrained")
    ax = fig.add_subplot()
    fracture_pattern(sample, ax=ax, raster=raster, **{k: v for k, v in kw.items() if k != "raster"})
    ax.set_title(title, fontsize="medium")
    return fig


def _figure12_size(kw: dict, raster: bool) -> tuple[float, float]:
    return (7.5, 7.0) if kw.get("color_by") or raster else (7.0, 7.0)


def _write_figure(
    name: str,
    source: Any,
    fh: Any,
    *,
    fmt: str,
    dpi: int,
    k: float,
    e0: float,
    half: int | None = None,
) -> None:
    """Figure 12 (of `source`: a sample or a `Picture`) or 13 (of `source`, a history) into
    the binary file `fh`, as the command line writes them: in figures outside pyplot (no
    pyplot import, no figure manager to close), Figure 12's edges as one path (`one_path`),
    PNG at zlib level 1 (level 6, PIL's default, took a fifth of Figure 13's save for files
    5 % smaller). With `half` (0 or 1), half of Figure 13 as `_write_figure13_half` draws
    it, in rows of its canvas."""
    from matplotlib.figure import Figure as _Figure

    if half is not None:
        return _write_figure13_half(source, half, fh, dpi=dpi, k=k, e0=e0)
    if name == "13" and fmt == "png":
        history, saved = _history_of(source)
        _require_increments(history)
        k = saved.get("k", default_k(history.dimension)) if k is None else k
        e0 = saved.get("e0", DEFAULT_E0) if e0 is None else e0
        return _write_figure13_png(history, fh, dpi=dpi, k=k, e0=e0)

    if name == "12":
        raster = isinstance(source, Picture)
        fig = _Figure(figsize=_figure12_size({}, raster), layout="constrained")
        figure12(source, fig=fig, **({} if raster else {"one_path": True}))
    else:
        fig = _Figure(figsize=FIGURE13_SIZE)
        figure13(source, fig=fig, k=k, e0=e0)
    extra = {"pil_kwargs": _PNG} if fmt == "png" else {}
    fig.savefig(fh, format=fmt, dpi=dpi, **extra)


#: PIL's options for the command line's PNG files.
_PNG = {"compress_level": 1}


def _figure12_title(sample: Sample, raster: bool) -> str:
    h = sample.history
    state = f"{sample.n_in_sample:,} triangles"
    if len(h):
        state += f", σ/σ₀ = {h.stress[-1] / _sigma0(h):.3g}"
    i, j = sample.grid
    title = (
        f"Pattern of fractured triangles at end of analysis\n{i} × {j} grid, "
        f"{_model_text(sample.parameters())}, seed {sample.seed}: {state}"
    )
    if raster:
        title += "\n(a picture: each pixel shows the finest size order under it)"
    return title


# -- Figure 13 ------------------------------------------------------------------------------
def _percentage_panel(history, ax, curve, ylabel, legend_at, relative):
    """Panels (a) and (d): a percentage against d (log scale), one curve per snapshot, only
    populated size classes drawn."""
    lo, hi = np.inf, 0.0
    for inc, color, label, populated in _snapshots(history):
        d, p = curve(inc)
        x = _size_axis(history, d, relative)
        ax.plot(x[populated], p[populated], "o-", color=color, ms=3, lw=1.3, label=label)
        lo, hi = min(lo, x[populated].min()), max(hi, x[populated].max())
    _log_size_axis(ax, lo, hi)
    ax.set_xlabel(_size_label(relative))
    ax.set_ylabel(ylabel)
    ax.set_ylim(-3.0, 103.0)
    ax.set_yticks(np.arange(0, 101, 20))
    if legend_at is not None:
        _legend(ax, legend_at, title="snapshot")
    return ax


def percent_larger_by_number(
    history: History, ax: Axes | None = None, *, relative: bool = True, legend: bool = True
) -> Axes:
    """Figure 13(a): percentage by number of particles at least as large as ``d`` against
    ``d`` (log scale), one curve per snapshot (`History.snapshot_increments`), labelled with
    its stress. Only populated size classes are drawn."""
    return _percentage_panel(
        history,
        _new_axes(ax),
        history.percent_larger_by_number,
        "percentage by number larger than d (%)",
        "lower left" if legend else None,
        relative,
    )


def log_percent_larger(
    history: History,
    ax: Axes | None = None,
    fit: tuple[int, int] | bool | None = None,
    *,
    relative: bool = True,
    legend: bool = True,
) -> Axes:
    """Figure 13(b): ``log2`` of the percentage by number larger than ``d`` against
    ``log2 d``, one curve per snapshot, with the power law fitted to the last snapshot by
    `History.fractal_dimension` (``fit`` = its size-order range; None: its default; False:
    no fit line). The line's slope is ``−D``; its legend entry reads ``D = 1.33 (orders
    0..9)``."""
    ax = _new_axes(ax)
    last = None
    for inc, color, label, populated in _snapshots(history):
        d, p = history.percent_larger_by_number(inc)
        x = np.log2(_size_axis(history, d, relative))
        ax.plot(x[populated], np.log2(p[populated]), "o-", color=color, ms=3, lw=1.3, label=label)
        last = inc
    if fit is not False:
        ff = history.fractal_dimension(last, fit=None if fit is True else fit)
        if ff.is_fractal:
            n_total = history.counts(last).sum()
            d_fit = np.array([ff.d_max, ff.d_min])
            # log N = intercept − D ln d, and P = 100 N / N_total.
            log2_p = (ff.intercept - ff.dimension * np.log(d_fit)) / np.log(2) + np.log2(
                100.0 / n_total
            )
            ax.plot(
                np.log2(_size_axis(history, d_fit, relative)),
                log2_p,
                "--",
                color="tab:red",
                lw=1.6,
                zorder=4,
                gid=_FIT_GID,
                label=f"D = {ff.dimension:.2f} (orders {ff.r_min}..{ff.r_max})",
            )
        else:
            # No line: a slope drawn through a distribution that is not a power law would be
            # read as a dimension. An empty handle carries the reason into the legend.
            ax.plot(
                [],
                [],
                ls="none",
                gid=_FIT_GID,
                label=_wrap(f"no fractal range ({ff.reason})", 48),
            )
    ax.set_xlabel(_size_label(relative, log2=True))
    ax.set_ylabel("log₂(percentage by number larger than d)")
    _integer_ticks(ax.xaxis)
    _integer_ticks(ax.yaxis)
    if legend:
        _legend(ax, "lower left")
    return ax


def log_number_larger(
    history: History, ax: Axes | None = None, *, relative: bool = True, legend: bool = True
) -> Axes:
    """Figure 13(c): ``log2`` of the absolute number of particles at least as large as ``d``
    against ``log2 d``, one curve per snapshot: the large classes stop changing as only the
    small particles go on fracturing."""
    ax = _new_axes(ax)
    for inc, color, label, populated in _snapshots(history):
        d, n = history.number_larger(inc)
        x = np.log2(_size_axis(history, d, relative))
        y = np.log2(n[populated].astype(float))
        ax.plot(x[populated], y, "o-", color=color, ms=3, lw=1.3, label=label)
    ax.set_xlabel(_size_label(relative, log2=True))
    ax.set_ylabel("log₂(number larger than d)")
    _integer_ticks(ax.xaxis)
    _integer_ticks(ax.yaxis)
    if legend:
        _legend(ax, "lower left")
    return ax


def percent_smaller_by_mass(
    history: History, ax: Axes | None = None, *, relative: bool = True, legend: bool = True
) -> Axes:
    """Figure 13(d): percentage by mass (area, ∝ d²) of particles no larger than ``d``, the
    grading curve of a sieve analysis, against ``d`` (log scale), one curve per snapshot."""
    return _percentage_panel(
        history,
        _new_axes(ax),
        history.percent_smaller_by_mass,
        "percentage by mass smaller than d (%)",
        "upper left" if legend else None,
        relative,
    )


def void_ratio(
    history: History,
    ax: Axes | None = None,
    k: float | None = None,
    e0: float | None = None,
    *,
    snapshots: bool = True,
) -> Axes:
    """Figure 13(e): void ratio by the work equation, eq. (10) (`History.void_ratio`; ``K``
    and ``e0`` default to `default_k` of its dimension and `DEFAULT_E0`: the paper's arbitrary
    e0 = 0.7), against
    the stress (log scale). ``snapshots`` marks the states of panels (a)-(d)."""
    _require_increments(history)
    k = default_k(history.dimension) if k is None else k
    e0 = DEFAULT_E0 if e0 is None else e0
    ax = _new_axes(ax)
    x = history.stress / _sigma0(history)
    # The panel marks where eq. (10) ends (below) rather than warning: it is seen there.
    e = history._void_ratio(k, e0)
    ax.plot(x, e, "-", color="black", lw=1.3, label=f"eq. (10): e₀ = {e0:g}, K = {k:g} σ₀")
    if snapshots:
        _mark_snapshots(ax, history, x, e)
    end = history.void_ratio_exhausted(k=k, e0=e0)
    if end is not None:
        ax.axhline(0.0, color="tab:red", lw=0.8, ls=":", gid=_VOID_END_GID)
        ax.axvspan(
            x[end],
            x[-1],
            color="tab:red",
            alpha=0.12,
            lw=0,
            gid=_VOID_END_GID,
            label=f"e < 0 from σ/σ0 = {x[end]:.3g}: eq. (10) past its end",
        )
    _log_stress_axis(ax)
    ax.set_ylabel("void ratio e")
    _legend(ax, "lower left")
    return ax


def uniformity_coefficient(
    history: History, ax: Axes | None = None, *, snapshots: bool = True
) -> Axes:
    """Figure 13(f): uniformity coefficient ``Uc = d60 / d10`` (by mass) against the stress
    (log scale); it rises to a roughly constant value as the distribution turns fractal."""
    _require_increments(history)
    ax = _new_axes(ax)
    x = history.stress / _sigma0(history)
    uc = history.uniformity_coefficient()
    ax.plot(x, uc, "-", color="black", lw=1.3)
    if snapshots:
        _mark_snapshots(ax, history, x, uc)
    _log_stress_axis(ax)
    ax.set_ylabel("uniformity coefficient Uc = d₆₀/d₁₀")
    ax.set_ylim(bottom=0.0)
    _integer_ticks(ax.yaxis)
    return ax


def d10(history: History, ax: Axes | None = None, *, snapshots: bool = True) -> Axes:
    """Figure 13(g): ``log2(d10 / d0)`` against the stress (log scale); d10, the size than which
    10 % by mass is finer, tends to a constant at high stress."""
    _require_increments(history)
    ax = _new_axes(ax)
    x = history.stress / _sigma0(history)
    y = np.log2(history.d10_ratio())
    ax.plot(x, y, "-", color="black", lw=1.3)
    if snapshots:
        _mark_snapshots(ax, history, x, y)
    _log_stress_axis(ax)
    ax.set_ylabel("log₂(d₁₀/d₀)")
    _integer_ticks(ax.yaxis)
    return ax


def _summary(history: History, k: float, e0: float) -> str:
    p = history.parameters
    lines = []
    if p:
        grid = p.get("grid", ("?", "?"))
        sides = " × ".join(str(n) for n in grid)  # i × j, or i × j × k in 3-D
        lines.append(f"{sides} grid, {_model_text(p)}, seed {p.get('seed', '?')}")
    s0 = _sigma0(history)
    lines += [
        f"{len(history)} increments, σ/σ0 = {history.stress[0] / s0:.3g} to "
        f"{history.stress[-1] / s0:.3g}",
        f"{int(history.n_triangles[-1]):,} triangles at the end",
    ]
    ff = history.fractal_dimension()
    if ff.is_fractal:
        lines.append(f"D = {ff.dimension:.3f} (orders {ff.r_min}..{ff.r_max}, R² = {ff.r2:.4f})")
    else:
        lines.append(_wrap(f"no fractal range ({ff.reason})", 60))
    e = history._void_ratio(k, e0)
    end = history.void_ratio_exhausted(k=k, e0=e0)
    past = "" if end is None else f", below 0 from σ/σ0 = {history.stress[end] / s0:.3g}"
    lines += [
        f"e = {e[-1]:.3f}  (e0 = {e0:g}, K = {k:g} σ0{past})",
        f"Uc = {history.uniformity_coefficient()[-1]:.3g},  d10/d0 = {history.d10_ratio()[-1]:.3g}",
    ]
    return "\n".join(lines)


#: Size of Figure 13 (inches) and the margins of its 4 × 2 panels (fractions of the figure).
FIGURE13_SIZE = (11.0, 15.0)
_FIGURE13_MARGINS = {
    "left": 0.075,
    "right": 0.985,
    "bottom": 0.035,
    "top": 0.95,
    "hspace": 0.3,
    "wspace": 0.22,
}


def figure13(
    history: History | Sample | str | os.PathLike,
    fig: Figure | None = None,
    *,
    k: float | None = None,
    e0: float | None = None,
) -> Figure:
    """The paper's Figure 13, "Example of output from the numerical simulation": panels (a)-(g)
    on a 4 × 2 grid; the eighth cell holds the snapshot legend shared by (a)-(d) (and marked
    by the dots of (e)-(g)) and a summary of the run.

    `history` is a `History`, a `Sample` (its history), or a path: a ``history.npz``
    (`History.load`) or the folder of a run (its ``history.npz``), so that a run's figure can
    be drawn again without re-running it. ``k`` and ``e0`` are eq. (10)'s, for panel (e)
    (defaults: those saved in the ``history.npz`` read, else `default_k` of its dimension and
    `DEFAULT_E0`)."""
    history, saved = _history_of(history)
    _require_increments(history)
    k = saved.get("k", default_k(history.dimension)) if k is None else k
    e0 = saved.get("e0", DEFAULT_E0) if e0 is None else e0
    if fig is None:
        fig = _pyplot().figure(figsize=FIGURE13_SIZE)
    return _figure13_cells(history, fig, k, e0, range(8))


#: Figure 13 as two halves, each of which a process can draw alone (`_write_figure13_half`):
#: the cells of its rows 1-2, with the figure's title, and those of its rows 3-4.
FIGURE13_HALVES = ((0, 1, 2, 3), (4, 5, 6, 7))

_FIGURE13_TITLES = (
    "(a) percentage by number larger than d",
    "(b) log₂(percentage by number larger than d)",
    "(c) log₂(number larger than d)",
    "(d) percentage by mass smaller than d",
    "(e) void ratio",
    "(f) uniformity coefficient",
    "(g) log₂(d₁₀/d₀)",
)


def _figure13_cells(history: History, fig: Figure, k: float, e0: float, cells) -> Figure:
    """The `cells` (0-7, row by row) of Figure 13 on `fig`: 0-6 the panels (a)-(g), 7 the
    snapshot legend and the summary; the title goes with cell 0. Each cell is drawn as in
    the whole figure, at its place on the 4 × 2 grid."""
    cells = set(cells)
    # Fixed margins, not constrained layout: the panels' contents are alike from run to run,
    # and the layout engine measured every tick label twice over, more than half the time
    # Figure 13 took to save. (A figure given with its own layout engine keeps it.)
    grid = fig.add_gridspec(4, 2, **_FIGURE13_MARGINS)
    axes = {i: fig.add_subplot(grid[i // 2, i % 2]) for i in range(8) if i in cells}
    panels = (
        lambda ax: percent_larger_by_number(history, ax, legend=False),
        lambda ax: log_percent_larger(history, ax, legend=False),
        lambda ax: log_number_larger(history, ax, legend=False),
        lambda ax: percent_smaller_by_mass(history, ax, legend=False),
        lambda ax: void_ratio(history, ax, k=k, e0=e0),
        lambda ax: uniformity_coefficient(history, ax),
        lambda ax: d10(history, ax),
    )
    for i, (panel, title) in enumerate(zip(panels, _FIGURE13_TITLES, strict=True)):
        if i not in axes:
            continue
        panel(axes[i])
        # y given: matplotlib then leaves the title where it is, rather than measuring
        # every artist above the axes to lift it clear (a fifth of the save; nothing is)
        axes[i].set_title(title, loc="left", fontsize="medium", y=1.0)
    if 1 in axes:
        fit_lines = [ln for ln in axes[1].get_lines() if ln.get_gid() == _FIT_GID]
        if fit_lines:
            _legend(axes[1], "lower left", handles=fit_lines)
    if 7 in axes:
        info = axes[7]
        info.axis("off")
        info.legend(
            handles=_snapshot_handles(history),
            loc="upper left",
            title=f"snapshots (every {history.snapshot_every} increments, and the last)",
            frameon=False,
            ncols=2,
            fontsize="small",
        )
        info.text(
            0.0, 0.0, _summary(history, k, e0), transform=info.transAxes, va="bottom", ha="left"
        )
    if 0 in axes:
        fig.suptitle("Example of output from the numerical simulation (after Figure 13)", y=0.985)
    return fig


def _snapshot_handles(history: History) -> list:
    """Legend handles of the snapshot curves of panels (a)-(d): each curve's line and marker
    (as `_percentage_panel` draws them), made without drawing a panel."""
    from matplotlib.lines import Line2D

    return [
        Line2D([], [], marker="o", ls="-", color=color, ms=3, lw=1.3, label=label)
        for _, color, label, _ in _snapshots(history)
    ]


def _figure13_split_row(fig: Figure) -> int:
    """The pixel row (from the top, at the figure's dpi) between Figure 13's halves, in the
    gap between row 2's panels and row 3's: below row 2's tick labels and axis labels
    (about half the gap) and above row 3's titles (a quarter)."""
    bottoms, tops, _, _ = fig.axes[0].get_subplotspec().get_gridspec().get_grid_positions(fig)
    y = bottoms[1] - _FIGURE13_SPLIT * (bottoms[1] - tops[2])
    return int(round(int(fig.bbox.height) * (1.0 - y)))


#: Where, from the top of the gap between rows 2 and 3 of Figure 13, its halves meet (a
#: fraction of the gap). At 120 dpi the gap is 101 pixels; what rows 2 and 3 draw in it
#: leaves rows 53-76 of it blank, and this is row 65.
_FIGURE13_SPLIT = 0.64


def _figure13_canvas(history: History, cells, *, dpi: int, k, e0) -> tuple[np.ndarray, int]:
    """The `cells` of Figure 13 drawn at `dpi` with Agg: the canvas (RGBA rows, top first)
    and the row between the halves (`_figure13_split_row`)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure as _Figure

    fig = _Figure(figsize=FIGURE13_SIZE, dpi=dpi)
    _figure13_cells(history, fig, k, e0, cells)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba()), _figure13_split_row(fig)


def _write_figure13_half(history: History, half: int, fh: Any, *, dpi: int, k, e0) -> None:
    """Half `half` (0 or 1: `FIGURE13_HALVES`) of Figure 13 drawn alone at `dpi`: its rows
    of the canvas as a piece of the PNG's image data (`_png_piece`) into `fh`, or nothing if
    anything of it was drawn across the row between the halves (the caller then draws the
    figure whole). Two halves so drawn are the whole figure's canvas to the byte: a pixel of
    one half meets the other's artists nowhere, so its colour is blended from the same draws
    in the same order; their pieces, put together (`_figure13_png`), are the PNG of the
    whole figure to the byte (`tests/test_plot.py` checks both)."""
    rgba, split = _figure13_canvas(history, FIGURE13_HALVES[half], dpi=dpi, k=k, e0=e0)
    mine, other = (rgba[:split], rgba[split:]) if half == 0 else (rgba[split:], rgba[:split])
    # The background where the other half is: the corner pixel of the other side, which no
    # cell reaches.
    background = rgba[-1, -1] if half == 0 else rgba[0, 0]
    if (other == background).all():
        fh.write(_png_piece(mine, last=half == 1))


#: A piece of a PNG's image data: the width and height (pixels) of its rows, the Adler-32
#: and the length of their scanlines, then their deflate data.
_PIECE = struct.Struct(">IIIQ")


def _png_piece(rgba: np.ndarray, *, last: bool) -> bytes:
    """Rows of an RGBA canvas as PNG scanlines without a filter (type 0), deflated at level
    1, ending on a byte boundary (a full flush) unless `last`, so that pieces of successive
    rows, compressed apart, join into one stream. No filter: Figure 13 is flat colour, and
    its scanlines deflate to 9 % less without one than with PIL's per-line choice, in half
    the time (``savefig``'s PNG at zlib level 1: 373 against 339 kB, 0.20 against 0.08 s of
    processor time on the paper's scene at 120 dpi)."""
    height, width, _ = rgba.shape
    lines = np.zeros((height, 1 + 4 * width), np.uint8)
    lines[:, 1:] = rgba.reshape(height, -1)
    deflate = zlib.compressobj(1, zlib.DEFLATED, -15)
    data = deflate.compress(lines) + deflate.flush(zlib.Z_FINISH if last else zlib.Z_FULL_FLUSH)
    return _PIECE.pack(width, height, zlib.adler32(lines), lines.size) + data


def _adler32_combine(first: int, second: int, second_length: int) -> int:
    """The Adler-32 of two byte strings one after the other, from the checksum of each and
    the length of the second (zlib's ``adler32_combine``, which Python's zlib does not
    offer)."""
    base = 65521
    rem = second_length % base
    a = ((first & 0xFFFF) + (second & 0xFFFF) + base - 1) % base
    b = (rem * (first & 0xFFFF) + (first >> 16) + (second >> 16) + base - rem) % base
    return a | (b << 16)


def _figure13_png(pieces: list[bytes], dpi: int) -> bytes:
    """The PNG of the canvas whose rows `pieces` hold, top first (`_png_piece`, the last
    with ``last=True``): the chunks ``savefig`` writes (the size, the software, the dpi),
    one stream of image data."""
    import matplotlib

    width, height, adler, length, data = 0, 0, 1, 0, []
    for piece in pieces:
        w, h, a, n = _PIECE.unpack_from(piece)
        width, height = w, height + h
        adler, length = _adler32_combine(adler, a, n), length + n
        data.append(memoryview(piece)[_PIECE.size :])
    # zlib's header for deflate with a 32 kB window at the fastest level (CMF 0x78, FLG 0x01)
    stream = b"".join([b"\x78\x01", *data, struct.pack(">I", adler)])
    per_metre = int(dpi / 0.0254 + 0.5)
    software = f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/"

    def chunk(kind: bytes, body: bytes) -> bytes:
        return (
            struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
        )

    return b"".join(
        [
            b"\x89PNG\r\n\x1a\n",
            chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 6, 0, 0, 0)),
            chunk(b"tEXt", b"Software\x00" + software.encode("latin-1")),
            chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1)),
            chunk(b"IDAT", stream),
            chunk(b"IEND", b""),
        ]
    )


def _write_figure13_png(history: History, fh: Any, *, dpi: int, k, e0) -> None:
    """Figure 13 as a PNG drawn whole: the same bytes as its two halves drawn apart."""
    rgba, split = _figure13_canvas(history, range(8), dpi=dpi, k=k, e0=e0)
    pieces = [_png_piece(rgba[:split], last=False), _png_piece(rgba[split:], last=True)]
    fh.write(_figure13_png(pieces, dpi))


# -- parameter studies ----------------------------------------------------------------------
#: Quantities of `figure_sweep`: (summary column prefix, axis label, log scale).
SWEEP_PANELS = (
    ("fractal_dimension", "fractal dimension D", False),
    ("uniformity_coefficient", "uniformity coefficient Uc", True),
    ("stress", "final stress σ/σ₀", True),
    ("void_ratio", "void ratio e (eq. (10))", False),
)


def _sweep_of(source: Any, parameters) -> tuple[Any, list[str]]:
    """``(summary, parameters)`` of `figure_sweep`'s argument: a summary or a table of runs
    (`sweep`, `read_sweep`: summarised by `summarize_sweep`), a sweep's store folder, or a
    file holding either table (``.csv``, ``.parquet``). Parameters not given are read from
    the store's definition, or from the table: a summary's columns before ``point``, a table
    of runs' before ``seed``."""
    import pandas as pd

    from .sweep import _column, read_sweep, summarize_sweep

    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        if path.is_dir():
            definition = path / "sweep.json"
            if not definition.is_file():
                raise FileNotFoundError(f"{path} holds no sweep.json: not the store of a sweep")
            if parameters is None:
                swept = json.loads(definition.read_text()).get("swept", [])
                parameters = [_column(k) for k in swept]
            source = read_sweep(path)
        elif path.suffix == ".csv":
            source = pd.read_csv(path)
        elif path.suffix == ".parquet":
            source = pd.read_parquet(path)
        elif not path.exists():
            raise FileNotFoundError(f"{path}: no such file or folder")
        else:
            raise ValueError(
                f"{path}: expected a sweep's store folder, or a summary or runs table "
                "(.csv or .parquet)"
            )
    if not isinstance(source, pd.DataFrame):
        raise TypeError(
            "expected a summary or runs table (pandas DataFrame), a sweep's store folder or a "
            f".csv/.parquet file of one, got {type(source).__name__}"
        )
    cols = list(source.columns)
    if "n_runs" not in cols:  # a table of runs: one row per run, summarised here
        if "seed" not in cols:
            raise ValueError(
                "the table is neither a summary (summarize_sweep: n_runs, *_mean columns) nor "
                "a table of runs (sweep, read_sweep: a seed column)"
            )
        if parameters is None:
            parameters = _varied(source, [c for c in cols[: cols.index("seed")] if c != "point"])
        source = summarize_sweep(source, parameters)
        cols = list(source.columns)
    if parameters is None:
        parameters = _varied(source, cols[: cols.index("point")] if "point" in cols else [])
    return source, list(parameters)


def _varied(table, names: list[str]) -> list[str]:
    """Of a table's parameter columns, those taking more than one value (a table of runs also
    holds the fixed arguments, such as ``until_triangles``, before its seed)."""
    return [c for c in names if table[c].astype(str).nunique() > 1]


#: Line styles of `figure_sweep` beyond the colours (markers, so that lines stay apart in
#: grey print and beyond the ten colours of tab10).
_SWEEP_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "*")


def _sweep_colors(n: int) -> list:
    """`n` distinct colours: tab10 up to 10 lines, tab20 up to 20, beyond a sampled turbo (the
    markers then tell neighbours apart)."""
    import matplotlib

    if n <= 10:
        return list(matplotlib.colormaps["tab10"].colors[:n])
    if n <= 20:
        return list(matplotlib.colormaps["tab20"].colors[:n])
    return list(matplotlib.colormaps["turbo"](np.linspace(0.05, 0.95, n)))


def figure_sweep(
    summary, parameters=None, fig: Figure | None = None, *, title: str | None = None
) -> Figure:
    """Each quantity of a sweep (rows: D, U_c, final σ, e) against each swept parameter
    (columns), one line per combination of the other parameters, error bars the confidence
    interval of the mean across seeds (`fractalcrush.summarize_sweep`). D is the mean over the
    runs whose fit has a fractal range: a point with none has no D and is not drawn, one with
    a range in fewer than half its seeds is drawn hollow. Within a column every line has its
    own colour and marker; each column's legend sits below it, clear of the data.

    `summary` is a summary (`summarize_sweep`), a table of runs (`sweep`, `read_sweep`:
    summarised here), a sweep's store folder (``out=`` of `sweep`, ``--out`` of ``fractalcrush
    sweep``) or a ``.csv``/``.parquet`` file of either table; `parameters` the swept columns
    (default: from the store's definition, or the table's columns before ``point``/``seed``).
    `title` replaces the default title (what was swept, over how many points and seeds)."""
    plt = _pyplot()
    summary, parameters = _sweep_of(summary, parameters)
    if not parameters:
        raise ValueError("figure_sweep needs at least one swept parameter (a column of summary)")
    rows = len(SWEEP_PANELS)
    cols = len(parameters)
    if fig is None:
        fig = plt.figure(figsize=(4.6 * cols, 3.0 * rows + 1.2), layout="constrained")
    # one x axis per column: a point without D leaves the D row the same range as the rest
    axes = fig.subplots(rows, cols, squeeze=False, sharex="col")
    for j, x in enumerate(parameters):
        others = [p for p in parameters if p != x]
        groups = list(summary.groupby(others, sort=False)) if others else [((), summary)]
        colors = _sweep_colors(len(groups))
        xs = list(dict.fromkeys(summary[x]))
        numeric = all(isinstance(v, (int, float, np.integer, np.floating)) for v in xs)
        for n, (key, g) in enumerate(groups):
            key = key if isinstance(key, tuple) else (key,)
            label = ", ".join(f"{p} = {v}" for p, v in zip(others, key, strict=False)) or None
            style = {"color": colors[n], "marker": _SWEEP_MARKERS[n % len(_SWEEP_MARKERS)]}
            g = g.sort_values(x) if numeric else g
            xv = g[x].to_numpy(dtype=float) if numeric else [xs.index(v) for v in g[x]]
            for i, (q, _, _) in enumerate(SWEEP_PANELS):
                ax = axes[i, j]
                mean = g[f"{q}_mean"].to_numpy(dtype=float)
                err = np.abs(
                    np.vstack(
                        [mean - g[f"{q}_lo"].to_numpy(float), g[f"{q}_hi"].to_numpy(float) - mean]
                    )
                )
                ax.errorbar(
                    xv,
                    mean,
                    yerr=np.nan_to_num(err),
                    ms=4.5,
                    capsize=2,
                    lw=1.2,
                    label=label if i == 0 else None,
                    **style,
                )
                if q == "fractal_dimension":
                    hollow = g["is_fractal"].to_numpy(float) < 0.5
                    ax.plot(
                        np.asarray(xv, float)[hollow],
                        mean[hollow],
                        ls="none",
                        ms=8,
                        mfc="white",
                        **style,
                    )
        for i, (_, label, log) in enumerate(SWEEP_PANELS):
            ax = axes[i, j]
            if log:
                ax.set_yscale("log")
            if not numeric:
                ax.set_xticks(range(len(xs)), [str(v) for v in xs])
            if i == rows - 1:
                ax.set_xlabel(x)
            if j == 0:
                ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        axes[0, j].set_title(f"against {x}", fontsize="medium")
        if others:
            handles, labels = axes[0, j].get_legend_handles_labels()
            axes[-1, j].legend(
                handles,
                labels,
                fontsize="small",
                ncols=1 if len(labels) <= 6 else 2,
                title=f"lines: {', '.join(others)}",
                title_fontsize="small",
                loc="upper center",
                bbox_to_anchor=(0.5, -0.3),
                frameon=False,
            )
    if title is None:
        seeds = summary["n_runs"].max() if "n_runs" in summary and len(summary) else "?"
        title = (
            f"Sweep of {', '.join(parameters)}: {len(summary)} points × {seeds} seeds "
            "(mean and its confidence interval across seeds; hollow D: a fractal range in "
            "fewer than half the seeds)"
        )
    fig.suptitle(_wrap(title, 40 + 50 * cols))
    return fig


# -- movies and the explorer (their own modules; matplotlib is imported inside them too) ----
from .explore import explore  # noqa: E402
from .movie import animate  # noqa: E402

__all__ += ["animate", "explore"]

# Figure 12 of a 3-D sample, as sections (a module of its own; reachable from here as well).
from .sections import figure12_sections, section_pattern  # noqa: E402

__all__ += ["figure12_sections", "section_pattern"]
