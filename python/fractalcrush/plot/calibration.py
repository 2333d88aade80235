"""The figure of a calibration (`Calibration.plot`): the data beside the model's band over
seeds, on the e–log σ plane and on the grading, and the misfit map over (m, a).

It sits in the plot layer, above `fractalcrush.calibrate`, whose `Calibration.plot` imports it
when called (as pandas' ``DataFrame.plot`` imports its plotting module): the library below
imports no matplotlib until a figure is asked for.
"""

from __future__ import annotations

import numpy as np

__all__ = ["figure_calibration"]


def figure_calibration(cal, *, figsize: tuple[float, float] = (13.0, 4.2), stress_unit: str = ""):
    """A `matplotlib.figure.Figure` of three panels for the `Calibration` `cal`:

    (a) void ratio against log stress: the measured points, and the best fit's eq. (10) per
        seed (the band from the lowest to the highest seed, the seed mean as a line);
    (b) the grading at the last measured stress (percent finer by mass against log size, in
        the unit of ``cal.d0``), measured and the model's band over seeds (drawn only when the
        calibration had a grading);
    (c) the misfit map, ``Δχ²`` above the best over the grid of (m, a) (log colour scale), the
        cells within the noise ringed and the best starred.

    `stress_unit` labels the stress axis (e.g. ``"kPa"``)."""
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullFormatter

    from ..calibrate import _delta_chi2

    fig = Figure(figsize=figsize, layout="constrained")
    ax_e, ax_g, ax_m = fig.subplots(1, 3)
    unit = f" ({stress_unit})" if stress_unit else ""

    # (a) the compression curve
    reach = min(float(np.asarray(c["x"])[-1]) for c in cal.curves) * cal.sigma0
    lo = min(float(cal.stress[0]), float(np.asarray(cal.curves[0]["x"])[0]) * cal.sigma0)
    stress = np.geomspace(lo / 1.2, reach, 400)
    each = cal.predict(stress, seeds=True)
    _band(ax_e, stress, each, "C0", f"model, {len(each)} seeds", np.nanmin, np.nanmax, np.nanmean)
    ax_e.plot(cal.stress, cal.void_ratio, "o", color="k", ms=4, label="data")
    ax_e.set_xscale("log")
    ax_e.xaxis.set_minor_formatter(NullFormatter())
    ax_e.set_xlabel(f"stress σ{unit}")
    ax_e.set_ylabel("void ratio e")
    ax_e.set_title(
        f"(a) m = {cal.m:g}, a = {cal.a:g}, σ0 = {cal.sigma0:.3g}, K = {cal.k:.3g}, "
        f"e0 = {cal.e0:.3f}",
        fontsize=9,
    )
    ax_e.legend(fontsize=8)

    # (b) the grading
    if cal.grading is not None:
        sizes, finer = cal.grading
        d0 = cal.d0 or 1.0
        grid = np.geomspace(min(sizes.min(), d0 / 64) / 1.5, d0 * 1.2, 300)
        model = cal.predict_grading(grid)
        _band(ax_g, grid, model, "C1", "model, seeds", np.min, np.max, np.mean)
        ax_g.plot(sizes, finer, "s", color="k", ms=4, label="data")
        ax_g.set_xscale("log")
        ax_g.set_ylim(0, 100)
        ax_g.legend(fontsize=8)
        ax_g.set_title(f"(b) grading at σ = {cal.stress[-1]:.4g}{unit}", fontsize=9)
    else:
        ax_g.text(0.5, 0.5, "no grading given", ha="center", va="center", transform=ax_g.transAxes)
        ax_g.set_title("(b) grading", fontsize=9)
    ax_g.set_xlabel(f"size d (d0 = {cal.d0:g})" if cal.d0 else "size d / d0")
    ax_g.set_ylabel("percent finer by mass")

    # (c) the misfit map
    t = cal.table
    ms, as_ = np.sort(t["m"].unique()), np.sort(t["a"].unique())
    delta = np.full((len(as_), len(ms)), np.nan)
    for row in t.itertuples():
        delta[np.searchsorted(as_, row.a), np.searchsorted(ms, row.m)] = row.delta_chi2
    # 1 + Δχ² on a log scale: the best is 1, the cells within the noise below 1 + threshold
    image = ax_m.imshow(
        1.0 + np.maximum(delta, 0.0),
        origin="lower",
        aspect="auto",
        norm=LogNorm(vmin=1.0, vmax=max(1.0 + float(np.nanmax(delta)), 10.0)),
        cmap="viridis_r",
    )
    ax_m.set_xticks(range(len(ms)), [f"{v:g}" for v in ms])
    ax_m.set_yticks(range(len(as_)), [f"{v:g}" for v in as_])
    ok = t[t["consistent"]]
    ax_m.plot(
        [np.searchsorted(ms, v) for v in ok["m"]],
        [np.searchsorted(as_, v) for v in ok["a"]],
        "o",
        mfc="none",
        mec="w",
        ms=14,
        mew=1.5,
        label="within the noise",
    )
    ax_m.plot(
        [np.searchsorted(ms, cal.m)],
        [np.searchsorted(as_, cal.a)],
        "*",
        color="r",
        ms=12,
        label="best",
    )
    ax_m.set_xlabel("m")
    ax_m.set_ylabel("a")
    threshold = _delta_chi2(cal.level)
    ax_m.set_title(f"(c) Δχ² above the best ({100 * cal.level:g} %: ≤ {threshold:.2f})", fontsize=9)
    ax_m.legend(fontsize=7, loc="upper right")
    fig.colorbar(image, ax=ax_m, label="1 + Δχ²")
    return fig


def _band(ax, x, each, color, label, lowest, highest, mean) -> None:
    """The model's band over seeds (rows of `each`) from the lowest to the highest, and the
    seed mean as a line."""
    ax.fill_between(
        x, lowest(each, axis=0), highest(each, axis=0), alpha=0.3, color=color, lw=0, label=label
    )
    ax.plot(x, mean(each, axis=0), color=color, lw=1.2, label="model, seed mean")
