"""Figure 12 in three dimensions: planar sections through a sample of tetrahedra.

A 3-D sample cannot be drawn whole, so, as a petrologist cuts a thin section of a breccia, it is
drawn in slices: the plane ``x_axis = c`` cuts each tetrahedron that straddles it in a triangle
(one vertex on one side) or a quadrilateral (two on each), computed from the sample's exact
vertices, and the cut grains are coloured by size order. The grains a slice cuts have their own
fractal dimension (`section_dimension`): a grain of size d is cut by a random plane with a
probability ∝ d, so for a 3-D fractal of dimension D the grains cut number ``N(≥ d) ∝
d^−(D−1)`` — the dimension of a section is about one less than that of the volume, which is
what sets the 2-D model's D beside the 2.5–2.6 measured on crushed materials
(docs/three-d.md).

Lengths are in the sample's unit (the block's corner at the origin); the drawing functions
import matplotlib inside them and return an axes or a figure, as `fractalcrush.plot` does.
"""

from __future__ import annotations

import dataclasses
import textwrap
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .history import FractalFit, History

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .sample import Sample

__all__ = [
    "AXES",
    "Section",
    "figure12_sections",
    "section",
    "sample_fit",
    "section_dimension",
    "section_pattern",
    "slice_sample",
    "write_figure12",
]

#: Names of the three axes; a section normal to axis ``a`` is drawn in the other two, in order.
AXES = ("x", "y", "z")

#: A fraction of the block's extent by which the default planes sit off its middle: the middle
#: of a block of cubes is a dyadic coordinate, on which whole faces lie, and a plane in a face
#: cuts neither of the tetrahedra on its two sides with positive area. Any float is dyadic, but
#: a vertex would have to be some 40 bisections deep to lie on this one.
OFF_MIDDLE = 1.0 / 3.0 * 2.0**-12


@dataclass(frozen=True)
class Section:
    """The cut of a sample of tetrahedra by the plane ``x_axis = position``.

    Attributes
    ----------
    axis : int
        0, 1 or 2: the axis normal to the plane.
    position : float
        Where the plane cuts that axis (length unit of the sample).
    polygons : ndarray of float64, (m, 4, 2)
        One polygon per tetrahedron cut, in the plane's two other coordinates (in axis order):
        a quadrilateral, or a triangle with its last vertex repeated; counter-clockwise or not.
    size_orders : ndarray of int64, (m,)
        Size order r of each tetrahedron cut.
    indices : ndarray of int64, (m,)
        Which of the tetrahedra given (the rows of the vertices) each polygon is.
    extent : tuple of float
        The block's extent along the three axes.
    """

    axis: int
    position: float
    polygons: np.ndarray
    size_orders: np.ndarray
    indices: np.ndarray
    extent: tuple[float, float, float]

    @property
    def areas(self) -> np.ndarray:
        """Area of each polygon (shoelace), length unit squared."""
        x, y = self.polygons[..., 0], self.polygons[..., 1]
        return 0.5 * np.abs(np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, 1))

    @property
    def counts(self) -> np.ndarray:
        """Tetrahedra cut per size order r = 0, 1, … (int64)."""
        if not len(self.size_orders):
            return np.zeros(1, dtype=np.int64)
        return np.bincount(self.size_orders, minlength=1).astype(np.int64)

    @property
    def label(self) -> str:
        """E.g. ``"x = 0.500 X"``: the plane as a fraction of the block's extent."""
        frac = self.position / self.extent[self.axis]
        return f"{AXES[self.axis]} = {frac:.3f} {AXES[self.axis].upper()}"


def section(
    vertices: np.ndarray,
    size_orders: np.ndarray,
    axis: int,
    position: float,
    extent: tuple[float, float, float] | None = None,
) -> Section:
    """Cut tetrahedra `vertices` (``(n, 4, 3)``, any vertex order) of size orders `size_orders`
    by the plane ``x_axis = position``. A tetrahedron is cut if its vertices lie strictly on
    both sides; a vertex in the plane counts on neither, so a tetrahedron touching it at a
    vertex, an edge or a face is not cut (the polygon would have no area). `extent` is the
    block's (default: the largest coordinate of the vertices along each axis)."""
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 3 or v.shape[1:] != (4, 3):
        raise ValueError(f"vertices must have shape (n, 4, 3), got {v.shape}")
    r = np.asarray(size_orders, dtype=np.int64)
    if r.shape != (len(v),):
        raise ValueError(f"size_orders must have shape ({len(v)},), got {r.shape}")
    if axis not in (0, 1, 2):
        raise ValueError(f"axis must be 0, 1 or 2, got {axis!r}")
    if extent is None:
        extent = tuple(float(x) for x in v.max(axis=(0, 1))) if len(v) else (1.0, 1.0, 1.0)
    s = v[:, :, axis] - float(position)
    cut = np.flatnonzero((s.min(axis=1) < 0) & (s.max(axis=1) > 0))
    v, s = v[cut], s[cut]
    pos = s > 0
    # negatives first: [n, n, n, p] (one above), [n, p, p, p] (one below) or [n, n, p, p]
    order = np.argsort(pos, axis=1, kind="stable")
    vv = np.take_along_axis(v, order[:, :, None], axis=1)
    ss = np.take_along_axis(s, order, axis=1)
    above = pos.sum(axis=1)

    def crossing(a: int, b: int) -> np.ndarray:
        # every case is computed for every tetrahedron and the right one kept: a pair on one
        # side (not a crossing there) may have equal distances
        den = ss[:, a] - ss[:, b]
        t = ss[:, a] / np.where(den == 0.0, 1.0, den)
        return vv[:, a] + t[:, None] * (vv[:, b] - vv[:, a])

    one_above = np.stack([crossing(3, 0), crossing(3, 1), crossing(3, 2), crossing(3, 2)], 1)
    one_below = np.stack([crossing(0, 1), crossing(0, 2), crossing(0, 3), crossing(0, 3)], 1)
    # the quadrilateral's edges lie on the four faces: p1n1, p1n2, p2n2, p2n1 in turn
    two_each = np.stack([crossing(2, 0), crossing(2, 1), crossing(3, 1), crossing(3, 0)], 1)
    which = above[:, None, None]
    p3 = np.where(which == 1, one_above, np.where(which == 3, one_below, two_each))
    keep = [a for a in range(3) if a != axis]
    return Section(
        axis=axis,
        position=float(position),
        polygons=p3[:, :, keep],
        size_orders=r[cut],
        indices=cut.astype(np.int64),
        extent=tuple(float(x) for x in extent),  # type: ignore[arg-type]
    )


def _block_extent(sample: Sample, vertices: np.ndarray) -> tuple[float, float, float]:
    """The block's extent from the initial grid's vertices: the largest coordinate of the
    leaves' vertices along each axis (the corner is at the origin, and the leaves fill it)."""
    if sample.dimension != 3:
        raise ValueError(f"sections are of a 3-D sample (grid=(i, j, k)); got {sample.grid}")
    return tuple(float(x) for x in vertices.max(axis=(0, 1)))  # type: ignore[return-value]


def slice_sample(sample: Sample, axis: int, fraction: float | None = None) -> Section:
    """The section of 3-D `sample` normal to `axis` (0, 1, 2 or ``"x"``, ``"y"``, ``"z"``) at
    `fraction` of the block's extent (in (0, 1); default the middle moved by `OFF_MIDDLE`, off
    the faces that lie in the middle plane)."""
    if isinstance(axis, str):
        if axis not in AXES:
            raise ValueError(f"axis must be 0, 1, 2, 'x', 'y' or 'z', got {axis!r}")
        axis = AXES.index(axis)
    if fraction is None:
        fraction = 0.5 + OFF_MIDDLE
    if not 0.0 < float(fraction) < 1.0:
        raise ValueError(f"fraction must be in (0, 1), got {fraction!r}")
    v = sample.vertices()
    extent = _block_extent(sample, v)
    r = sample.size_orders[sample.leaves().astype(np.int64)]
    return section(v, r, axis, float(fraction) * extent[axis], extent)


def section_dimension(cut: Section | np.ndarray, fit: tuple[int, int] | None = None) -> FractalFit:
    """Fractal dimension of the grains a section cuts: the fit of `History.fractal_dimension`
    (the same `is_fractal` rule) to the cumulative count of the cut tetrahedra by their own
    size ``d_r ∝ 2^(−r/3)``, with the bound of the plane, D ≤ 2 (the polygons fill the
    section). `cut` is a `Section` or its counts per size order. `fit` is the range of size
    orders, clipped to those the section holds; give the sample's own (`sample_fit`) to set
    the two side by side. By default the history's: up to the order of ``d10`` by mass, which
    for the grains of a section (the large ones weigh most) is often too short a range."""
    counts = cut.counts if isinstance(cut, Section) else np.asarray(cut, dtype=np.int64)
    if not counts.any():
        raise ValueError("the section cuts no tetrahedron: no dimension to fit")
    if fit is not None:
        present = np.flatnonzero(counts)
        fit = (max(int(fit[0]), int(present[0])), min(int(fit[1]), int(present[-1])))
        if fit[0] >= fit[1]:
            fit = (int(present[0]), int(present[-1]))
    width = len(counts)
    h = History(
        stress=np.zeros(0),
        n_triangles=np.zeros(0, dtype=np.int64),
        passes=np.zeros(0, dtype=np.int64),
        splits=np.zeros((0, width), dtype=np.int64),
        hit_max_passes=np.zeros(0, dtype=bool),
        initial_counts=counts,
        d0=1.0,
        parameters={"dimension": 3, "grid": [1, 1, 1]},
    )
    return dataclasses.replace(h.fractal_dimension(-1, fit=fit), embedding=2, grains="tetrahedra")


def sample_fit(sample: Sample) -> tuple[int, int] | None:
    """The size orders ``(r_min, r_max)`` of the 3-D sample's own fractal fit (its history's
    default), or None before any increment."""
    h = sample.history
    if not len(h):
        return None
    ff = h.fractal_dimension()
    return ff.r_min, ff.r_max


# -- drawing --------------------------------------------------------------------------------
def _size_scale(cmap: Any, lo: int, hi: int):
    import matplotlib
    from matplotlib.colors import BoundaryNorm

    cm = matplotlib.colormaps[cmap or "turbo"] if not hasattr(cmap, "N") else cmap
    cm = cm.resampled(hi - lo + 1)
    return cm, BoundaryNorm(np.arange(lo - 0.5, hi + 1.0), cm.N)


#: Above this many polygons a section is drawn without edges, which would hide the colours.
EDGE_LIMIT = 20_000


def section_pattern(
    cut: Section,
    ax: Axes | None = None,
    *,
    cmap: Any = None,
    orders: tuple[int, int] | None = None,
    linewidth: float | None = None,
    colorbar: bool = True,
    fit: tuple[int, int] | None = None,
) -> Axes:
    """Draw section `cut`: each cut tetrahedron's polygon filled with the colour of its size
    order (one colour per order in `orders`, default those cut), edges in black when there are
    at most `EDGE_LIMIT` of them; the axes in the sample's length unit, equal aspect, titled
    with the plane, the grains cut and their `section_dimension` (over size orders `fit`)."""
    from matplotlib.collections import PolyCollection

    if ax is None:
        import matplotlib.pyplot as plt

        ax = plt.figure(figsize=(6.0, 5.5), layout="constrained").add_subplot()
    r = cut.size_orders
    lo, hi = orders if orders is not None else (int(r.min()), int(r.max())) if len(r) else (0, 0)
    cm, norm = _size_scale(cmap, lo, hi)
    if linewidth is None:
        linewidth = 0.0 if len(r) > EDGE_LIMIT else max(0.05, 0.6 / np.sqrt(max(len(r), 1) / 50))
    coll = PolyCollection(
        cut.polygons,
        closed=True,
        array=r,
        cmap=cm,
        norm=norm,
        edgecolors="black" if linewidth > 0 else "face",
        linewidths=max(linewidth, 0.0),
    )
    ax.add_collection(coll)
    keep = [a for a in range(3) if a != cut.axis]
    ax.set_xlim(0.0, cut.extent[keep[0]])
    ax.set_ylim(0.0, cut.extent[keep[1]])
    ax.set_aspect("equal")
    ax.set_xlabel(AXES[keep[0]])
    ax.set_ylabel(AXES[keep[1]])
    title = f"section {cut.label}: {len(r):,} tetrahedra cut"
    if len(r):
        ff = section_dimension(cut, fit)
        if ff.is_fractal:
            title += f"\nD = {ff.dimension:.2f} of the grains cut (R² = {ff.r2:.3f})"
        else:
            title += "\n" + textwrap.fill(f"no fractal range: {ff.reason}", 60)
    ax.set_title(title, fontsize="small")
    if colorbar:
        cb = ax.figure.colorbar(coll, ax=ax, shrink=0.85, pad=0.02)
        cb.set_label("size order r   (d/d₀ = 2^(−r/3))")
        step = max(1, int(np.ceil((hi - lo + 1) / 12)))
        cb.set_ticks(np.arange(lo, hi + 1, step))
        cb.minorticks_off()
    return ax


def figure12_sections(
    sample: Sample,
    fig: Figure | None = None,
    *,
    fractions: tuple[float | None, float | None, float | None] = (None, None, None),
    cmap: Any = None,
) -> Figure:
    """Figure 12 of a 3-D sample: three orthogonal sections (normal to x, y and z, at
    `fractions` of the block, default its middle moved by `OFF_MIDDLE`), coloured by size
    order on one scale, each titled with the D of the grains it cuts over the size orders of
    the sample's own fit (`sample_fit`), the whole with the sample's grid, model, state and
    D."""
    from matplotlib.figure import Figure as _Figure

    cuts = [slice_sample(sample, a, f) for a, f in enumerate(fractions)]
    present = [c.size_orders for c in cuts if len(c.size_orders)]
    r = np.concatenate(present) if present else np.zeros(1, dtype=np.int64)
    orders = (int(r.min()), int(r.max()))
    if fig is None:
        fig = _Figure(figsize=(16.0, 6.0), layout="constrained")
    axes = fig.subplots(1, 3)
    for k, (cut, ax) in enumerate(zip(cuts, axes, strict=True)):
        section_pattern(cut, ax, cmap=cmap, orders=orders, colorbar=k == 2, fit=sample_fit(sample))
    p = sample.parameters()
    grid = " × ".join(str(n) for n in sample.grid)
    h = sample.history
    state = f"{sample.n_in_sample:,} tetrahedra"
    if len(h):
        state += f", σ/σ₀ = {h.stress[-1] / float(np.max(p['sigma0'])):.3g}"
        ff = h.fractal_dimension()
        state += f"; the sample's D = {ff.dimension:.2f}" if ff.is_fractal else "; no fractal range"
    fig.suptitle(
        f"Sections through the fractured tetrahedra at end of analysis\n{grid} grid, "
        f"m = {_plain(p['m'])}, a = {_plain(p['a'])}, {p['strength']} strengths, "
        f"seed {sample.seed}: {state}",
        fontsize="medium",
    )
    return fig


def write_figure12(sample: Sample, fh: Any, *, fmt: str, dpi: int) -> None:
    """`figure12_sections` of `sample` into the binary file `fh`, as ``fractalcrush run``
    writes its Figure 12 for a 3-D grid (a figure outside pyplot; PNG at zlib level 1)."""
    from matplotlib.figure import Figure as _Figure

    fig = _Figure(figsize=(16.0, 6.0), layout="constrained")
    figure12_sections(sample, fig=fig)
    extra = {"pil_kwargs": {"compress_level": 1}} if fmt == "png" else {}
    fig.savefig(fh, format=fmt, dpi=dpi, **extra)


def _plain(x: Any) -> str:
    return f"{x:g}" if isinstance(x, (int, float)) else "per material"
