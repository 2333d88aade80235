"""Voids (`Sample(voids=...)`) through the Python API: they never break and touch nothing
(checked against an independent geometry), their area enters the void ratio, they are saved,
checked on restore and drawn in Figure 12."""

import numpy as np
import pytest

import fractalcrush as fc
from fractalcrush import Sample, _store, plot
from oracle import geometric_neighbours, torus_contacts

BITS = 160
VOIDS = [0, 7, 19, 33, 48]


def _check(s: Sample) -> None:
    flags = s.flags
    voids = s.void_elements()
    assert np.all(flags[voids] == fc.DISCARDED) and np.all(s.coordination[voids] == 0)
    leaves = [int(t) for t in s.leaves()]
    assert not set(leaves) & {int(v) for v in voids}
    if s.boundary == "periodic":
        unit = 1 << (BITS - s.n)
        i, j = s.grid
        geo = torus_contacts({t: s.binary_string(t) for t in leaves}, BITS, i * unit, j * unit)
        for t in leaves:
            assert s.coordination[t] == len(geo[t]) and sorted(s.neighbours(t)) == geo[t]
        return
    touching = np.nonzero((flags == fc.IN_SAMPLE) | (flags == fc.BOUNDARY))[0]
    strings = {int(e): s.binary_string(int(e)) for e in touching}
    nbrs, base_left = geometric_neighbours(strings, set(leaves), BITS)
    for t in leaves:
        assert set(s.neighbours(t)) == nbrs[t]
        assert s.coordination[t] == len(nbrs[t]) + (t in base_left)


@pytest.mark.parametrize("boundary", ["walls", "periodic"])
def test_voids_never_break_and_touch_nothing(boundary):
    s = Sample(voids=VOIDS, boundary=boundary, seed=1)
    assert s.voids == tuple(VOIDS) and s.parameters()["voids"] == VOIDS
    assert s.n_in_sample == 50 - len(VOIDS)
    new = Sample()
    np.testing.assert_array_equal(s.void_elements(), new.leaves()[VOIDS])
    _check(s)
    s.compress(until_triangles=3000)
    _check(s)
    assert s.void_area == pytest.approx(len(VOIDS) / 50)


def test_void_ratio_counts_the_voids():
    dense = Sample(seed=3)
    porous = Sample(seed=3, voids=VOIDS)
    h0 = dense.compress(until_triangles=2000)
    h = porous.compress(until_triangles=2000)
    f = len(VOIDS) / 50
    e = h.void_ratio(initial=True)
    assert e[0] == pytest.approx(0.7 + f / (1 - f))
    # eq. (10)'s part per unit solid area, plus the voids' own ratio
    surface = h.splits @ (h.sizes / h.d0)
    expected = 0.7 + f / (1 - f) - np.cumsum(5e-4 * surface / h.stress) / (1 - f)
    np.testing.assert_allclose(e[1:], expected, rtol=1e-12)
    assert h0.void_area == 0.0 and h0.void_ratio(initial=True)[0] == 0.7


def test_voids_are_saved_and_checked(tmp_path):
    s = Sample(voids=VOIDS, boundary="periodic")
    s.compress(until_triangles=1500)
    path = tmp_path / "voids.fcs"
    s.save(path)
    t = Sample.load(path)
    assert t.voids == s.voids
    np.testing.assert_array_equal(t.coordination, s.coordination)
    state = _store.state_of(s._engine)
    for bad in ([0, 0, 7], [50], [7, 0]):
        state["arrays"]["voids"] = np.array(bad, dtype=np.uint32)
        with pytest.raises(fc.SampleFileError, match="voids"):
            _store.engine_from(state)
    state["arrays"]["voids"] = np.array([1, 2], dtype=np.uint32)
    with pytest.raises(fc.SampleFileError):
        _store.engine_from(state)  # another void set: the grid no longer matches


def test_void_arguments_are_checked():
    with pytest.raises(ValueError, match="voids"):
        Sample(voids=[3, 3])
    with pytest.raises(ValueError, match="voids"):
        Sample(voids=[50])
    with pytest.raises(ValueError, match="voids"):
        Sample(voids=list(range(50)))
    with pytest.raises(TypeError, match="voids"):
        Sample(voids="1")
    with pytest.raises(TypeError, match="voids"):
        Sample(voids=[1.5])


def test_figure12_draws_the_voids(tmp_path):
    s = Sample(voids=VOIDS, seed=0)
    s.compress(until_triangles=2000)
    fig = plot.figure12(s)
    ax = fig.axes[0]
    assert len(ax.collections) == 2
    assert len(ax.collections[1].get_paths()) == len(VOIDS)
    fig.savefig(tmp_path / "f12.png", dpi=60)


def test_until_void_ratio_starts_from_the_voids():
    """The void-ratio rule and its checks start from e0 plus the voids' own ratio."""
    s = Sample(voids=VOIDS, seed=2)
    start = 0.7 + 0.1 / 0.9
    h = s.compress(until_void_ratio=start - 0.05)
    assert h.stopped_by == "until_void_ratio"
    assert h.void_ratio()[-1] <= start - 0.05 < h.void_ratio()[-2]
