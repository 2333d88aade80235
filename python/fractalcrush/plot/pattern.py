"""Figure 12, "Pattern of fractured triangles at end of analysis": every triangle drawn exactly
(a `PolyCollection`, or its edges as one path), or above `VECTOR_LIMIT` the engine's picture of
size orders (`Sample.raster`) with `imshow`. A block of tetrahedra is drawn as its sections
(`fractalcrush.plot.sections`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from . import _toolkit as tk

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..sample import Sample

#: Up to this many in-sample triangles Figure 12 is drawn exactly, one polygon per triangle;
#: above it as a picture from the engine (`Sample.raster`), whose cost grows with the
#: triangles plus the pixels and needs no Python object per triangle.
VECTOR_LIMIT = 200_000

#: Pixels along the longer side of the window in a raster drawing (by default).
RASTER_PIXELS = 1400

#: Widest line, in pixels of the output, that ``engine_picture`` draws as the engine's ink
#: of the strokes (`Sample.edge_coverage`) rather than as vectors. Measured on the paper's
#: scene, 0.1 pt lines at 72-600 dpi: within 0.1-0.7 grey levels of Agg's strokes on average,
#: at most 1 % of the pixels off by more than 16 (docs/performance.md). Wider lines are
#: stroked: the picture leaves out the joins of the segments, which grow with the width.
PICTURE_LINE_LIMIT = 1.0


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
    """``(label, outline, triangles)`` of each material's region."""

    @classmethod
    def of(
        cls,
        sample: Sample,
        *,
        color_by: str = "size",
        extent: tuple[float, float, float, float] | None = None,
        pixels: int | tuple[int, int] | None = None,
        material_names: dict | None = None,
    ) -> Picture:
        """The picture of `sample` (arguments as `fracture_pattern`'s)."""
        if color_by not in ("size", "coordination"):
            raise ValueError(f"color_by must be 'size' or 'coordination', got {color_by!r}")
        win = tk.window(sample, extent)
        x0, x1, y0, y1 = win
        n = RASTER_PIXELS if pixels is None else pixels
        if isinstance(n, (int, np.integer)):
            aspect = (x1 - x0) / (y1 - y0)
            size = (n, max(1, round(n / aspect))) if aspect >= 1 else (max(1, round(n * aspect)), n)
        else:
            size = tuple(int(v) for v in n)
        return cls(
            values=sample.raster(color_by, pixels=size, extent=win),
            color_by=color_by,
            window=win,
            grid_edges=tk.sample_grid_edges(sample),
            voids=sample.vertices(sample.void_elements()),
            title=_title(sample, raster=True),
            materials=tk.material_regions(sample, material_names),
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
    engine_picture: bool = False,
    material_names: dict | None = None,
    **kwargs: Any,
) -> Axes:
    """The pattern of fractured triangles (the paper's Figure 12) on `ax` (default: new axes).

    Up to `VECTOR_LIMIT` triangles (or with ``raster=False``) every in-sample triangle is one
    polygon of a `PolyCollection` straight from `Sample.vertices` (in the order of
    `Sample.leaves`); above it (or with ``raster=True``, or of a `Picture`) the engine's
    picture (`Sample.raster`, about 1 s per 10^7 triangles): each pixel the size order (or
    co-ordination) of the triangle under its centre, or the finest order among triangles
    finer than it, with a colour bar and the initial grid's edges in white. Units: the grid
    of unit area.

    `color_by`: None (white faces, the paper's figure; a picture then colours by size),
    "size" (order ``r``, ``d/d0 = 2^(−r/2)``, one colour per order; `cmap` default "turbo") or
    "coordination" (``C`` on a log scale; default "plasma"). `linewidth`, `edgecolor`,
    `facecolor`: the polygons' (0.15 pt, 0.1 pt with `one_path`, 0.05 pt coloured), or the
    grid's edges over a picture (0.4 pt). `colorbar`: one when colouring. `void_color`: the
    explicit voids (`Sample.voids`), hatched over either drawing. `extent`: (x0, x1, y0, y1),
    a region drawn at full detail. `pixels`: a picture's size (an int: the longer side,
    default `RASTER_PIXELS`). `one_path` (no colouring): every triangle's edges as one
    compound path, each shared edge once, about 4x faster to render. `engine_picture` (with
    `one_path`): those edges as the engine's ink of their strokes per pixel
    (`Sample.edge_coverage`), an image of the axes' pixels at the figure's dpi, for lines up
    to `PICTURE_LINE_LIMIT` pixels wide: for a raster file saved at that dpi, with the axes
    placed (as `figure12` does). `material_names`: name → ``(m, a, sigma0)`` of each material
    (a scene's ``[materials]``), named and listed so in the legend. `**kwargs` go to the
    `PolyCollection` or to `imshow`.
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
        picture = None
        if raster:
            picture = Picture.of(
                sample,
                color_by=color_by or "size",
                extent=extent,
                pixels=pixels,
                material_names=material_names,
            )
            color_by = picture.color_by
    ax = tk.new_axes(ax, figsize=(6.5, 6.0) if color_by else (6.0, 6.0))
    lo = hi = 0
    if picture is not None:
        win = picture.window
        values = picture.values
        present = values[values >= 0]
        lo, hi = (int(present.min()), int(present.max())) if present.size else (0, 0)
        cm, norm, label = tk.colour_scale(color_by, cmap, lo, hi)
        # Coloured here, one byte per channel: an image of values would be resampled in
        # floating point, twice the memory of these bytes.
        rgba = cm(norm(values), bytes=True)
        rgba[values < 0] = 0
        ax.imshow(rgba, origin="lower", extent=win, interpolation="nearest", **kwargs)
        tk.grid_edges(ax, picture.grid_edges, 0.4 if linewidth is None else linewidth)
        void_vertices, regions = picture.voids, picture.materials
    else:
        win = tk.window(sample, extent)
        tk.plane_axes(ax, win)
        if one_path and color_by is None:
            width = 0.1 if linewidth is None else linewidth
            _edges(sample, ax, width, edgecolor, engine_picture, kwargs)
        else:
            from matplotlib.collections import PolyCollection

            width = (0.05 if color_by else 0.15) if linewidth is None else linewidth
            coll = PolyCollection(
                sample.vertices(),
                facecolors=facecolor,
                edgecolors=edgecolor,
                linewidths=width,
                **kwargs,
            )
            if color_by is not None:
                name = "size_orders" if color_by == "size" else "coordination"
                values = getattr(sample, name)[sample.leaves()].astype(np.int64)
                if len(values):
                    lo, hi = int(values.min()), int(values.max())
                cm, norm, _ = tk.colour_scale(color_by, cmap, lo, hi)
                coll.set_array(values)
                coll.set_cmap(cm)
                coll.set_norm(norm)
            ax.add_collection(coll, autolim=False)
        void_vertices = sample.vertices(sample.void_elements())
        regions = tk.material_regions(sample, material_names)
    tk.voids(ax, void_vertices, void_color, edgecolor, linewidth)
    # A light tint of each region where the faces are white (over colours it would change
    # what the colour bar says): a region enclosed by another is then told apart too.
    tk.outline_materials(ax, regions, tint=picture is None and color_by is None)
    tk.plane_axes(ax, win)
    if color_by is not None and colorbar:
        cm, norm, label = tk.colour_scale(color_by, cmap, lo, hi)
        from matplotlib.cm import ScalarMappable

        mappable = ax.collections[0] if picture is None else ScalarMappable(norm, cm)
        tk.colour_bar(ax, mappable, color_by, label, lo, hi)
    return ax


def _edges(sample, ax, linewidth, edgecolor, engine_picture, kwargs) -> None:
    """Every triangle's edges as one path (``one_path``): Agg strokes one path of 4 n
    vertices in one pass, where a collection costs a path, a transform and a fill per
    triangle. With `engine_picture`, the engine's ink of those strokes in their place."""
    from matplotlib.collections import PathCollection
    from matplotlib.colors import to_rgba
    from matplotlib.path import Path

    fig = ax.figure
    width = linewidth * fig.dpi / 72.0  # (pixels)
    if engine_picture and width <= PICTURE_LINE_LIMIT:
        # The whole pixels the axes touch (their box shrunk to the equal aspect, as a draw
        # does), and the region of the data they show: an image of exactly those pixels is
        # drawn one to one.
        ax.apply_aspect()
        bb = ax.get_window_extent()
        c0, c1 = int(np.floor(bb.x0)), int(np.ceil(bb.x1))
        r0, r1 = int(np.floor(bb.y0)), int(np.ceil(bb.y1))
        (x0, y0), (x1, y1) = ax.transData.inverted().transform([(c0, r0), (c1, r1)])
        colour = to_rgba(edgecolor)
        image = np.zeros((r1 - r0, c1 - c0, 4), np.uint8)
        image[..., :3] = np.round(255.0 * np.asarray(colour[:3]))
        if width > 0:
            ink = sample.edge_coverage(width, pixels=(c1 - c0, r1 - r0), extent=(x0, x1, y0, y1))
            image[..., 3] = np.round(np.minimum(ink, 1.0) * np.float32(255.0 * colour[3]))
        im = ax.imshow(image, origin="lower", extent=(x0, x1, y0, y1), interpolation="nearest")
        im.set_gid("triangle-edges")
        return
    verts = sample.vertices()
    closed = np.concatenate([verts, verts[:, :1]], axis=1).reshape(-1, 2)
    step = np.array([Path.MOVETO, Path.LINETO, Path.LINETO, Path.CLOSEPOLY], Path.code_type)
    coll = PathCollection(
        [Path(closed, np.tile(step, len(verts)))],
        facecolors="none",
        edgecolors=edgecolor,
        linewidths=linewidth,
        **kwargs,
    )
    coll.set_gid("triangle-edges")
    # (autolim off: the limits are the grid's; out of the layout, which would measure it)
    coll.set_in_layout(False)
    ax.add_collection(coll, autolim=False)


def figure12(sample: Sample | Picture, fig: Figure | None = None, **kw: Any) -> Figure:
    """The paper's Figure 12, "Pattern of fractured triangles at end of analysis", as a figure:
    `fracture_pattern` (``**kw`` go to it) titled with the number of triangles and the last
    stress (and, for a raster drawing, what a pixel shows). A block of tetrahedra is drawn as
    three orthogonal sections (`figure12_sections`; ``**kw`` go to it).

    With ``engine_picture=True`` the layout is made once and then fixed, so that the
    picture of the edges is made at the axes' own pixels at ``fig.dpi``: save at that dpi."""
    if getattr(sample, "dimension", 2) == 3:
        from .sections import figure12_sections

        return figure12_sections(sample, fig, **kw)
    if isinstance(sample, Picture):
        raster, title = True, sample.title
    else:
        raster = kw.pop("raster", None)
        if raster is None:
            raster = sample.n_in_sample > VECTOR_LIMIT
        title = _title(sample, raster)
    if fig is None:
        size = (7.5, 7.0) if kw.get("color_by") or raster else (7.0, 7.0)
        fig = tk.pyplot().figure(figsize=size, layout="constrained")
    ax = fig.add_subplot()
    ax.set_title(title, fontsize="medium")
    if kw.get("engine_picture") and fig.get_layout_engine() is not None:
        # Place the axes as the layout would with the picture in them, then fix them there.
        fracture_pattern(sample, ax=ax, raster=raster, **{**kw, "engine_picture": False})
        fig.get_layout_engine().execute(fig)
        fig.set_layout_engine("none")
        for a in ax.collections + ax.get_images():
            if a.get_gid() == "triangle-edges":
                a.remove()
        _edges(sample, ax, kw.get("linewidth") or 0.1, kw.get("edgecolor", "black"), True, {})
        return fig
    fracture_pattern(sample, ax=ax, raster=raster, **kw)
    return fig


def _title(sample: Sample, raster: bool) -> str:
    h = sample.history
    state = f"{sample.n_in_sample:,} triangles"
    if len(h):
        state += f", σ/σ₀ = {h.stress[-1] / tk.sigma0(h):.3g}"
    i, j = sample.grid
    title = (
        f"Pattern of fractured triangles at end of analysis\n{i} × {j} grid, "
        f"{tk.model_text(sample.parameters())}, seed {sample.seed}: {state}"
    )
    if raster:
        title += "\n(a picture: each pixel shows the finest size order under it)"
    return title
