"""The private drawing toolkit under every figure of `fractalcrush.plot`: colour scales and
bars, the initial grid's edges, voids and material outlines, extents, stress units, axes
labelled in plain numbers, and the pixel budget of a figure. Nothing here imports another
module of `fractalcrush.plot`; matplotlib is imported inside the functions.

Units: lengths in the engine's unit (the grid has unit area), stress shown as ``σ / σ0``.
"""

from __future__ import annotations

import os
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from ..history import History
    from ..sample import Sample

#: Up to this many initial triangles their edges are drawn over a picture (beyond it they
#: would cover it).
GRID_EDGE_LIMIT = 20_000

#: Up to this many materials Figure 12 outlines each material's region and keys it in a
#: legend; a map of more (a mélange of hundreds) would be a legend no one can read.
MATERIAL_LEGEND_LIMIT = 10

#: Most pixels a figure may have (width × height at its dpi): 4 bytes each in Agg's canvas,
#: so 400 MB. Figure 13 (11 × 15 inches) reaches it at about 1,100 dpi.
PIXEL_BUDGET = 100_000_000

#: Opacity of the tint of each material's region (`outline_materials`).
_TINT_ALPHA = 0.16


def pyplot():
    import matplotlib.pyplot as plt

    return plt


def new_axes(ax: Axes | None, figsize: tuple[float, float] = (6.0, 4.5)) -> Axes:
    if ax is not None:
        return ax
    _, ax = pyplot().subplots(figsize=figsize, layout="constrained")
    return ax


def check_pixels(figsize: tuple[float, float], dpi: float, what: str, name: str = "dpi") -> None:
    """Refuse, before anything is drawn, a `dpi` at which a figure of `figsize` inches would
    pass `PIXEL_BUDGET`; the message names `name` (``dpi``, ``--dpi``) and the largest allowed."""
    w, h = figsize
    pixels = w * dpi * h * dpi
    if pixels > PIXEL_BUDGET:
        top = int(np.sqrt(PIXEL_BUDGET / (w * h)))
        raise ValueError(
            f"{name} = {dpi:g} makes {what} {w * dpi:,.0f} × {h * dpi:,.0f} pixels "
            f"({4 * pixels / 1e9:.1f} GB to draw); at most {top} dpi for this figure "
            f"({PIXEL_BUDGET:,} pixels)"
        )


def window(sample: Sample, extent=None) -> tuple[float, float, float, float]:
    """``(x0, x1, y0, y1)``: `extent` checked, or the whole plane grid (unit: grid of unit
    area)."""
    if extent is None:
        i, j = sample.grid[:2]
        return 0.0, i * sample.d0, 0.0, j * sample.d0
    try:
        x0, x1, y0, y1 = (float(v) for v in extent)
    except (TypeError, ValueError):
        raise ValueError(f"extent must be (x0, x1, y0, y1), got {extent!r}") from None
    if not all(np.isfinite((x0, x1, y0, y1))) or not (x0 < x1 and y0 < y1):
        raise ValueError(f"extent must be finite with x0 < x1 and y0 < y1, got {extent!r}")
    return x0, x1, y0, y1


def history_of(source: Any) -> tuple[History, dict]:
    """The history to draw and eq. (10)'s ``k``, ``e0`` saved with it (empty when none is):
    `source` is a `History`, a `Sample` (its history), a ``history.npz`` (`History.load`)
    or a run folder (its ``history.npz``)."""
    from ..history import History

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
    with np.load(path) as npz:
        derived = {key: float(npz[key]) for key in ("k", "e0") if key in npz.files}
    return history, derived


def require_increments(history: History) -> None:
    if len(history) == 0:
        raise ValueError("the history has no increments: compress the sample first")


def sigma0(history: History) -> float:
    """The stress unit of the axes: σ0, or with several materials the least σ0 among the
    initial triangles that are not voids."""
    p = history.parameters
    s0 = p.get("sigma0", 1.0)
    if isinstance(s0, list):
        voids = set(p.get("voids", ()))
        return float(min(v for k, v in enumerate(s0) if k not in voids))
    return float(s0)


def model_text(p: dict) -> str:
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


def wrap(text: str, width: int) -> str:
    return "\n".join(textwrap.wrap(text, width))


def legend(ax: Axes, loc: str, **kw: Any) -> None:
    ax.legend(loc=loc, fontsize="small", frameon=False, handlelength=1.8, **kw)


def plain_number(x: float, _pos=None) -> str:
    """A tick label as a plain number (``0.05``, ``0.1``, ``20``): the same form at every
    tick, and no mathtext (whose parser costs a few tenths of a second to build)."""
    return np.format_float_positional(float(x), precision=6, trim="-")


def log_axis(axis, lo: float | None = None, hi: float | None = None) -> None:
    """A log-scaled axis labelled in plain numbers: at the decades, or at 1, 2, 5 per decade
    when `lo` to `hi` span less than two. No minor ticks: each tick is five artists."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator

    subs = (1.0,) if lo is not None and hi is not None and hi > 100.0 * lo else (1.0, 2.0, 5.0)
    axis.set_major_locator(LogLocator(base=10.0, subs=subs, numticks=6))
    axis.set_major_formatter(FuncFormatter(plain_number))
    axis.set_minor_locator(NullLocator())


def few_ticks(axis, integer: bool = False) -> None:
    """At most five labelled ticks on a linear axis (integers if `integer`)."""
    from matplotlib.ticker import MaxNLocator

    axis.set_major_locator(MaxNLocator(nbins=4, integer=integer, steps=[1, 2, 5, 10]))


# -- colours ---------------------------------------------------------------------------------
def colour_scale(color_by: str, cmap: Any, lo: int, hi: int, dimension: int = 2):
    """(colormap, norm, colour-bar label) of a picture coloured by size order (one colour per
    order from `lo` to `hi`) or by co-ordination (log scale)."""
    import matplotlib
    from matplotlib.colors import BoundaryNorm, LogNorm

    # turbo: neighbouring orders get distinct hues even with 20-30 orders present
    default = "turbo" if color_by == "size" else "plasma"
    cm = cmap if hasattr(cmap, "N") else matplotlib.colormaps[cmap or default]
    if color_by == "size":
        cm = cm.resampled(hi - lo + 1)
        norm = BoundaryNorm(np.arange(lo - 0.5, hi + 1.0), cm.N)
        return cm, norm, f"size order r   (d/d₀ = 2^(−r/{dimension}))"
    return cm, LogNorm(vmin=3, vmax=max(hi, 4)), "co-ordination number C (log scale)"


def colour_bar(ax: Axes, mappable, color_by: str, label: str, lo: int, hi: int):
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator

    cb = ax.figure.colorbar(mappable, ax=ax, shrink=0.85, pad=0.02)
    cb.set_label(label)
    if color_by == "size":
        cb.set_ticks(np.arange(lo, hi + 1, max(1, int(np.ceil((hi - lo + 1) / 12)))))
        cb.minorticks_off()
    else:
        ticks = [t for t in (3, 4, 5, 6, 8, 10, 20, 50, 100, 200, 500, 1000) if t <= max(hi, 4)]
        cb.ax.yaxis.set_major_locator(FixedLocator(ticks))
        cb.ax.yaxis.set_major_formatter(FuncFormatter(plain_number))
        cb.ax.yaxis.set_minor_locator(NullLocator())
    return cb


def colour_table(sample: Sample, color_by: str, cmap: Any = None):
    """(RGBA bytes per value 0 … hi, a mappable for the colour bar, (lo, hi)): one colour map
    and one norm for every picture of `sample` (size orders from 0 to the finest present;
    co-ordination from 3 to the largest, log scale), so a colour means one value in every
    frame of a movie and every view of the explorer."""
    from matplotlib.cm import ScalarMappable

    if color_by == "size":
        counts = sample.counts_by_order()
        lo, hi = 0, int(np.flatnonzero(counts)[-1]) if counts.any() else 0
    else:
        leaves = sample.leaves()
        lo, hi = 3, max(4, int(sample.coordination[leaves].max()) if len(leaves) else 4)
    cm, norm, _ = colour_scale(color_by, cmap, lo, hi)
    lut = cm(norm(np.arange(0, hi + 1)), bytes=True)
    return lut, ScalarMappable(norm=norm, cmap=cm), (lo, hi)


def coloured(lut: np.ndarray, values: np.ndarray) -> np.ndarray:
    """RGBA bytes of a raster (`Sample.raster`) through `lut`; no triangle (−1) transparent."""
    rgba = lut[np.clip(values, 0, len(lut) - 1)]
    rgba[values < 0] = 0
    return rgba


# -- what lies over a picture ------------------------------------------------------------------
def grid_edges(ax: Axes, vertices: np.ndarray, linewidth: float = 0.4) -> None:
    """The initial grid's triangles outlined in white (none given: nothing)."""
    from matplotlib.collections import PolyCollection

    if len(vertices):
        coll = PolyCollection(
            vertices, facecolors="none", edgecolors="white", linewidths=linewidth, alpha=0.6
        )
        coll.set_gid("initial-grid")
        ax.add_collection(coll, autolim=False)


def sample_grid_edges(sample: Sample) -> np.ndarray:
    """Vertices of the initial triangles, none beyond `GRID_EDGE_LIMIT`."""
    tri = sample.initial_triangles()
    return sample.vertices(tri if len(tri) <= GRID_EDGE_LIMIT else tri[:0])


def voids(
    ax: Axes,
    vertices: np.ndarray,
    color: Any = "0.25",
    edgecolor: Any = "black",
    linewidth: float | None = None,
) -> None:
    """The explicit voids (`Sample.voids`), hatched, over either drawing: colouring the
    grains never colours them (a raster leaves them blank)."""
    from matplotlib.collections import PolyCollection

    if len(vertices):
        ax.add_collection(
            PolyCollection(
                vertices,
                facecolors=color,
                edgecolors=edgecolor,
                linewidths=0.15 if linewidth is None else linewidth,
                hatch="//",
            ),
            autolim=False,
        )


def initial_by_position(sample: Sample) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices, material)`` of the initial triangles by position (the order of `leaves` on
    a new sample, which `material_map` and `voids` follow; voids get material −1)."""
    elements = np.sort(np.concatenate([sample.initial_triangles(), sample.void_elements()]))
    which = np.asarray(sample.material_map).astype(np.int64)
    which[list(sample.voids)] = -1
    return sample.vertices(elements), which


def material_regions(sample: Sample, names: dict | None = None) -> tuple:
    """``(label, outline segments, triangles)`` per material of a sample of several, none for
    one or beyond `MATERIAL_LEGEND_LIMIT`. The outline is the edges of its initial triangles
    that no other of the same material shares (voids excluded). `names` maps a name to its
    ``(m, a, sigma0)`` (a scene's ``[materials]``): the materials are then named so and listed
    in its order; else ``material 1``, ``material 2`` in the order of `Sample.materials`."""
    mats = sample.materials
    if not 1 < len(mats) <= MATERIAL_LEGEND_LIMIT:
        return ()
    order = list(range(len(mats)))
    labels = [f"material {k + 1}" for k in order]
    if names:
        given = {tuple(float(v) for v in spec): name for name, spec in names.items()}
        known = [tuple(float(v) for v in m) for m in mats]
        missing = [m for m in known if m not in given]
        if missing:
            raise ValueError(f"material_names names no material of (m, a, sigma0) = {missing[0]}")
        rank = {spec: i for i, spec in enumerate(given)}
        order.sort(key=lambda k: rank[known[k]])
        labels = [f"material {given[m]}" for m in known]
    verts, which = initial_by_position(sample)
    sigma = len({m.sigma0 for m in mats}) > 1
    out = []
    for k in order:
        mat, tri = mats[k], verts[which == k]
        edges = tri[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2, 2)
        # An edge is keyed by its end points rounded (one grid point computed from two
        # triangles may differ in the last bits), in either direction.
        key = np.round(edges, 9).reshape(-1, 4)
        swap = (key[:, 0] > key[:, 2]) | ((key[:, 0] == key[:, 2]) & (key[:, 1] > key[:, 3]))
        key[swap] = key[swap][:, [2, 3, 0, 1]]
        _, first, count = np.unique(key, axis=0, return_index=True, return_counts=True)
        label = f"{labels[k]}: m = {mat.m:g}, a = {mat.a:g}" + (
            f", σ0 = {mat.sigma0:g}" if sigma else ""
        )
        out.append((label, edges[first[count == 1]], tri))
    return tuple(out)


def outline_materials(ax: Axes, regions: tuple, tint: bool = False) -> None:
    """Each material's region outlined in its own colour (and tinted, with `tint`), keyed in
    a legend below the axes. Where two regions meet their outlines are dashed in turn, so both
    colours show."""
    import matplotlib
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.patches import Patch

    if not regions:
        return
    colors = matplotlib.colormaps["tab10"].colors
    n, dash = len(regions), 4.0
    handles = []
    for k, (label, segments, triangles) in enumerate(regions):
        color = colors[k % len(colors)]
        if tint:
            coll = PolyCollection(
                triangles, facecolors=[(*color, _TINT_ALPHA)], edgecolors="none", zorder=3
            )
            coll.set_gid("material-tint")
            ax.add_collection(coll, autolim=False)
        coll = LineCollection(
            segments,
            colors=[color],
            linewidths=2.2,
            linestyles=[(k * dash, (dash, dash * (n - 1)))],
            zorder=4,
            clip_on=False,  # (whole on the grid's sides, not half cut by the axes)
        )
        coll.set_gid("material-outline")
        ax.add_collection(coll, autolim=False)
        face = (*color, _TINT_ALPHA) if tint else "none"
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


def over_picture(ax: Axes, sample: Sample, win: tuple, mappable, color_by: str, lo: int, hi: int):
    """What lies over and beside the engine's picture of `sample` (the movie's, the
    explorer's): the initial grid's edges, the voids, the materials' outlines, the axes of
    `win`, and the colour bar of the whole sample's scale (returned)."""
    grid_edges(ax, sample_grid_edges(sample))
    voids(ax, sample.vertices(sample.void_elements()))
    outline_materials(ax, material_regions(sample))
    plane_axes(ax, win)
    return colour_bar(ax, mappable, color_by, colour_scale(color_by, None, lo, hi)[2], lo, hi)


def plane_axes(ax: Axes, win: tuple[float, float, float, float]) -> None:
    """Limits, equal aspect and labels of a drawing of the plane grid."""
    ax.set_xlim(win[0], win[1])
    ax.set_ylim(win[2], win[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (grid of unit area)")
    ax.set_ylabel("y (grid of unit area)")
