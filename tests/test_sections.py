"""Sections of a 3-D sample (fractalcrush.sections) on the oracle's exact tetrahedra: the cut
polygons tile the plane's rectangle of the block, each tetrahedron straddling the plane is cut
once and no other, and the grains cut have a fitted dimension with the bound of the plane."""

import numpy as np
import oracle3
import pytest

from fractalcrush import sections
from fractalcrush.plot import section_pattern


def _mesh(grid=(2, 1, 1), splits=600, seed=0):
    s = oracle3.Bisection(grid, 1 << 12)
    s.random_splits(splits, seed)
    v = s.array()
    r = np.array(list(s.tets.values()))
    return v / s.unit, r, tuple(float(n) for n in grid)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_the_polygons_tile_the_section(axis):
    v, r, extent = _mesh()
    c = (0.5 + sections.OFF_MIDDLE) * extent[axis]
    cut = sections.section(v, r, axis, c)
    assert cut.extent == extent
    others = [extent[a] for a in range(3) if a != axis]
    # every polygon has area, and together they cover the block's cross-section exactly once
    assert (cut.areas > 0).all()
    np.testing.assert_allclose(cut.areas.sum(), others[0] * others[1], rtol=1e-12)
    straddle = (v[:, :, axis].min(axis=1) < c) & (v[:, :, axis].max(axis=1) > c)
    np.testing.assert_array_equal(cut.indices, np.flatnonzero(straddle))
    np.testing.assert_array_equal(cut.size_orders, r[straddle])
    # each polygon's vertices lie in its tetrahedron's faces: in the hull of the cut, at c
    lo = v[cut.indices].min(axis=1)[:, [a for a in range(3) if a != axis]]
    hi = v[cut.indices].max(axis=1)[:, [a for a in range(3) if a != axis]]
    assert ((cut.polygons >= lo[:, None] - 1e-12) & (cut.polygons <= hi[:, None] + 1e-12)).all()


def test_a_plane_in_the_faces_cuts_nothing_with_area():
    v, r, extent = _mesh(grid=(1, 1, 1), splits=0)
    # the six Kuhn tetrahedra of a cube cut at x = 0.5: those stepping along x first or last
    # in triangles (one vertex beyond the plane), the two stepping along it second in
    # quadrilaterals
    mid = sections.section(v, r, 0, 0.5)
    assert len(mid.indices) == 6
    triangles = (mid.polygons[:, 2] == mid.polygons[:, 3]).all(axis=1)
    assert triangles.sum() == 4
    np.testing.assert_allclose(mid.areas.sum(), 1.0, rtol=1e-15)
    # at x = 1 (a side) nothing is cut
    assert len(sections.section(v, r, 0, 1.0).indices) == 0


def test_the_dimension_of_a_section():
    # cut counts N(>= d) ∝ d^-1.5 over 12 orders of d ∝ 2^(-r/3)
    n_ge = np.round(2.0 ** (1.5 * np.arange(13) / 3) * 10).astype(np.int64)
    counts = np.diff(np.concatenate([[0], n_ge]))
    ff = sections.section_dimension(counts, fit=(0, 12))
    assert ff.embedding == 2 and ff.is_fractal
    assert ff.dimension == pytest.approx(1.5, abs=0.02)
    steep = np.round(2.0 ** (2.5 * np.arange(13) / 3) * 10).astype(np.int64)
    ff = sections.section_dimension(np.diff(np.concatenate([[0], steep])), fit=(0, 12))
    assert not ff.is_fractal and "outside (0, 2]" in ff.reason
    with pytest.raises(ValueError, match="cuts no tetrahedron"):
        sections.section_dimension(np.zeros(3, dtype=np.int64))


def test_drawing_a_section():
    v, r, extent = _mesh()
    cut = sections.section(v, r, 2, (0.5 + sections.OFF_MIDDLE) * extent[2])
    ax = section_pattern(cut)
    (coll,) = ax.collections
    assert len(coll.get_paths()) == len(cut.indices)
    assert ax.get_xlim() == (0.0, 2.0) and ax.get_ylim() == (0.0, 1.0)
    assert "tetrahedra cut" in ax.get_title()
    with pytest.raises(ValueError, match="axis must be 0, 1 or 2"):
        sections.section(v, r, 3, 0.5)
    with pytest.raises(ValueError, match="shape"):
        sections.section(v[:, :3], r, 0, 0.5)


# -- the drawing, as a newcomer reads it (issue 28) ------------------------------------------
@pytest.fixture(scope="module")
def block():
    from fractalcrush import Sample

    s = Sample(grid=(2, 2, 2), seed=0)
    s.compress(until_triangles=3000)
    return s


def test_figure12_and_explore_of_a_block_draw_its_sections(block):
    """`plot.figure12` and `plot.explore` of a 3-D sample draw its three sections (they
    raised ``too many values to unpack``)."""
    import matplotlib.pyplot as plt

    from fractalcrush import plot

    for fig in (plot.figure12(block), plot.explore(block)):
        assert "Sections through the fractured tetrahedra" in fig.get_suptitle()
        titles = [ax.get_title() for ax in fig.axes[:3]]
        assert all("tetrahedra cut" in t for t in titles)
        fig.canvas.draw()
        plt.close(fig)


def test_a_section_title_says_where_the_plane_is(block):
    """``x = 1 (50.0 % across the block)``: its place in the length unit and across the block,
    not ``x = 0.500 X``."""
    for axis, name in enumerate("xyz"):
        cut = sections.slice_sample(block, axis)
        assert cut.label == f"{name} = {cut.position:.4g} (50.0 % across the block)"
        assert f"section {cut.label}" in section_pattern(cut).get_title()


def test_figure13_of_a_block_speaks_of_tetrahedra_and_labels_sizes_alike(block):
    """Figure 13's summary counts tetrahedra (not triangles); a size axis labels every tick
    in one form (``0.05, 0.1, 0.2``, never ``10⁻¹`` beside plain numbers)."""
    import matplotlib.pyplot as plt

    from fractalcrush import plot

    fig = plot.figure13(block.history)
    summary = fig.axes[7].texts[0].get_text()
    assert "tetrahedra at the end" in summary and "triangles" not in summary
    fig.canvas.draw()
    for ax in (fig.axes[0], fig.axes[3]):
        labels = [t.get_text() for t in ax.get_xticklabels() if t.get_text()]
        assert labels and not any("10" in t and not t.replace(".", "").isdigit() for t in labels)
        assert all(float(t) > 0 for t in labels)  # each a plain number
    plt.close(fig)
