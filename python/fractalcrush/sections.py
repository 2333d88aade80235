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

Lengths are in the sample's unit (the block's corner at the origin). The drawing of the
sections (`figure12_sections`, `section_pattern`) lives with the other figures, in
`fractalcrush.plot`, above this module.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .history import FractalFit, History

if TYPE_CHECKING:
    from .sample import Sample

__all__ = ["AXES", "Section", "sample_fit", "section", "section_dimension", "slice_sample"]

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
        """E.g. ``"x = 0.5 (50.0 % across the block)"``: the plane's position (length unit)
        and its fraction of the block's extent along the axis."""
        frac = self.position / self.extent[self.axis]
        return f"{AXES[self.axis]} = {self.position:.4g} ({100 * frac:.1f} % across the block)"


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
    if sample.dimension != 3:
        raise ValueError(f"sections are of a 3-D sample (grid=(i, j, k)); got {sample.grid}")
    v = sample.vertices()
    # the block's corner is at the origin and the leaves fill it
    extent = tuple(float(x) for x in v.max(axis=(0, 1)))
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
