"""Figure 13, "Example of output from the numerical simulation": its seven panels, each a
function drawing on a given or new axes and returning it, and `figure13`, the panels on a
4 × 2 grid with the snapshot legend and a summary of the run in the eighth cell.

Sizes are shown as ``d / d0`` (``relative=False``: in the unit of a grid of unit area), stress
as ``σ / σ0``; panels (a)-(d) draw one curve per snapshot (`History.snapshot_increments`)."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

from ..history import DEFAULT_E0, default_k
from . import _toolkit as tk

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..history import History
    from ..sample import Sample

#: Colormap of the snapshot curves, sampled from light (low stress) to dark (high stress), so
#: that the last snapshot, the one the fractal dimension is fitted to, stands out.
SNAPSHOT_CMAP = "viridis"
_SNAPSHOT_RANGE = (0.85, 0.0)

#: Size of Figure 13 (inches) and the margins of its 4 × 2 panels (fractions of the figure):
#: fixed, not a layout engine's, which measured every tick label twice over.
FIGURE13_SIZE = (11.0, 15.0)
_MARGINS = {
    "left": 0.075,
    "right": 0.985,
    "bottom": 0.035,
    "top": 0.95,
    "hspace": 0.3,
    "wspace": 0.22,
}

#: Labels in plain Unicode, not mathtext (whose parser costs a third of Figure 13's save).
_STRESS_LABEL = "macroscopic stress σ/σ₀ (log scale)"
_FIT_GID = "fractal-fit"
_VOID_END_GID = "void-ratio-end"
_TITLES = (
    "(a) percentage by number larger than d",
    "(b) log₂(percentage by number larger than d)",
    "(c) log₂(number larger than d)",
    "(d) percentage by mass smaller than d",
    "(e) void ratio",
    "(f) uniformity coefficient",
    "(g) log₂(d₁₀/d₀)",
)


def _snapshots(history: History):
    """``(increment, colour, label, populated)`` for each snapshot, ``populated`` the mask of
    the size orders holding at least one particle (the only classes drawn)."""
    import matplotlib

    tk.require_increments(history)
    incs = history.snapshot_increments
    lo, hi = _SNAPSHOT_RANGE
    colours = matplotlib.colormaps[SNAPSHOT_CMAP](
        np.linspace(lo, hi, len(incs)) if len(incs) > 1 else [hi]
    )
    s0 = tk.sigma0(history)
    for inc, colour in zip(incs, colours, strict=True):
        inc = int(inc)
        yield inc, colour, f"σ/σ₀ = {history.stress[inc] / s0:.3g}", history.counts(inc) > 0


def _size_label(history: History, relative: bool, log2: bool = False) -> str:
    if relative:
        return "log₂(d/d₀)" if log2 else "particle size d/d₀ (log scale)"
    unit = "length unit: grid of unit area" if history.dimension == 2 else "length unit: block"
    return f"log₂ d ({unit})" if log2 else f"particle size d ({unit}; log scale)"


def _sizes(history: History, d: np.ndarray, relative: bool) -> np.ndarray:
    return d / history.d0 if relative else d


def _curve(ax: Axes, x, y, colour, label) -> None:
    ax.plot(x, y, "o-", color=colour, ms=2.5, lw=1.3, label=label)


def _percentage_panel(history, ax, curve, ylabel, legend_at, relative):
    """Panels (a) and (d): a percentage against d (log scale), one curve per snapshot."""
    lo, hi = np.inf, 0.0
    for inc, colour, label, populated in _snapshots(history):
        d, p = curve(inc)
        x = _sizes(history, d, relative)[populated]
        _curve(ax, x, p[populated], colour, label)
        lo, hi = min(lo, x.min()), max(hi, x.max())
    ax.set_xscale("log")
    tk.log_axis(ax.xaxis, lo, hi)
    ax.set_xlabel(_size_label(history, relative))
    ax.set_ylabel(ylabel)
    ax.set_ylim(-3.0, 103.0)
    ax.set_yticks(np.arange(0, 101, 25))
    if legend_at is not None:
        tk.legend(ax, legend_at, title="snapshot")
    return ax


def percent_larger_by_number(
    history: History, ax: Axes | None = None, *, relative: bool = True, legend: bool = True
) -> Axes:
    """Figure 13(a): percentage by number of particles at least as large as ``d`` against
    ``d`` (log scale), one curve per snapshot, labelled with its stress."""
    return _percentage_panel(
        history,
        tk.new_axes(ax),
        history.percent_larger_by_number,
        "percentage by number larger than d (%)",
        "lower left" if legend else None,
        relative,
    )


def _log2_panel(history, ax, curve, ylabel, relative) -> int:
    """Panels (b) and (c): ``log2`` of a count against ``log2 d``, one curve per snapshot;
    returns the last snapshot's increment."""
    for inc, colour, label, populated in _snapshots(history):
        d, y = curve(inc)
        x = np.log2(_sizes(history, d, relative))
        _curve(ax, x[populated], np.log2(y[populated].astype(float)), colour, label)
    ax.set_xlabel(_size_label(history, relative, log2=True))
    ax.set_ylabel(ylabel)
    tk.few_ticks(ax.xaxis, integer=True)
    tk.few_ticks(ax.yaxis, integer=True)
    return inc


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
    no fit line). The line's slope is ``−D`` (eq. (11)); its legend entry reads
    ``D = 1.33 (orders 0..9)``."""
    ax = tk.new_axes(ax)
    last = _log2_panel(
        history,
        ax,
        history.percent_larger_by_number,
        "log₂(percentage by number larger than d)",
        relative,
    )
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
                np.log2(_sizes(history, d_fit, relative)),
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
            label = tk.wrap(f"no fractal range ({ff.reason})", 48)
            ax.plot([], [], ls="none", gid=_FIT_GID, label=label)
    if legend:
        tk.legend(ax, "lower left")
    return ax


def log_number_larger(
    history: History, ax: Axes | None = None, *, relative: bool = True, legend: bool = True
) -> Axes:
    """Figure 13(c): ``log2`` of the absolute number of particles at least as large as ``d``
    against ``log2 d``, one curve per snapshot: the large classes stop changing as only the
    small particles go on fracturing."""
    ax = tk.new_axes(ax)
    _log2_panel(history, ax, history.number_larger, "log₂(number larger than d)", relative)
    if legend:
        tk.legend(ax, "lower left")
    return ax


def percent_smaller_by_mass(
    history: History, ax: Axes | None = None, *, relative: bool = True, legend: bool = True
) -> Axes:
    """Figure 13(d): percentage by mass (area ∝ d² in the plane, volume ∝ d³ in a block) of
    particles no larger than ``d``, the grading curve of a sieve analysis, against ``d`` (log
    scale), one curve per snapshot."""
    return _percentage_panel(
        history,
        tk.new_axes(ax),
        history.percent_smaller_by_mass,
        "percentage by mass smaller than d (%)",
        "upper left" if legend else None,
        relative,
    )


def _against_stress(history, ax, y, ylabel: str, snapshots: bool, integer=True, **kw) -> Axes:
    """Panels (e)-(g): a curve against σ/σ0 (log scale), dots at the snapshots of (a)-(d)."""
    ax = tk.new_axes(ax)
    x = history.stress / tk.sigma0(history)
    ax.plot(x, y, "-", color="black", lw=1.3, **kw)
    if snapshots:
        incs = history.snapshot_increments
        colours = [c for _, c, _, _ in _snapshots(history)]
        ax.scatter(x[incs], y[incs], c=colours, s=22, zorder=3, linewidths=0)
    ax.set_xscale("log")
    tk.log_axis(ax.xaxis)
    ax.set_xlabel(_STRESS_LABEL)
    ax.set_ylabel(ylabel)
    tk.few_ticks(ax.yaxis, integer=integer)
    return ax


def void_ratio(
    history: History,
    ax: Axes | None = None,
    k: float | None = None,
    e0: float | None = None,
    *,
    snapshots: bool = True,
) -> Axes:
    """Figure 13(e): void ratio by the work equation, eq. (10) (`History.void_ratio`; ``K``
    in units of σ0 and ``e0`` default to `default_k` of its dimension and `DEFAULT_E0`, the
    paper's arbitrary e0 = 0.7), against the stress (log scale); ``snapshots`` marks the
    states of panels (a)-(d). Where e falls below 0, the panel marks it."""
    tk.require_increments(history)
    k = default_k(history.dimension) if k is None else k
    e0 = DEFAULT_E0 if e0 is None else e0
    label = f"eq. (10): e₀ = {e0:g}, K = {k:g} σ₀"
    e = history._void_ratio(k, e0)
    ax = _against_stress(history, ax, e, "void ratio e", snapshots, integer=False, label=label)
    end = history.void_ratio_exhausted(k=k, e0=e0)
    if end is not None:
        x = history.stress / tk.sigma0(history)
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
    tk.legend(ax, "lower left")
    return ax


def uniformity_coefficient(
    history: History, ax: Axes | None = None, *, snapshots: bool = True
) -> Axes:
    """Figure 13(f): uniformity coefficient ``Uc = d60 / d10`` (by mass) against the stress
    (log scale); it rises to a roughly constant value as the distribution turns fractal."""
    tk.require_increments(history)
    uc = history.uniformity_coefficient()
    ax = _against_stress(history, ax, uc, "uniformity coefficient Uc = d₆₀/d₁₀", snapshots)
    ax.set_ylim(bottom=0.0)
    return ax


def d10(history: History, ax: Axes | None = None, *, snapshots: bool = True) -> Axes:
    """Figure 13(g): ``log2(d10 / d0)`` against the stress (log scale); d10, the size than which
    10 % by mass is finer, tends to a constant at high stress."""
    tk.require_increments(history)
    return _against_stress(history, ax, np.log2(history.d10_ratio()), "log₂(d₁₀/d₀)", snapshots)


def _summary(history: History, k: float, e0: float) -> str:
    p = history.parameters
    lines = []
    if p:
        sides = " × ".join(str(n) for n in p.get("grid", ("?", "?")))
        lines.append(f"{sides} grid, {tk.model_text(p)}, seed {p.get('seed', '?')}")
    s0 = tk.sigma0(history)
    grains = "triangles" if history.dimension == 2 else "tetrahedra"
    lines += [
        f"{len(history)} increments, σ/σ0 = {history.stress[0] / s0:.3g} to "
        f"{history.stress[-1] / s0:.3g}",
        f"{int(history.n_triangles[-1]):,} {grains} at the end",
    ]
    ff = history.fractal_dimension()
    if ff.is_fractal:
        lines.append(f"D = {ff.dimension:.3f} (orders {ff.r_min}..{ff.r_max}, R² = {ff.r2:.4f})")
    else:
        lines.append(tk.wrap(f"no fractal range ({ff.reason})", 60))
    e = history._void_ratio(k, e0)
    end = history.void_ratio_exhausted(k=k, e0=e0)
    past = "" if end is None else f", below 0 from σ/σ0 = {history.stress[end] / s0:.3g}"
    lines += [
        f"e = {e[-1]:.3f}  (e0 = {e0:g}, K = {k:g} σ0{past})",
        f"Uc = {history.uniformity_coefficient()[-1]:.3g},  d10/d0 = {history.d10_ratio()[-1]:.3g}",
    ]
    return "\n".join(lines)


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
    (`History.load`) or the folder of a run (its ``history.npz``). ``k`` and ``e0`` are
    eq. (10)'s, for panel (e) (defaults: those saved in the ``history.npz`` read, else
    `default_k` of its dimension and `DEFAULT_E0`)."""
    history, saved = tk.history_of(history)
    tk.require_increments(history)
    k = saved.get("k", default_k(history.dimension)) if k is None else k
    e0 = saved.get("e0", DEFAULT_E0) if e0 is None else e0
    if fig is None:
        fig = tk.pyplot().figure(figsize=FIGURE13_SIZE)
    grid = fig.add_gridspec(4, 2, **_MARGINS)
    axes = [fig.add_subplot(grid[i // 2, i % 2]) for i in range(8)]
    percent_larger_by_number(history, axes[0], legend=False)
    log_percent_larger(history, axes[1], legend=False)
    log_number_larger(history, axes[2], legend=False)
    percent_smaller_by_mass(history, axes[3], legend=False)
    void_ratio(history, axes[4], k=k, e0=e0)
    uniformity_coefficient(history, axes[5])
    d10(history, axes[6])
    for ax, title in zip(axes, _TITLES, strict=False):
        # y given: the title stays put, rather than every artist above the axes measured
        ax.set_title(title, loc="left", fontsize="medium", y=1.0)
    fit_lines = [ln for ln in axes[1].get_lines() if ln.get_gid() == _FIT_GID]
    if fit_lines:
        tk.legend(axes[1], "lower left", handles=fit_lines)
    from matplotlib.lines import Line2D

    info = axes[7]
    info.axis("off")
    info.legend(
        handles=[
            Line2D([], [], marker="o", ls="-", color=c, ms=2.5, lw=1.3, label=label)
            for _, c, label, _ in _snapshots(history)
        ],
        loc="upper left",
        title=f"snapshots (every {history.snapshot_every} increments, and the last)",
        frameon=False,
        ncols=2,
        fontsize="small",
    )
    info.text(0.0, 0.0, _summary(history, k, e0), transform=info.transAxes, va="bottom")
    fig.suptitle("Example of output from the numerical simulation (after Figure 13)", y=0.985)
    return fig
