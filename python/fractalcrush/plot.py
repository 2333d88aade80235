"""Matplotlib figures of a sample and of its compression: the paper's Figure 12 (the pattern of
fractured triangles) and the seven panels of Figure 13 (particle-size distributions, void ratio,
uniformity coefficient and d10 against stress).

The engine never imports this module, and it imports matplotlib only inside its functions. Each
panel function takes ``ax=None`` (a new figure and axes when None) and returns the axes; the
``figure*`` functions return a `matplotlib.figure.Figure`. Nothing calls ``plt.show()``.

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

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .history import DEFAULT_E0, DEFAULT_K

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .history import History
    from .sample import Sample

__all__ = [
    "GRID_EDGE_LIMIT",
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

_STRESS_LABEL = r"macroscopic stress $\bar\sigma/\sigma_0$ (log scale)"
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
    return rf"$\bar\sigma/\sigma_0$ = {history.stress[increment] / _sigma0(history):.3g}"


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
        return r"$\log_2(d/d_0)$" if log2 else r"particle size $d/d_0$ (log scale)"
    unit = "length unit: grid of unit area"
    return rf"$\log_2 d$ ({unit})" if log2 else f"particle size $d$ ({unit}; log scale)"


def _integer_ticks(axis) -> None:
    from matplotlib.ticker import MaxNLocator

    axis.set_major_locator(MaxNLocator(integer=True, steps=[1, 2, 5, 10]))


def _log_stress_axis(ax: Axes) -> None:
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    ax.set_xscale("log")
    ax.xaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
    ax.xaxis.set_minor_locator(LogLocator(base=10.0, subs=np.arange(1.0, 10.0)))
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel(_STRESS_LABEL)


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
        return cm, norm, r"size order $r$   ($d/d_0 = 2^{-r/2}$)"
    cm = matplotlib.colormaps[cmap or "plasma"] if not hasattr(cmap, "N") else cmap
    return cm, LogNorm(vmin=3, vmax=max(hi, 4)), "co-ordination number $C$ (log scale)"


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
        Vector drawing: edges (black; 0.15 pt, or 0.05 pt when coloured) and the face colour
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
    else:
        i, j = sample.grid
        x0, x1, y0, y1 = _check_extent(extent) or (0.0, i * sample.d0, 0.0, j * sample.d0)
        mappable, lo, hi = _vector_pattern(
            sample, ax, color_by, cmap, linewidth, edgecolor, facecolor, kwargs
        )
        voids = sample.vertices(sample.void_elements())
    _voids(voids, ax, void_color, edgecolor, linewidth)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("$x$ (grid of unit area)")
    ax.set_ylabel("$y$ (grid of unit area)")
    if color_by is not None and colorbar:
        _colour_bar(ax, mappable, color_by, _colour_scale(color_by, cmap, lo, hi)[2], lo, hi)
    return ax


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
        size = (7.5, 7.0) if kw.get("color_by") or raster else (7.0, 7.0)
        fig = _pyplot().figure(figsize=size, layout="constrained")
    ax = fig.add_subplot()
    fracture_pattern(sample, ax=ax, raster=raster, **{k: v for k, v in kw.items() if k != "raster"})
    ax.set_title(title, fontsize="medium")
    return fig


def _figure12_title(sample: Sample, raster: bool) -> str:
    h = sample.history
    state = f"{sample.n_in_sample:,} triangles"
    if len(h):
        state += rf", $\bar\sigma/\sigma_0$ = {h.stress[-1] / _sigma0(h):.3g}"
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
    for inc, color, label, populated in _snapshots(history):
        d, p = curve(inc)
        x = _size_axis(history, d, relative)
        ax.plot(x[populated], p[populated], "o-", color=color, ms=3, lw=1.3, label=label)
    ax.set_xscale("log")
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
        "percentage by number larger than $d$ (%)",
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
    ax.set_ylabel("$\\log_2$(percentage by number larger than $d$)")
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
    ax.set_ylabel("$\\log_2$(number larger than $d$)")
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
        "percentage by mass smaller than $d$ (%)",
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
    and ``e0`` default to `DEFAULT_K`, `DEFAULT_E0`: the paper's arbitrary e0 = 0.7), against
    the stress (log scale). ``snapshots`` marks the states of panels (a)-(d)."""
    _require_increments(history)
    k = DEFAULT_K if k is None else k
    e0 = DEFAULT_E0 if e0 is None else e0
    ax = _new_axes(ax)
    x = history.stress / _sigma0(history)
    # The panel marks where eq. (10) ends (below) rather than warning: it is seen there.
    e = history._void_ratio(k, e0)
    ax.plot(x, e, "-", color="black", lw=1.3, label=f"eq. (10): $e_0$ = {e0:g}, K = {k:g} σ0")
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
    ax.set_ylabel("void ratio $e$")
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
    ax.set_ylabel("uniformity coefficient $U_c = d_{60}/d_{10}$")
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
    ax.set_ylabel("$\\log_2(d_{10}/d_0)$")
    _integer_ticks(ax.yaxis)
    return ax


def _summary(history: History, k: float, e0: float) -> str:
    p = history.parameters
    lines = []
    if p:
        grid = p.get("grid", ("?", "?"))
        lines.append(f"{grid[0]} × {grid[1]} grid, {_model_text(p)}, seed {p.get('seed', '?')}")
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


def figure13(
    history: History,
    fig: Figure | None = None,
    *,
    k: float | None = None,
    e0: float | None = None,
) -> Figure:
    """The paper's Figure 13, "Example of output from the numerical simulation": panels (a)-(g)
    on a 4 × 2 grid; the eighth cell holds the snapshot legend shared by (a)-(d) (and marked
    by the dots of (e)-(g)) and a summary of the run. ``k`` and ``e0`` are eq. (10)'s, for
    panel (e) (defaults `DEFAULT_K`, `DEFAULT_E0`)."""
    _require_increments(history)
    k = DEFAULT_K if k is None else k
    e0 = DEFAULT_E0 if e0 is None else e0
    if fig is None:
        fig = _pyplot().figure(figsize=(11.0, 15.0), layout="constrained")
    axes = fig.subplots(4, 2).ravel()
    percent_larger_by_number(history, axes[0], legend=False)
    log_percent_larger(history, axes[1], legend=False)
    log_number_larger(history, axes[2], legend=False)
    percent_smaller_by_mass(history, axes[3], legend=False)
    void_ratio(history, axes[4], k=k, e0=e0)
    uniformity_coefficient(history, axes[5])
    d10(history, axes[6])
    fit_lines = [ln for ln in axes[1].get_lines() if ln.get_gid() == _FIT_GID]
    if fit_lines:
        _legend(axes[1], "lower left", handles=fit_lines)
    titles = (
        "(a) percentage by number larger than $d$",
        "(b) $\\log_2$(percentage by number larger than $d$)",
        "(c) $\\log_2$(number larger than $d$)",
        "(d) percentage by mass smaller than $d$",
        "(e) void ratio",
        "(f) uniformity coefficient",
        "(g) $\\log_2(d_{10}/d_0)$",
    )
    for ax, title in zip(axes, titles, strict=False):
        ax.set_title(title, loc="left", fontsize="medium")
    info = axes[7]
    info.axis("off")
    handles, labels = axes[0].get_legend_handles_labels()
    info.legend(
        handles,
        labels,
        loc="upper left",
        title=f"snapshots (every {history.snapshot_every} increments, and the last)",
        frameon=False,
        ncols=2,
        fontsize="small",
    )
    info.text(0.0, 0.0, _summary(history, k, e0), transform=info.transAxes, va="bottom", ha="left")
    fig.suptitle("Example of output from the numerical simulation (after Figure 13)")
    return fig


# -- parameter studies ----------------------------------------------------------------------
#: Quantities of `figure_sweep`: (summary column prefix, axis label, log scale).
SWEEP_PANELS = (
    ("fractal_dimension", "fractal dimension D", False),
    ("uniformity_coefficient", "uniformity coefficient $U_c$", True),
    ("stress", r"final stress $\bar\sigma/\sigma_0$", True),
    ("void_ratio", "void ratio e (eq. (10))", False),
)


def figure_sweep(summary, parameters, fig: Figure | None = None) -> Figure:
    """Each quantity of a sweep (rows: D, U_c, final σ, e) against each swept parameter
    (columns), one line per combination of the other parameters, error bars the confidence
    interval of the mean across seeds (`fractalcrush.summarize_sweep`). D is the mean over the
    runs whose fit has a fractal range: a point with none has no D and is not drawn, one with
    a range in fewer than half its seeds is drawn hollow. Each column's legend sits below it,
    clear of the data."""
    plt = _pyplot()
    parameters = list(parameters)
    rows = len(SWEEP_PANELS)
    cols = max(len(parameters), 1)
    if fig is None:
        fig = plt.figure(figsize=(4.2 * cols, 2.9 * rows), layout="constrained")
    # one x axis per column: a point without D leaves the D row the same range as the rest
    axes = fig.subplots(rows, cols, squeeze=False, sharex="col")
    for j, x in enumerate(parameters):
        others = [p for p in parameters if p != x]
        groups = summary.groupby(others, sort=False) if others else [((), summary)]
        xs = list(dict.fromkeys(summary[x]))
        numeric = all(isinstance(v, (int, float, np.integer, np.floating)) for v in xs)
        for key, g in groups:
            key = key if isinstance(key, tuple) else (key,)
            label = ", ".join(f"{p}={v}" for p, v in zip(others, key, strict=False)) or None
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
                line = ax.errorbar(
                    xv,
                    mean,
                    yerr=np.nan_to_num(err),
                    marker="o",
                    ms=4,
                    capsize=2,
                    lw=1,
                    label=label if i == 0 else None,
                )
                if q == "fractal_dimension":
                    hollow = g["is_fractal"].to_numpy(float) < 0.5
                    ax.plot(
                        np.asarray(xv, float)[hollow],
                        mean[hollow],
                        "o",
                        ms=7,
                        mfc="white",
                        color=line.lines[0].get_color(),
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
        if others:
            handles, labels = axes[0, j].get_legend_handles_labels()
            axes[-1, j].legend(
                handles,
                labels,
                fontsize=6,
                ncol=2,
                title=f"lines: {', '.join(others)}",
                title_fontsize=7,
                loc="upper center",
                bbox_to_anchor=(0.5, -0.28),
            )
    return fig
