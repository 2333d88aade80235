"""Matplotlib figures of a sample and of its compression: the paper's Figure 12 (the pattern of
fractured triangles; a block of tetrahedra as sections) and the seven panels of Figure 13
(particle-size distributions, void ratio, uniformity coefficient and d10 against stress), the
figure of a parameter study, the crush as a movie, and an explorer of Figure 12.

The engine never imports this package, and it imports matplotlib only inside its functions.
Each panel function takes ``ax=None`` (a new figure and axes when None) and returns the axes;
the ``figure*`` functions return a `matplotlib.figure.Figure`. Nothing calls ``plt.show()``.

`figure13` also takes a ``history.npz`` or a run folder (what ``fractalcrush run`` wrote), and
`figure_sweep` a sweep's store folder or a summary/runs file, so that figures can be drawn again
without re-running; ``fractalcrush plot DIR`` does it for a run folder.

Units: lengths are in the engine's unit, in which the grid has unit area (so a square grid has
side 1 and the initial triangles have equal sides ``d0 = 1 / sqrt(i j)``); the size axes show
``d / d0`` unless ``relative=False``. Stress is shown as ``σ / σ0``.

The modules, from the bottom up: ``_toolkit`` (colour scales and bars, grid edges, material
outlines, extents, the pixel budget), then ``pattern`` (Figure 12), ``panels`` (Figure 13),
``sweep_figure``, ``sections`` (Figure 12 of a block), ``movie`` and ``explorer``; none imports
this package's root.

>>> from fractalcrush import Sample, plot
>>> s = Sample(seed=0)
>>> h = s.compress(until_triangles=130_000)
>>> plot.figure12(s).savefig("fig12.png", dpi=200)  # doctest: +SKIP
>>> plot.figure13(h).savefig("fig13.png")  # doctest: +SKIP
"""

from ._toolkit import GRID_EDGE_LIMIT, MATERIAL_LEGEND_LIMIT, PIXEL_BUDGET
from .calibration import figure_calibration
from .explorer import Explorer, explore
from .movie import Movie, animate, frame_increments
from .panels import (
    FIGURE13_SIZE,
    SNAPSHOT_CMAP,
    d10,
    figure13,
    log_number_larger,
    log_percent_larger,
    percent_larger_by_number,
    percent_smaller_by_mass,
    uniformity_coefficient,
    void_ratio,
)
from .pattern import (
    PICTURE_LINE_LIMIT,
    RASTER_PIXELS,
    VECTOR_LIMIT,
    Picture,
    figure12,
    fracture_pattern,
)
from .sections import figure12_sections, section_pattern
from .sweep_figure import SWEEP_PANELS, figure_sweep

__all__ = [
    "Explorer",
    "FIGURE13_SIZE",
    "GRID_EDGE_LIMIT",
    "MATERIAL_LEGEND_LIMIT",
    "Movie",
    "PICTURE_LINE_LIMIT",
    "PIXEL_BUDGET",
    "Picture",
    "RASTER_PIXELS",
    "SNAPSHOT_CMAP",
    "SWEEP_PANELS",
    "VECTOR_LIMIT",
    "animate",
    "d10",
    "explore",
    "figure12",
    "figure12_sections",
    "figure13",
    "figure_calibration",
    "figure_sweep",
    "fracture_pattern",
    "frame_increments",
    "log_number_larger",
    "log_percent_larger",
    "percent_larger_by_number",
    "percent_smaller_by_mass",
    "section_pattern",
    "uniformity_coefficient",
    "void_ratio",
]
