"""The figure of a parameter study (`fractalcrush.sweep`): each quantity of the summary
(D, U_c, final σ/σ0, e) against each swept parameter, one line per combination of the others,
error bars the confidence interval of the mean across seeds."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import _toolkit as tk

if TYPE_CHECKING:
    from matplotlib.figure import Figure


#: Quantities of `figure_sweep`: (summary column prefix, axis label, log scale).
SWEEP_PANELS = (
    ("fractal_dimension", "fractal dimension D", False),
    ("uniformity_coefficient", "uniformity coefficient Uc", True),
    ("stress", "final stress σ/σ₀", True),
    ("void_ratio", "void ratio e (eq. (10))", False),
)


def _sweep_of(source: Any, parameters) -> tuple[Any, list[str]]:
    """``(summary, parameters)`` of `figure_sweep`'s argument: a summary or a table of runs
    (`sweep`, `read_sweep`: summarised by `summarize_sweep`), a sweep's store folder, or a
    file holding either table (``.csv``, ``.parquet``). Parameters not given are read from
    the store's definition, or from the table: a summary's columns before ``point``, a table
    of runs' before ``seed``."""
    import json

    import pandas as pd

    from .._files import read_text
    from ..sweep import _column, read_sweep, summarize_sweep

    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        if path.is_dir():
            definition = path / "sweep.json"
            if not definition.exists():
                raise FileNotFoundError(f"{path} holds no sweep.json: not the store of a sweep")
            # (through the guarded reader, before the store is read: a FIFO or a device in
            # its place is refused, not waited on)
            text = read_text(definition, "the sweep's definition")
            if parameters is None:
                try:
                    parameters = [_column(k) for k in json.loads(text).get("swept", [])]
                except (ValueError, AttributeError, TypeError):
                    raise ValueError(f"{definition} is not a sweep's definition") from None
            source = read_sweep(path)
        elif path.suffix == ".csv":
            source = pd.read_csv(path)
        elif path.suffix == ".parquet":
            source = pd.read_parquet(path)
        elif not path.exists():
            raise FileNotFoundError(f"{path}: no such file or folder")
        else:
            raise ValueError(
                f"{path}: expected a sweep's store folder, or a summary or runs table "
                "(.csv or .parquet)"
            )
    if not isinstance(source, pd.DataFrame):
        raise TypeError(
            "expected a summary or runs table (pandas DataFrame), a sweep's store folder or a "
            f".csv/.parquet file of one, got {type(source).__name__}"
        )
    cols = list(source.columns)
    if "n_runs" not in cols:  # a table of runs: one row per run, summarised here
        if "seed" not in cols:
            raise ValueError(
                "the table is neither a summary (summarize_sweep: n_runs, *_mean columns) nor "
                "a table of runs (sweep, read_sweep: a seed column)"
            )
        if parameters is None:
            parameters = _varied(source, [c for c in cols[: cols.index("seed")] if c != "point"])
        source = summarize_sweep(source, parameters)
        cols = list(source.columns)
    if parameters is None:
        parameters = _varied(source, cols[: cols.index("point")] if "point" in cols else [])
    return source, list(parameters)


def _varied(table, names: list[str]) -> list[str]:
    """Of a table's parameter columns, those taking more than one value (a table of runs also
    holds the fixed arguments, such as ``until_triangles``, before its seed)."""
    return [c for c in names if table[c].astype(str).nunique() > 1]


#: Line styles of `figure_sweep` beyond the colours (markers, so that lines stay apart in
#: grey print and beyond the ten colours of tab10).
_SWEEP_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "*")


def _sweep_colors(n: int) -> list:
    """`n` distinct colours: tab10 up to 10 lines, tab20 up to 20, beyond a sampled turbo (the
    markers then tell neighbours apart)."""
    import matplotlib

    if n <= 10:
        return list(matplotlib.colormaps["tab10"].colors[:n])
    if n <= 20:
        return list(matplotlib.colormaps["tab20"].colors[:n])
    return list(matplotlib.colormaps["turbo"](np.linspace(0.05, 0.95, n)))


def figure_sweep(
    summary, parameters=None, fig: Figure | None = None, *, title: str | None = None
) -> Figure:
    """Each quantity of a sweep (rows: D, U_c, final σ, e) against each swept parameter
    (columns), one line per combination of the other parameters, error bars the confidence
    interval of the mean across seeds (`fractalcrush.summarize_sweep`). D is the mean over the
    runs whose fit has a fractal range: a point with none has no D and is not drawn, one with
    a range in fewer than half its seeds is drawn hollow. Within a column every line has its
    own colour and marker; each column's legend sits below it, clear of the data.

    `summary` is a summary (`summarize_sweep`), a table of runs (`sweep`, `read_sweep`:
    summarised here), a sweep's store folder (``out=`` of `sweep`, ``--out`` of ``fractalcrush
    sweep``) or a ``.csv``/``.parquet`` file of either table; `parameters` the swept columns
    (default: from the store's definition, or the table's columns before ``point``/``seed``).
    `title` replaces the default title (what was swept, over how many points and seeds)."""
    from matplotlib.ticker import FuncFormatter

    summary, parameters = _sweep_of(summary, parameters)
    if not parameters:
        raise ValueError("figure_sweep needs at least one swept parameter (a column of summary)")
    rows = len(SWEEP_PANELS)
    cols = len(parameters)
    if fig is None:
        fig = tk.pyplot().figure(figsize=(4.6 * cols, 3.0 * rows + 1.2), layout="constrained")
    # one x axis per column: a point without D leaves the D row the same range as the rest
    axes = fig.subplots(rows, cols, squeeze=False, sharex="col")
    for j, x in enumerate(parameters):
        others = [p for p in parameters if p != x]
        groups = list(summary.groupby(others, sort=False)) if others else [((), summary)]
        colors = _sweep_colors(len(groups))
        xs = list(dict.fromkeys(summary[x]))
        numeric = all(isinstance(v, (int, float, np.integer, np.floating)) for v in xs)
        for n, (key, g) in enumerate(groups):
            key = key if isinstance(key, tuple) else (key,)
            label = ", ".join(f"{p} = {v}" for p, v in zip(others, key, strict=False)) or None
            style = {"color": colors[n], "marker": _SWEEP_MARKERS[n % len(_SWEEP_MARKERS)]}
            g = g.sort_values(x) if numeric else g
            xv = g[x].to_numpy(dtype=float) if numeric else [xs.index(v) for v in g[x]]
            for i, (q, _, _) in enumerate(SWEEP_PANELS):
                ax = axes[i, j]
                mean = g[f"{q}_mean"].to_numpy(dtype=float)
                lo, hi = g[f"{q}_lo"].to_numpy(float), g[f"{q}_hi"].to_numpy(float)
                err = np.abs(np.vstack([mean - lo, hi - mean]))
                ax.errorbar(
                    xv,
                    mean,
                    yerr=np.nan_to_num(err),
                    ms=4.5,
                    capsize=2,
                    lw=1.2,
                    label=label if i == 0 else None,
                    **style,
                )
                if q == "fractal_dimension":
                    hollow = g["is_fractal"].to_numpy(float) < 0.5
                    ax.plot(
                        np.asarray(xv, float)[hollow],
                        mean[hollow],
                        ls="none",
                        ms=8,
                        mfc="white",
                        **style,
                    )
        for i, (_, label, log) in enumerate(SWEEP_PANELS):
            ax = axes[i, j]
            if log:
                # plain numbers at the major and minor ticks (not 2×10⁰, 3×10⁰, 6×10⁰)
                ax.set_yscale("log")
                ax.yaxis.set_major_formatter(FuncFormatter(tk.plain_number))
                ax.yaxis.set_minor_formatter(FuncFormatter(tk.plain_number))
            if not numeric:
                ax.set_xticks(range(len(xs)), [str(v) for v in xs])
            if i == rows - 1:
                ax.set_xlabel(x)
            if j == 0:
                ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        axes[0, j].set_title(f"against {x}", fontsize="medium")
        if others:
            handles, labels = axes[0, j].get_legend_handles_labels()
            axes[-1, j].legend(
                handles,
                labels,
                fontsize="small",
                ncols=1 if len(labels) <= 6 else 2,
                title=f"lines: {', '.join(others)}",
                title_fontsize="small",
                loc="upper center",
                bbox_to_anchor=(0.5, -0.3),
                frameon=False,
            )
    if title is None:
        seeds = summary["n_runs"].max() if "n_runs" in summary and len(summary) else "?"
        title = (
            f"Sweep of {', '.join(parameters)}: {len(summary)} points × {seeds} seeds "
            "(mean and its confidence interval across seeds; hollow D: a fractal range in "
            "fewer than half the seeds)"
        )
    # Wrapped to the figure's width (about 11 characters an inch at this size), so that
    # neither end is cut off however few the columns.
    fig.suptitle(tk.wrap(title, max(30, int(11 * fig.get_figwidth()))), fontsize="medium")
    return fig
