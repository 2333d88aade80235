"""Figure 12 of a block of tetrahedra: its sections (`fractalcrush.sections`) drawn, each cut
grain filled with the colour of its size order, on one scale for the three planes."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..sections import AXES, Section, sample_fit, section_dimension, slice_sample
from . import _toolkit as tk

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..sample import Sample

__all__ = ["EDGE_LIMIT", "figure12_sections", "section_pattern"]

#: Size of the figure of three sections (inches).
SECTIONS_SIZE = (16.0, 6.0)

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

    ax = tk.new_axes(ax, figsize=(6.0, 5.5))
    r = cut.size_orders
    lo, hi = orders if orders is not None else (int(r.min()), int(r.max())) if len(r) else (0, 0)
    cm, norm, label = tk.colour_scale("size", cmap, lo, hi, dimension=3)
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
            title += "\n" + tk.wrap(f"no fractal range: {ff.reason}", 60)
    ax.set_title(title, fontsize="small")
    if colorbar:
        tk.colour_bar(ax, coll, "size", label, lo, hi)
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
    cuts = [slice_sample(sample, a, f) for a, f in enumerate(fractions)]
    present = [c.size_orders for c in cuts if len(c.size_orders)]
    r = np.concatenate(present) if present else np.zeros(1, dtype=np.int64)
    orders = (int(r.min()), int(r.max()))
    if fig is None:
        fig = tk.pyplot().figure(figsize=SECTIONS_SIZE, layout="constrained")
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


def _plain(x: Any) -> str:
    return f"{x:g}" if isinstance(x, (int, float)) else "per material"
