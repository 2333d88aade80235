"""Figure 12 to look into: a figure of the sample that the engine draws again, at the pixels
the axes fill, for whatever region they show, each time the view changes (zoom, pan, or
``set_xlim``/``set_ylim``), so that a sample of 10^8 triangles can be followed down to single
triangles. Works on any matplotlib backend, and in a notebook with ipympl (``%matplotlib
widget``). A block of tetrahedra is drawn as its sections (`figure12_sections`).

>>> from fractalcrush import Sample, plot
>>> s = Sample(seed=0)
>>> h = s.compress(until_triangles=130_000)
>>> fig = plot.explore(s)  # doctest: +SKIP
>>> fig.axes[0].set_xlim(0.40, 0.45); fig.axes[0].set_ylim(0.40, 0.45)  # doctest: +SKIP
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from . import _toolkit as tk

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..sample import Sample

#: The picture's side is kept within what `Sample.raster` draws.
_MAX_SIDE = 8192


def explore(
    sample: Sample, ax: Axes | None = None, *, color_by: str = "size", cmap: Any = None
) -> Figure:
    """Figure 12 of `sample` that redraws from the engine at full detail whenever its view
    changes: each change of the axes' limits, and each draw after a change of their size, asks
    the engine (`Sample.raster`) for the region shown at the axes' own pixels, so a zoom shows
    what is there, down to single triangles (a pixel holding several shows the finest size
    order among them). The colour bar is fixed for the whole sample (from the initial order to
    the finest present, or co-ordination 3 to the largest), and the edges of the initial grid
    and the voids stay drawn over the picture.

    Parameters
    ----------
    sample : Sample
        Read at each redraw (so a sample compressed further shows its new state at the next
        change of view; the colour bar keeps the range it was drawn with). A block of
        tetrahedra is drawn as its three sections (`figure12_sections`), not redrawn.
    ax : Axes, optional
        Draw into these axes (default: a new pyplot figure).
    color_by : "size" or "coordination"
    cmap : colormap or name, optional
        As `fracture_pattern`'s.

    Returns the figure; ``fig.explorer`` is the `Explorer` (its ``redraws`` counts the
    pictures the engine has drawn, ``window`` and ``pixels`` say what the last one covers).
    A redraw costs what `Sample.raster` costs for the region shown: about 1 s per 10^7
    triangles in view, plus the pixels; a zoom, which sets both limits, draws twice.
    """
    if color_by not in ("size", "coordination"):
        raise ValueError(f"color_by must be 'size' or 'coordination', got {color_by!r}")
    if sample.dimension == 3:
        from .sections import figure12_sections

        return figure12_sections(sample, None if ax is None else ax.figure, cmap=cmap)
    if ax is None:
        _, ax = tk.pyplot().subplots(figsize=(7.5, 7.0), layout="constrained")
    explorer = Explorer(sample, ax, color_by=color_by, cmap=cmap)
    fig = ax.figure
    fig.explorer = explorer  # type: ignore[attr-defined] (keeps the callbacks alive)
    return fig  # type: ignore[return-value]


class Explorer:
    """The picture of `explore`: an image whose pixels the engine draws again whenever the
    axes' limits change (as matplotlib's own "viewlims" example does), and after a draw that
    found the axes resized (a layout engine placing them, a window resized)."""

    def __init__(self, sample: Sample, ax: Axes, *, color_by: str, cmap: Any = None) -> None:
        self.sample, self.ax, self.color_by = sample, ax, color_by
        self.lut, mappable, (lo, hi) = tk.colour_table(sample, color_by, cmap)
        self.redraws = 0
        self.window: tuple[float, float, float, float] | None = None
        self.pixels: tuple[int, int] | None = None
        self.values: np.ndarray | None = None
        whole = tk.window(sample)
        self.image = ax.imshow(
            np.zeros((1, 1, 4), dtype=np.uint8),
            origin="lower",
            interpolation="nearest",
            extent=whole,
            gid="explorer-image",
        )
        # (left out of the layout: between a change of view and the draw that follows it, its
        # old extent reaches far outside the axes, and the layout would shrink them to fit it)
        self.image.set_in_layout(False)
        tk.over_picture(ax, sample, whole, mappable, color_by, lo, hi)
        ax.set_autoscale_on(False)  # the image follows the view, never the other way round
        ax.set_title(
            f"{sample.n_in_sample:,} triangles: zoom or pan to look closer (each view "
            "drawn by the engine at full detail)",
            fontsize="medium",
        )
        self.refresh()
        ax.callbacks.connect("xlim_changed", lambda _ax: self.refresh())
        ax.callbacks.connect("ylim_changed", lambda _ax: self.refresh())
        ax.figure.canvas.mpl_connect("draw_event", self._drawn)

    def _drawn(self, event) -> None:  # noqa: ARG002
        # The axes' pixels are known for sure only once drawn: a layout engine may have moved
        # them since the last picture. Drawn again at the new size (once: the size then holds).
        if self.refresh():
            self.ax.figure.canvas.draw_idle()

    def refresh(self) -> bool:
        """A new picture from the engine if the view or the axes' size has changed since the
        last; whether one was drawn."""
        ax = self.ax
        (x0, x1), (y0, y1) = sorted(ax.get_xlim()), sorted(ax.get_ylim())
        window = (float(x0), float(x1), float(y0), float(y1))
        ax.apply_aspect()  # (the box the next draw gives them, at the equal aspect)
        box = ax.get_window_extent()
        size = tuple(int(min(_MAX_SIDE, max(1, round(v)))) for v in (box.width, box.height))
        if window == self.window and size == self.pixels:
            return False
        values = self.sample.raster(self.color_by, pixels=size, extent=window)
        self.image.set_data(tk.coloured(self.lut, values))
        self.image.set_extent(window)
        self.window, self.pixels, self.values = window, size, values
        self.redraws += 1
        return True
