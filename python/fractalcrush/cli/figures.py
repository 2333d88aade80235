"""Figures 12 and 13 of a run written out by the command line: matplotlib imported only when
a figure is drawn, each figure a `matplotlib.figure.Figure` saved in turn, in this process."""

from __future__ import annotations

import sys
from pathlib import Path

from ._common import DEFAULT_DPI, CliError, _atomic

#: Size of Figure 12 as the command line draws it (inches): one axes, or with a colour bar.
_FIGURE12_SIZE = {False: (7.0, 7.0), True: (7.5, 7.0)}

#: PIL's options for the command line's PNG files: deflate level 1 (level 6, PIL's default, took
#: a fifth of Figure 13's save for files 5 % smaller).
_PNG = {"compress_level": 1}


def _check_figures(figures: dict, dimension: int = 2) -> None:
    """Refuse a --dpi at which a figure asked for would pass the pixel budget
    (`plot.PIXEL_BUDGET`), before anything is compressed or drawn."""
    from ..plot import _toolkit, panels, sections

    sizes = {
        "12": sections.SECTIONS_SIZE if dimension == 3 else _FIGURE12_SIZE[True],
        "13": panels.FIGURE13_SIZE,
    }
    for name in figures["names"]:
        dpi = figures["dpi"] or DEFAULT_DPI[name]
        try:
            _toolkit.check_pixels(sizes[name], dpi, f"Figure {name}", name="--dpi")
        except ValueError as e:
            raise CliError(str(e)) from None


def _material_names(sample, run: dict | None) -> dict | None:
    """Name → (m, a, sigma0) of each material of a scene's ``[materials]`` (run.json's
    ``scene.table``), in the scene's order, each matched to the one material of the sample
    that agrees with what the scene gives; None without a scene of materials, or where a
    name matches none or several."""
    table = ((run or {}).get("scene") or {}).get("table") or {}
    materials = table.get("materials") if isinstance(table, dict) else None
    if not isinstance(materials, dict) or len(sample.materials) < 2:
        return None
    names = {}
    for name, spec in materials.items():
        if not isinstance(spec, dict):
            return None
        fits = [m for m in sample.materials if all(getattr(m, k) == v for k, v in spec.items())]
        if len(fits) != 1:
            return None
        names[name] = tuple(fits[0])
    return names


def _figure12_source(sample, figures: dict, run: dict | None = None):
    """What Figure 12 is drawn from: the sample itself up to `plot.VECTOR_LIMIT` triangles (a
    drawing of every triangle) or in 3-D (its sections), above it a `plot.Picture` of it (no
    arrays kept), or None when Figure 12 is not asked for. A scene's material names (from
    `run`) go into ``figures["material_names"]``."""
    from ..plot import pattern

    if "12" not in figures["names"] or not sample.n_increments:
        return None
    figures["material_names"] = names = _material_names(sample, run)
    if sample.dimension == 3 or sample.n_in_sample <= pattern.VECTOR_LIMIT:
        return sample
    ext = figures["format"]
    dpi = figures["dpi"] or DEFAULT_DPI["12"]
    if ext != "png":
        print(
            f"fractalcrush: note: figure12.{ext} shows {sample.n_in_sample:,} "
            f"triangles as an embedded picture ({dpi} dpi); it is drawn as vectors "
            f"up to {pattern.VECTOR_LIMIT:,} triangles",
            file=sys.stderr,
        )
    # One picture pixel per printed pixel of the axes (about 5.6 inches wide).
    return pattern.Picture.of(sample, pixels=max(200, round(5.6 * dpi)), material_names=names)


def _write_figures(drawn, history, out: Path, figures: dict, k: float, e0: float) -> None:
    """Figures 12 (of `drawn`: a sample or a `plot.Picture`) and 13 (of the history) into
    `out`, in the format and dpi asked for. Figure 12 of a plane sample is drawn with its
    edges as one path: vectors in PDF and SVG, in PNG the engine's picture of those strokes
    at the axes' pixels (`plot.fracture_pattern`'s ``engine_picture``)."""
    if not len(history):
        return
    _check_figures(figures, getattr(drawn, "dimension", 2))
    from matplotlib.figure import Figure

    from .. import plot

    ext = figures["format"]
    for name in figures["names"]:
        dpi = figures["dpi"] or DEFAULT_DPI[name]
        if name == "12" and drawn is None:
            continue
        if name == "12" and getattr(drawn, "dimension", 2) == 3:
            fig = Figure(figsize=plot.sections.SECTIONS_SIZE, layout="constrained")
            plot.figure12_sections(drawn, fig=fig)
        elif name == "12":
            picture = isinstance(drawn, plot.Picture)
            fig = Figure(figsize=_FIGURE12_SIZE[picture], dpi=dpi, layout="constrained")
            kw = {} if picture else {"one_path": True, "engine_picture": ext == "png"}
            if not picture and figures.get("material_names"):
                kw["material_names"] = figures["material_names"]
            plot.figure12(drawn, fig=fig, **kw)
        else:
            fig = Figure(figsize=plot.FIGURE13_SIZE)
            plot.figure13(history, fig=fig, k=k, e0=e0)
        with _atomic(out / f"figure{name}.{ext}") as fh:
            fig.savefig(fh, format=ext, dpi=dpi, **({"pil_kwargs": _PNG} if ext == "png" else {}))
