"""The figures: Figure 12 (one PolyCollection of the in-sample triangles) and the seven panels
of Figure 13, checked against the History they draw (Agg backend, set by conftest)."""

import subprocess
import sys

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from fractalcrush import Sample, plot
from fractalcrush.plot import _toolkit as tk
from fractalcrush.plot import sweep_figure


@pytest.fixture(scope="module")
def scene():
    s = Sample(seed=0)
    h = s.compress(until_triangles=5000)
    assert len(h.snapshot_increments) >= 3  # several curves per panel
    return s, h


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


def rendered(fig):
    """Draw with Agg and return the pixels (H, W, 4)."""
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())


def data_lines(ax):
    return [ln for ln in ax.get_lines() if isinstance(ln, Line2D)]


def legend_texts(ax):
    leg = ax.get_legend()
    assert leg is not None
    return [t.get_text() for t in leg.get_texts()]


# -- Figure 12 ------------------------------------------------------------------------------
def test_fracture_pattern_is_one_polycollection_of_the_leaves(scene):
    s, _ = scene
    ax = plot.fracture_pattern(s)
    assert len(ax.collections) == 1
    (coll,) = ax.collections
    assert isinstance(coll, PolyCollection)
    paths = coll.get_paths()
    assert len(paths) == len(s.leaves()) == s.n_in_sample
    # each path is its triangle, closed, in the order of leaves()
    verts = np.stack([p.vertices[:3] for p in paths])
    np.testing.assert_array_equal(verts, s.vertices())
    np.testing.assert_array_equal(np.stack([p.vertices[3] for p in paths]), verts[:, 0])
    np.testing.assert_array_equal(coll.get_facecolor(), [[1.0, 1.0, 1.0, 1.0]])
    np.testing.assert_array_equal(coll.get_edgecolor(), [[0.0, 0.0, 0.0, 1.0]])
    assert coll.get_array() is None
    assert ax.get_xlim() == (0.0, 1.0) and ax.get_ylim() == (0.0, 1.0)
    assert ax.get_aspect() == 1.0
    assert len(ax.figure.axes) == 1  # no colour bar
    px = rendered(ax.figure)[..., :3].reshape(-1, 3)
    assert (px == 255).all(axis=1).any() and (px < 64).all(axis=1).any()


def test_fracture_pattern_limits_follow_a_rectangular_grid():
    s = Sample(grid=(3, 7), seed=1)
    s.compress(increments=40)
    ax = plot.fracture_pattern(s)
    np.testing.assert_allclose(ax.get_xlim(), (0.0, 3 * s.d0))
    np.testing.assert_allclose(ax.get_ylim(), (0.0, 7 * s.d0))
    verts = s.vertices()
    assert verts[..., 0].max() == pytest.approx(3 * s.d0)
    assert verts[..., 1].max() == pytest.approx(7 * s.d0)


@pytest.mark.parametrize("color_by", ["size", "coordination"])
def test_fracture_pattern_coloured(scene, color_by):
    s, _ = scene
    ax = plot.fracture_pattern(s, color_by=color_by)
    (coll,) = ax.collections
    values = coll.get_array()
    leaves = s.leaves()
    assert len(values) == len(leaves) == len(coll.get_paths())
    expected = s.size_orders[leaves] if color_by == "size" else s.coordination[leaves]
    np.testing.assert_array_equal(values, expected)
    assert coll.colorbar is not None
    assert len(ax.figure.axes) == 2
    # every triangle gets its own face colour, from the mapped values
    faces = coll.to_rgba(values)
    assert faces.shape == (len(leaves), 4)
    assert len(np.unique(faces, axis=0)) == len(np.unique(values))
    rendered(ax.figure)


def test_fracture_pattern_colourless_colour_bar_and_options(scene):
    s, _ = scene
    ax = plot.fracture_pattern(s, color_by="size", colorbar=False, cmap="magma", linewidth=0)
    (coll,) = ax.collections
    assert coll.colorbar is None and len(ax.figure.axes) == 1
    assert coll.get_cmap().name.startswith("magma")
    np.testing.assert_array_equal(coll.get_linewidth(), [0.0])
    with pytest.raises(ValueError, match="color_by"):
        plot.fracture_pattern(s, color_by="stress")


def test_fracture_pattern_draws_on_a_given_axes(scene):
    s, _ = scene
    fig, ax = plt.subplots()
    assert plot.fracture_pattern(s, ax=ax) is ax
    assert len(ax.collections) == 1


def test_figure12(scene, tmp_path):
    s, _ = scene
    fig = plot.figure12(s)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 1
    assert f"{s.n_in_sample:,} triangles" in fig.axes[0].get_title()
    fig.savefig(tmp_path / "fig12.png", dpi=60)
    assert (tmp_path / "fig12.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    fig = plot.figure12(s, color_by="coordination")
    assert len(fig.axes) == 2
    rendered(fig)


# -- Figure 12's edges drawn by the engine into a PNG -----------------------------------------
def _figure12_png(s, dpi, **kw):
    """Figure 12 as the command line draws it (one path), a PNG at `dpi`, as RGB levels, and
    the artist that drew the edges."""
    import io

    from PIL import Image

    fig = Figure(figsize=(7.0, 7.0), dpi=dpi, layout="constrained")
    plot.figure12(s, fig=fig, one_path=True, **kw)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    ax = fig.axes[0]
    (edges,) = (a for a in ax.collections + ax.get_images() if a.get_gid() == "triangle-edges")
    with Image.open(buf) as im:
        return np.asarray(im.convert("RGB")).astype(np.int16), edges


@pytest.mark.parametrize("dpi", [60, 150])
def test_figure12_png_of_the_engine_matches_the_strokes(scene, dpi):
    """The PNG drawn from the engine's ink of the edges (an image on the fixed axes) against
    Agg's stroking of the same path, per channel over the whole figure: mean within 1 level,
    99 % of the pixels within 16, under 1 % off by more (measured 0.06-0.7 mean on
    2·10^3-1.3·10^5 triangles at 72-600 dpi)."""
    from matplotlib.collections import PathCollection
    from matplotlib.image import AxesImage

    s, _ = scene
    picture, edges = _figure12_png(s, dpi, engine_picture=True)
    assert isinstance(edges, AxesImage)
    vectors, edges = _figure12_png(s, dpi)
    assert isinstance(edges, PathCollection)
    d = np.abs(picture - vectors)
    assert d.mean() < 1.0, d.mean()
    assert np.percentile(d, 99) <= 16
    assert (d > 16).mean() < 0.01
    assert (255 - vectors).sum() > 0.02 * 255 * vectors.size  # (there are edges to compare)


def test_figure12_keeps_its_vectors_in_pdf_svg_and_wide_lines(scene, monkeypatch, tmp_path):
    from matplotlib.collections import PathCollection

    s, _ = scene
    calls = []
    real = Sample.edge_coverage
    monkeypatch.setattr(Sample, "edge_coverage", lambda *a, **k: calls.append(1) or real(*a, **k))
    for fmt in ("pdf", "svg"):
        fig = Figure(figsize=(7.0, 7.0), layout="constrained")
        plot.figure12(s, fig=fig, one_path=True)
        fig.savefig(tmp_path / f"f.{fmt}")
        data = (tmp_path / f"f.{fmt}").read_bytes()
        assert b"/Subtype /Image" not in data and b"<image" not in data
    # 1.2 pt at 72 dpi: 1.2 pixels, wider than the picture draws
    assert 1.2 > plot.PICTURE_LINE_LIMIT
    _, edges = _figure12_png(s, 72, linewidth=1.2, engine_picture=True)
    assert calls == [] and isinstance(edges, PathCollection)
    _figure12_png(s, 72, linewidth=1.0, engine_picture=True)
    assert calls == [1]


def test_edge_coverage_refuses_bad_arguments(scene):
    s, _ = scene
    for bad in (0.0, -0.1, 4.5, float("nan")):
        with pytest.raises(ValueError, match="line_width"):
            s.edge_coverage(bad, pixels=(10, 10))
    with pytest.raises(ValueError, match="pixels"):
        s.edge_coverage(0.5, pixels=(0, 10))
    c = s.edge_coverage(0.5, pixels=(40, 30))
    assert c.shape == (30, 40) and c.dtype == np.float32 and not c.flags.writeable


# -- Figure 12 as a picture -----------------------------------------------------------------
def _centre_claims(s, width, height, extent, quantity):
    """The raster's rule recomputed in numpy from the exact vertices: for each pixel, the
    largest (order, C) key among the triangles whose closed triangle holds its centre, and
    among those holding no centre, the pixel of their centroid. Returns the keys with the
    centre test loosened and tightened by 1e-9 of a pixel (a centre on an edge is either)."""
    x0, x1, y0, y1 = extent
    leaves = s.leaves()
    v = s.vertices()
    px = np.empty_like(v)
    px[..., 0] = (v[..., 0] - x0) / (x1 - x0) * width
    px[..., 1] = (v[..., 1] - y0) / (y1 - y0) * height
    key = (s.size_orders[leaves].astype(np.int64) + 1) << 32 | s.coordination[leaves]
    cx, cy = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    cx, cy = cx.ravel(), cy.ravel()
    u, w = px[:, 1] - px[:, 0], px[:, 2] - px[:, 0]
    area = u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]
    out = []
    for tol in (1e-9, -1e-9):
        best = np.zeros(width * height, np.int64)
        holds_any = np.zeros(len(leaves), bool)
        for k in range(len(leaves)):
            p = px[k]
            e = [
                np.sign(area[k])
                * ((p[b, 0] - p[a, 0]) * (cy - p[a, 1]) - (p[b, 1] - p[a, 1]) * (cx - p[a, 0]))
                for a, b in ((0, 1), (1, 2), (2, 0))
            ]
            scale = np.hypot(*(p[1] - p[0]))
            inside = np.all(np.array(e) >= -tol * scale, axis=0)
            holds_any[k] = inside.any()
            best[inside] = np.maximum(best[inside], key[k])
        for k in np.flatnonzero(~holds_any):
            c = px[k].mean(axis=0)
            if 0 <= c[0] < width and 0 <= c[1] < height:
                slot = int(c[1]) * width + int(c[0])
                best[slot] = max(best[slot], key[k])
        value = np.where(
            best == 0, -1, (best >> 32) - 1 if quantity == "size" else best & 0xFFFFFFFF
        )
        out.append(value.reshape(height, width))
    return out


@pytest.mark.parametrize("quantity", ["size", "coordination"])
@pytest.mark.parametrize(
    "extent", [None, (0.1, 0.55, 0.3, 0.6), (-0.2, 0.5, 0.5, 1.3)], ids=["all", "zoom", "edge"]
)
def test_raster_agrees_with_the_exact_vertices(quantity, extent):
    s = Sample(grid=(3, 2), seed=4)
    s.compress(until_triangles=600)
    width, height = 90, 70
    window = extent or (0.0, 3 * s.d0, 0.0, 2 * s.d0)
    got = s.raster(quantity, pixels=(width, height), extent=extent)
    assert got.shape == (height, width) and got.dtype == np.int32
    assert not got.flags.writeable
    loose, tight = _centre_claims(s, width, height, window, quantity)
    # The tightened and loosened tests differ only where a centre lies on an edge: there the
    # raster may take either side, anywhere else it must be exact.
    exact = loose == tight
    assert exact.mean() > 0.9
    np.testing.assert_array_equal(got[exact], loose[exact])
    assert np.all((got == loose) | (got == tight))
    if extent is not None and extent[0] < 0:
        assert (got == -1).any() and (got >= 0).any()  # outside the sample, and inside
    else:
        assert (got >= 0).all()
    if quantity == "size":
        assert got.max() == s.size_orders[s.leaves()].max() or extent is not None


def test_raster_gives_a_pixel_the_finest_order_met():
    # Pixels far larger than most triangles: each takes the finest order among the triangles
    # it holds (their centroids), or of the one over its centre, by the same rule as above.
    s = Sample(grid=(2, 2), seed=0)
    s.compress(until_triangles=3000)
    coarse = s.raster("size", pixels=(8, 8))
    loose, tight = _centre_claims(s, 8, 8, (0.0, 1.0, 0.0, 1.0), "size")
    exact = loose == tight  # (elsewhere a centre on an edge: either side)
    assert exact.mean() > 0.8
    np.testing.assert_array_equal(coarse[exact], loose[exact])
    assert np.all((coarse == loose) | (coarse == tight))
    assert coarse.max() == s.size_orders[s.leaves()].max()
    # the finest order shows though the pixel centres lie in coarser triangles
    centres = s.raster("size", pixels=(8, 8), extent=(0.0, 1.0, 0.0, 1.0))
    fine = s.raster("size", pixels=(512, 512))
    assert (coarse == centres).all() and (coarse > fine[32::64, 32::64]).any()


def test_raster_refuses_bad_arguments(scene):
    s, _ = scene
    with pytest.raises(ValueError, match="color_by"):
        s.raster("stress")
    with pytest.raises(ValueError, match="pixels"):
        s.raster(pixels=(0, 10))
    with pytest.raises(ValueError, match="extent"):
        s.raster(extent=(0.5, 0.5, 0.0, 1.0))
    with pytest.raises(ValueError, match="extent"):
        s.raster(extent=(0.0, 1.0))


@pytest.mark.parametrize("color_by", [None, "size", "coordination"])
def test_figure12_raster_has_its_colour_bar_labels_and_grid(scene, color_by):
    s, _ = scene
    fig = plot.figure12(s, raster=True, color_by=color_by, pixels=300)
    ax = fig.axes[0]
    (image,) = ax.get_images()
    assert image.get_array().shape == (300, 300, 4)  # coloured in bytes
    assert not ax.collections[0].get_facecolor().any()  # the grid's outline, no faces
    assert ax.collections[0].get_gid() == "initial-grid"
    assert len(ax.collections[0].get_paths()) == 50
    assert len(fig.axes) == 2  # the colour bar
    label = fig.axes[1].get_ylabel()
    assert ("size order" in label) if color_by != "coordination" else ("co-ordination" in label)
    assert ax.get_xlabel() and ax.get_ylabel()
    assert "finest size order" in ax.get_title() and f"{s.n_in_sample:,}" in ax.get_title()
    px = rendered(fig)[..., :3].reshape(-1, 3)
    assert len(np.unique(px, axis=0)) > 10  # coloured, not one block


def test_fracture_pattern_extent_zooms(scene):
    s, _ = scene
    ax = plot.fracture_pattern(s, raster=True, extent=(0.2, 0.4, 0.1, 0.2), pixels=200)
    assert ax.get_xlim() == (0.2, 0.4) and ax.get_ylim() == (0.1, 0.2)
    (image,) = ax.get_images()
    assert image.get_array().shape == (100, 200, 4)  # the region's aspect
    # each pixel has the colour of the raster's order on the colour bar's scale, none clear
    values = s.raster(pixels=(200, 100), extent=(0.2, 0.4, 0.1, 0.2))
    bar = ax.figure.axes[1]._colorbar.mappable
    expected = bar.cmap(bar.norm(values), bytes=True)
    expected[values < 0] = 0
    np.testing.assert_array_equal(image.get_array(), expected)
    assert np.all(values >= 0) and np.all(expected[..., 3] == 255)
    ax = plot.fracture_pattern(s, extent=(0.2, 0.4, 0.1, 0.2))  # vector: the same window
    assert ax.get_xlim() == (0.2, 0.4) and not ax.get_images()
    with pytest.raises(ValueError, match="extent"):
        plot.fracture_pattern(s, extent=(0.4, 0.2, 0.0, 1.0))


def test_a_picture_draws_as_its_sample(scene):
    """`Picture.of` takes all Figure 12 needs from the sample: drawn, it is the same figure."""
    s, _ = scene
    picture = plot.Picture.of(s, pixels=300)
    a, b = plot.figure12(s, raster=True, pixels=300), plot.figure12(picture)
    assert a.axes[0].get_title() == b.axes[0].get_title()
    np.testing.assert_array_equal(rendered(a), rendered(b))
    holes = Sample(voids=[3, 9])
    expected = holes.vertices(holes.void_elements())
    np.testing.assert_array_equal(plot.Picture.of(holes).voids, expected)
    assert len(expected) == 2


def test_figure12_chooses_the_raster_above_the_vector_limit(scene, monkeypatch):
    s, _ = scene
    from fractalcrush.plot import pattern

    monkeypatch.setattr(pattern, "VECTOR_LIMIT", s.n_in_sample - 1)
    fig = plot.figure12(s)
    assert fig.axes[0].get_images() and len(fig.axes) == 2
    monkeypatch.setattr(pattern, "VECTOR_LIMIT", s.n_in_sample)
    fig = plot.figure12(s)
    assert not fig.axes[0].get_images() and len(fig.axes) == 1


# -- Figure 13 panels -----------------------------------------------------------------------
def test_percent_larger_by_number_one_curve_per_snapshot(scene):
    _, h = scene
    ax = plot.percent_larger_by_number(h)
    lines = data_lines(ax)
    snaps = h.snapshot_increments
    assert len(lines) == len(snaps)
    for ln, inc in zip(lines, snaps, strict=False):
        populated = h.counts(inc) > 0
        d, p = h.percent_larger_by_number(inc)
        np.testing.assert_allclose(ln.get_xdata(), d[populated] / h.d0)
        np.testing.assert_allclose(ln.get_ydata(), p[populated])
        assert ln.get_ydata()[-1] == pytest.approx(100.0)
    assert ax.get_xscale() == "log"
    texts = legend_texts(ax)
    assert texts == [f"σ/σ₀ = {h.stress[i]:.3g}" for i in snaps]
    # later snapshots reach smaller sizes
    assert [len(ln.get_xdata()) for ln in lines] == sorted(len(ln.get_xdata()) for ln in lines)
    rendered(ax.figure)


def test_log_percent_larger_has_the_fit_of_the_last_snapshot(scene):
    _, h = scene
    ax = plot.log_percent_larger(h)
    lines = data_lines(ax)
    snaps = h.snapshot_increments
    assert len(lines) == len(snaps) + 1
    for ln, inc in zip(lines, snaps, strict=False):
        populated = h.counts(inc) > 0
        d, p = h.percent_larger_by_number(inc)
        np.testing.assert_allclose(ln.get_xdata(), np.log2(d[populated] / h.d0))
        np.testing.assert_allclose(ln.get_ydata(), np.log2(p[populated]))
    fit_line = lines[-1]
    ff = h.fractal_dimension()
    label = fit_line.get_label()
    assert f"D = {ff.dimension:.2f}" in label
    assert f"orders {ff.r_min}..{ff.r_max}" in label
    assert label in legend_texts(ax)
    # the line is the fit: slope −D, through the fitted values at both ends of the range
    x, y = fit_line.get_xdata(), fit_line.get_ydata()
    assert (y[1] - y[0]) / (x[1] - x[0]) == pytest.approx(-ff.dimension)
    np.testing.assert_allclose(x, np.log2(np.array([ff.d_max, ff.d_min]) / h.d0))
    n_total = h.counts(-1).sum()
    log2_n = (ff.intercept - ff.dimension * np.log([ff.d_max, ff.d_min])) / np.log(2)
    np.testing.assert_allclose(y, log2_n + np.log2(100.0 / n_total))
    rendered(ax.figure)


def test_log_percent_larger_fit_options(scene):
    _, h = scene
    ax = plot.log_percent_larger(h, fit=(0, 5))
    ff = h.fractal_dimension(fit=(0, 5))
    assert ff.dimension != pytest.approx(h.fractal_dimension().dimension, abs=5e-3)
    assert data_lines(ax)[-1].get_label() == f"D = {ff.dimension:.2f} (orders 0..5)"
    ax = plot.log_percent_larger(h, fit=False)
    assert len(data_lines(ax)) == len(h.snapshot_increments)
    assert not any(t.startswith("D =") for t in legend_texts(ax))


def test_log_number_larger(scene):
    _, h = scene
    ax = plot.log_number_larger(h)
    lines = data_lines(ax)
    assert len(lines) == len(h.snapshot_increments)
    for ln, inc in zip(lines, h.snapshot_increments, strict=False):
        populated = h.counts(inc) > 0
        d, n = h.number_larger(inc)
        np.testing.assert_allclose(ln.get_xdata(), np.log2(d[populated] / h.d0))
        np.testing.assert_allclose(ln.get_ydata(), np.log2(n[populated]))
    assert lines[-1].get_ydata()[-1] == pytest.approx(np.log2(h.n_triangles[-1]))


def test_percent_smaller_by_mass_in_grid_units(scene):
    _, h = scene
    ax = plot.percent_smaller_by_mass(h, relative=False)
    lines = data_lines(ax)
    assert len(lines) == len(h.snapshot_increments)
    for ln, inc in zip(lines, h.snapshot_increments, strict=False):
        populated = h.counts(inc) > 0
        d, p = h.percent_smaller_by_mass(inc)
        np.testing.assert_allclose(ln.get_xdata(), d[populated])
        np.testing.assert_allclose(ln.get_ydata(), p[populated])
        assert ln.get_ydata()[0] == pytest.approx(100.0)  # everything is no larger than d0
    assert "unit area" in ax.get_xlabel()
    assert ax.get_xscale() == "log"


def test_void_ratio_panel(scene):
    _, h = scene
    ax = plot.void_ratio(h)
    (ln,) = data_lines(ax)
    np.testing.assert_allclose(ln.get_xdata(), h.stress)
    np.testing.assert_allclose(ln.get_ydata(), h.void_ratio())
    assert ax.get_xscale() == "log"
    ax = plot.void_ratio(h, k=2e-3, e0=0.9)
    (ln,) = curves(ax)
    e = h._void_ratio(2e-3, 0.9)
    np.testing.assert_allclose(ln.get_ydata(), e)
    # the snapshot dots sit on the curve
    (dots,) = ax.collections
    np.testing.assert_allclose(
        dots.get_offsets(), np.column_stack([h.stress, e])[h.snapshot_increments]
    )


def curves(ax):
    """The data lines, without the marks of where eq. (10) ends."""
    return [ln for ln in data_lines(ax) if ln.get_gid() != "void-ratio-end"]


def test_void_ratio_panel_marks_where_eq10_ends(scene):
    """The issue: e = −0.041 plotted in panel (e) with nothing said. With K = 2·10^−3 and
    e0 = 0.9 this scene's void ratio falls below 0 near its end: the panel shades the stresses
    from there on and says where in its legend, without a warning (it is seen)."""
    _, h = scene
    end = h.void_ratio_exhausted(k=2e-3, e0=0.9)
    assert end is not None and 0 < end < len(h) - 1
    ax = plot.void_ratio(h, k=2e-3, e0=0.9)
    (span,) = [p for p in ax.patches if p.get_gid() == "void-ratio-end"]
    x0 = span.get_x() if hasattr(span, "get_x") else span.get_xy()[0][0]
    assert x0 == pytest.approx(h.stress[end])
    label = f"e < 0 from σ/σ0 = {h.stress[end]:.3g}: eq. (10) past its end"
    assert label in legend_texts(ax)
    # with the default K it never gets there, and nothing is marked
    ax = plot.void_ratio(h)
    assert not [p for p in ax.patches if p.get_gid() == "void-ratio-end"]
    assert all(not t.startswith("e < 0") for t in legend_texts(ax))


def test_no_fractal_range_is_said_not_drawn():
    """a = 0: panel (b) draws no fit line (a slope there is not a dimension) and its legend,
    like the summary of Figure 13, says "no fractal range (reason)"."""
    h = Sample(a=0.0, seed=0).compress(until_triangles=20000)
    fit = h.fractal_dimension()
    assert not fit.is_fractal
    ax = plot.log_percent_larger(h)
    assert len(data_lines(ax)) == len(h.snapshot_increments) + 1  # the empty legend handle
    assert all(len(ln.get_xdata()) > 0 for ln in data_lines(ax)[:-1])
    assert len(data_lines(ax)[-1].get_xdata()) == 0
    (text,) = [t for t in legend_texts(ax) if t.startswith("no fractal")]
    assert " ".join(text.split()) == f"no fractal range ({fit.reason})"
    fig = plot.figure13(h)
    raw = fig.axes[7].texts[0].get_text()
    summary = " ".join(raw.split())
    assert f"no fractal range ({fit.reason})" in summary
    assert not any(line.startswith("D = ") for line in raw.splitlines())
    end = h.void_ratio_exhausted()
    assert f"below 0 from σ/σ0 = {h.stress[end]:.3g}" in summary
    rendered(fig)


def test_uniformity_coefficient_and_d10_panels(scene):
    _, h = scene
    ax = plot.uniformity_coefficient(h)
    (ln,) = data_lines(ax)
    np.testing.assert_allclose(ln.get_ydata(), h.uniformity_coefficient())
    assert ax.get_xscale() == "log"
    ax = plot.d10(h, snapshots=False)
    (ln,) = data_lines(ax)
    np.testing.assert_allclose(ln.get_ydata(), np.log2(h.d10_ratio()))
    assert ax.get_xscale() == "log" and not ax.collections


def test_stress_is_shown_relative_to_sigma0():
    h = Sample(seed=0, sigma0=4.0).compress(increments=80)
    ax = plot.void_ratio(h)
    np.testing.assert_allclose(data_lines(ax)[0].get_xdata(), h.stress / 4.0)
    ax = plot.percent_larger_by_number(h)
    assert legend_texts(ax)[-1].endswith(f"{h.stress[-1] / 4.0:.3g}")


def test_panels_need_increments():
    h = Sample().history
    for panel in (plot.percent_larger_by_number, plot.log_percent_larger, plot.void_ratio):
        with pytest.raises(ValueError, match="no increments"):
            panel(h)


def test_panels_draw_on_given_axes(scene):
    _, h = scene
    fig, axes = plt.subplots(1, 7)
    panels = (
        plot.percent_larger_by_number,
        plot.log_percent_larger,
        plot.log_number_larger,
        plot.percent_smaller_by_mass,
        plot.void_ratio,
        plot.uniformity_coefficient,
        plot.d10,
    )
    for panel, ax in zip(panels, axes, strict=False):
        assert panel(h, ax) is ax
    assert len(fig.axes) == 7


def test_figure13(scene, tmp_path):
    _, h = scene
    fig = plot.figure13(h)
    assert isinstance(fig, Figure)
    visible = [ax for ax in fig.axes if ax.axison]
    assert len(fig.axes) == 8 and len(visible) == 7
    assert [ax.get_title(loc="left")[:3] for ax in visible] == [f"({c})" for c in "abcdefg"]
    for ax in visible:
        assert ax.get_xlabel() and ax.get_ylabel()
        assert data_lines(ax)
    # (b) keeps the fit in its legend; the snapshot legend is shared in the eighth cell
    ff = h.fractal_dimension()
    assert legend_texts(visible[1]) == [f"D = {ff.dimension:.2f} (orders {ff.r_min}..{ff.r_max})"]
    assert len(legend_texts(fig.axes[7])) == len(h.snapshot_increments)
    rendered(fig)
    fig.savefig(tmp_path / "fig13.png", dpi=50)
    assert (tmp_path / "fig13.png").stat().st_size > 0


def test_figure13_passes_k_and_e0_to_the_void_ratio(scene):
    _, h = scene
    fig = plot.figure13(h, k=2e-3, e0=0.9)
    (ln,) = curves(fig.axes[4])
    e = h._void_ratio(2e-3, 0.9)
    np.testing.assert_allclose(ln.get_ydata(), e)
    summary = fig.axes[7].texts[0].get_text()
    assert f"e = {e[-1]:.3f}" in summary


def test_figure13_on_a_given_figure(scene):
    _, h = scene
    fig = plt.figure()
    assert plot.figure13(h, fig=fig) is fig
    assert len(fig.axes) == 8


def test_the_engine_does_not_import_matplotlib(tmp_path):
    code = (
        "import sys\n"
        "from fractalcrush import Sample\n"
        "h = Sample(seed=0).compress(until_triangles=500)\n"
        "h.fractal_dimension(); h.void_ratio(); h.uniformity_coefficient()\n"
        "bad = [m for m in sys.modules if m.startswith(('matplotlib', 'fractalcrush.plot'))]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], cwd=tmp_path, check=True)


# -- drawn from files ----------------------------------------------------------------------
def test_figure13_from_a_history_npz_a_run_folder_and_a_sample(tmp_path, scene):
    s, h = scene
    h.save(tmp_path / "history.npz", k=2e-3, e0=0.9)

    def panel_e(fig):
        return curves(fig.axes[4])[0].get_ydata()

    want = h._void_ratio(2e-3, 0.9)
    # the K and e0 saved with the history are those drawn, unless others are given
    for source in (tmp_path / "history.npz", str(tmp_path)):
        np.testing.assert_array_equal(panel_e(plot.figure13(source)), want)
    np.testing.assert_array_equal(
        panel_e(plot.figure13(tmp_path, k=1e-4)), h._void_ratio(1e-4, 0.9)
    )
    np.testing.assert_array_equal(panel_e(plot.figure13(s)), h._void_ratio(5e-4, 0.7))
    a = rendered(plot.figure13(h, k=2e-3, e0=0.9))
    b = rendered(plot.figure13(tmp_path / "history.npz"))
    np.testing.assert_array_equal(a, b)  # the same picture, to the pixel
    with pytest.raises(FileNotFoundError, match="no such file"):
        plot.figure13(tmp_path / "nothing")
    with pytest.raises(TypeError, match="expected a History, a Sample"):
        plot.figure13(42)


@pytest.fixture(scope="module")
def small_sweep(tmp_path_factory):
    from fractalcrush import sweep

    out = tmp_path_factory.mktemp("sweep") / "store"
    runs = sweep(
        {"a": [1.0, 4.0], "m": [3.0, 5.0, 8.0]},
        seeds=range(2),
        workers=1,
        until_triangles=600,
        out=out,
        progress=False,
    )
    return out, runs


def sweep_lines(ax):
    """The error-bar lines of a sweep panel (not the hollow markers)."""
    return [ln for ln in ax.get_lines() if ln.get_linestyle() != "None"]


def test_figure_sweep_from_a_store_a_summary_file_and_a_runs_table(tmp_path, small_sweep):
    from fractalcrush import summarize_sweep

    out, runs = small_sweep
    summary = summarize_sweep(runs, ["a", "m"])
    summary.to_csv(tmp_path / "summary.csv", index=False)
    runs.to_parquet(tmp_path / "runs.parquet")
    want = rendered(plot.figure_sweep(summary, ["a", "m"]))
    for source in (out, str(out), tmp_path / "summary.csv", runs, tmp_path / "runs.parquet"):
        fig = plot.figure_sweep(source)  # parameters read from the store or the table
        assert [ax.get_xlabel() for ax in fig.axes[-2:]] == ["a", "m"]
        np.testing.assert_array_equal(rendered(fig), want)
    with pytest.raises(FileNotFoundError, match="holds no sweep.json"):
        plot.figure_sweep(tmp_path)
    with pytest.raises(ValueError, match="neither a summary"):
        plot.figure_sweep(summary[["a", "m"]])


def test_figure_sweep_has_distinct_colours_readable_legends_and_a_title(small_sweep):
    import matplotlib
    from matplotlib.colors import to_hex

    out, _ = small_sweep
    fig = plot.figure_sweep(out)
    assert fig.get_suptitle().startswith("Sweep of a, m: 6 points × 2 seeds")
    rows, cols = len(plot.SWEEP_PANELS), 2
    axes = np.array(fig.axes).reshape(rows, cols)
    for j, n_lines in ((0, 3), (1, 2)):  # against a: one line per m; against m: per a
        for i in range(rows):
            colours = [to_hex(ln.get_color()) for ln in sweep_lines(axes[i, j])]
            assert len(colours) == n_lines and len(set(colours)) == n_lines
        legend = axes[-1, j].get_legend()
        assert len(legend.get_texts()) == n_lines
        small = matplotlib.font_manager.FontProperties(size="small").get_size_in_points()
        assert all(t.get_fontsize() >= small for t in legend.get_texts())
    # many lines: still one colour each (tab20, then a sampled map with markers)
    assert len({to_hex(c) for c in sweep_figure._sweep_colors(14)}) == 14
    assert len({to_hex(c) for c in sweep_figure._sweep_colors(40)}) == 40


def test_figure12_of_a_melange_keys_each_material(tmp_path):
    s = Sample(grid=(2, 2), m=[5.0] * 4 + [9.0] * 4, a=[4.0] * 4 + [1.0] * 4, seed=3)
    s.compress(until_triangles=2000)
    assert len(s.materials) == 2
    for drawn in (s, plot.Picture.of(s)):
        fig = plot.figure12(drawn)
        ax = fig.axes[0]
        outlines = [c for c in ax.collections if c.get_gid() == "material-outline"]
        assert len(outlines) == 2
        texts = [t.get_text() for t in ax.get_legend().get_texts()]
        assert texts == ["material 1: m = 5, a = 4", "material 2: m = 9, a = 1"]
        tints = [c for c in ax.collections if c.get_gid() == "material-tint"]
        # tinted where the faces are white; a picture's colours are left as the bar says
        assert len(tints) == (0 if isinstance(drawn, plot.Picture) else 2)
        rendered(fig)
    # with voids, the positions of material_map still name the right triangles
    v = Sample(grid=(2, 2), m=[5.0] * 4 + [9.0] * 4, voids=[1, 6], seed=3)
    verts, which = tk.initial_by_position(v)
    fresh = Sample(grid=(2, 2))
    np.testing.assert_allclose(verts, fresh.vertices(fresh.leaves()))
    assert which.tolist() == [0, -1, 0, 0, 1, 1, -1, 1]
    fig.savefig(tmp_path / "melange.png")
    # one initial triangle each: each outline is that triangle's perimeter, (2 + √2) d0
    s = Sample(grid=(1, 1), m=[5.0, 9.0], seed=0)
    for label, segments, _ in tk.material_regions(s):
        length = sum(np.hypot(*(sg[1] - sg[0])) for sg in segments)
        assert length == pytest.approx((2 + np.sqrt(2)) * s.d0), label
    # the union of two triangles of one material: the square's 4 sides, not the diagonal
    s = Sample(grid=(2, 1), m=[5.0, 9.0, 5.0, 9.0], seed=0)  # positions 0, 2: one square
    regions = tk.material_regions(s)
    assert [len(segments) for _, segments, _ in regions] == [4, 4]
    # one material: no outline, no legend
    ax = plot.figure12(Sample(seed=0)).axes[0]
    assert ax.get_legend() is None


def test_one_path_draws_every_edge_once_in_one_path(scene):
    s, _ = scene
    ax = plot.fracture_pattern(s, one_path=True)
    (coll,) = [c for c in ax.collections if c.get_gid() == "triangle-edges"]
    (path,) = coll.get_paths()
    v = s.vertices()
    assert len(path.vertices) == 4 * len(v)
    np.testing.assert_array_equal(path.vertices.reshape(-1, 4, 2)[:, :3], v)
    assert coll.get_linewidths()[0] == pytest.approx(0.1)
    # a coloured drawing keeps its collection of triangles
    ax = plot.fracture_pattern(s, one_path=True, color_by="size")
    assert any(isinstance(c, PolyCollection) for c in ax.collections)


def test_log_axes_are_labelled_in_plain_numbers():
    """One form at every tick of a log axis: ``0.05, 0.1, 0.2`` (not ``0.05, 10⁻¹, 0.2``, or
    ``2×10⁰``), and no mathtext."""
    from fractalcrush.plot._toolkit import plain_number

    assert [plain_number(x) for x in (0.05, 0.1, 0.2, 1.0, 20.0, 1e-5)] == [
        "0.05",
        "0.1",
        "0.2",
        "1",
        "20",
        "0.00001",
    ]


# -- what a newcomer met (issue 28) ---------------------------------------------------------
def test_figure_sweep_title_fits_and_log_axes_read_as_plain_numbers(small_sweep):
    """The title is wrapped to the figure's width (it was cut at both ends with one column),
    and a log axis labels its ticks ``2, 3, 6`` (not ``2×10⁰, 3×10⁰, 6×10⁰``)."""
    from fractalcrush import summarize_sweep

    _, runs = small_sweep
    for parameters in (["a"], ["a", "m"]):
        fig = plot.figure_sweep(summarize_sweep(runs, parameters), parameters)
        fig.canvas.draw()
        (title,) = [t for t in fig.texts if t.get_text() == fig.get_suptitle()]
        box = title.get_window_extent()
        assert 0 <= box.x0 and box.x1 <= fig.bbox.width, (box, fig.bbox)
        for i, (_, _, log) in enumerate(plot.SWEEP_PANELS):
            if not log:
                continue
            ax = fig.axes[i * len(parameters)]
            texts = [t.get_text() for t in ax.get_yticklabels(which="both") if t.get_text()]
            assert texts and all(float(t) > 0 for t in texts), texts
        plt.close(fig)


def test_a_scenes_material_names_are_kept_in_the_files_order():
    """Named as the scene names them (A, B), listed in the scene's order, not renumbered in
    the order the materials first appear on the grid."""
    # B's triangles come first on the grid: Sample.materials lists (9, 1) before (5, 4)
    s = Sample(grid=(2, 2), m=[9.0] * 4 + [5.0] * 4, a=[1.0] * 4 + [4.0] * 4, seed=3)
    s.compress(until_triangles=600)
    names = {"A": (5.0, 4.0, 1.0), "B": (9.0, 1.0, 1.0)}
    for drawn in (s, plot.Picture.of(s, material_names=names)):
        kw = {"material_names": names} if drawn is s else {}
        ax = plot.figure12(drawn, **kw).axes[0]
        texts = [t.get_text() for t in ax.get_legend().get_texts()]
        assert texts == ["material A: m = 5, a = 4", "material B: m = 9, a = 1"]
    with pytest.raises(ValueError, match="material_names names no material"):
        plot.figure12(s, material_names={"A": (5.0, 4.0, 1.0)})


def test_a_figures_pixels_are_bounded_before_drawing(tmp_path, capsys):
    """``--dpi 2400`` on a run would make a 26,400 × 36,000-pixel Figure 13 (5.7 GB): refused
    in one line naming --dpi and the largest allowed, before anything is compressed."""
    from fractalcrush import cli
    from fractalcrush.plot._toolkit import check_pixels

    out = tmp_path / "out"
    args = ["--until-triangles", "300", "--figures", "13", "--dpi", "2400"]
    rc = cli.main(["run", "--out", str(out), *args])
    err = capsys.readouterr().err
    assert rc == cli.EXIT_USAGE and err.count("\n") == 1
    assert "--dpi = 2400" in err and "at most" in err and "Figure 13" in err
    assert not (out / "checkpoint.fcs").exists()  # refused before the compression
    largest = int(err.split("at most ")[1].split()[0])
    check_pixels(plot.FIGURE13_SIZE, largest, "Figure 13")  # the largest allowed passes
    with pytest.raises(ValueError, match="dpi = 1200"):
        check_pixels(plot.FIGURE13_SIZE, 1200, "Figure 13")


@pytest.mark.skipif(not hasattr(__import__("os"), "mkfifo"), reason="needs FIFOs")
def test_a_sweep_json_that_is_a_fifo_is_refused_not_waited_on(tmp_path):
    import os
    import signal

    store = tmp_path / "store"
    store.mkdir()
    os.mkfifo(store / "sweep.json")
    signal.alarm(20)  # (a hang fails the test rather than stopping the suite)
    try:
        with pytest.raises(ValueError, match="not a regular file"):
            plot.figure_sweep(store)
    finally:
        signal.alarm(0)


def test_the_command_line_names_a_scenes_materials(tmp_path):
    """``run --scene`` (and ``plot DIR``) name Figure 12's materials as the scene does, from
    run.json's scene table, in its order (B's squares come first on this grid)."""
    import json

    from fractalcrush import cli
    from fractalcrush.cli.figures import _material_names

    scene = tmp_path / "mel.toml"
    scene.write_text(
        'grid = [2, 2]\nmaterial_map = ["BA", "AB"]\n'
        "[materials.A]\nm = 5\na = 4\n[materials.B]\nm = 10\na = 1\n"
    )
    out = tmp_path / "out"
    args = ["--scene", str(scene), "--until-triangles", "600", "--quiet", "--figures", "none"]
    assert cli.main(["run", "--out", str(out), *args]) == 0
    s = Sample.load(out / "checkpoint.fcs")
    assert [tuple(m)[:2] for m in s.materials] == [(10.0, 1.0), (5.0, 4.0)]
    names = _material_names(s, json.loads((out / "run.json").read_text()))
    assert names == {"A": (5.0, 4.0, 1.0), "B": (10.0, 1.0, 1.0)}
    texts = [
        t.get_text()
        for t in plot.figure12(s, material_names=names).axes[0].get_legend().get_texts()
    ]
    assert texts == ["material A: m = 5, a = 4", "material B: m = 10, a = 1"]
    assert _material_names(s, {"scene": None}) is None
