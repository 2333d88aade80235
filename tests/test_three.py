"""The three-dimensional sample's interface: grids, vertices, splits, formulations, saving."""

import pickle

import numpy as np
import pytest

from fractalcrush import Sample


def test_a_block_of_cubes_is_a_three_dimensional_sample():
    s = Sample(grid=(2, 3, 1), seed=1)
    assert s.dimension == 3 and s.grid == (2, 3, 1)
    assert s.parameters()["dimension"] == 3 and s.parameters()["grid"] == [2, 3, 1]
    assert Sample(grid=(5, 5)).dimension == 2
    leaves = s.leaves()
    assert len(leaves) == 6 * 2 * 3 * 1
    v = s.vertices()
    assert v.shape == (36, 4, 3) and v.dtype == np.float64
    # six Kuhn tetrahedra per unit cube: volume 1/6 each, the block's corner at the origin
    e = v[:, 1:] - v[:, :1]
    assert np.allclose(np.abs(np.linalg.det(e)) / 6, 1 / 6)
    assert v.min() == 0 and tuple(v.max(axis=(0, 1))) == (2, 3, 1)
    assert (s.coordination[leaves] == 4).all()
    assert (s.size_orders[leaves] == 0).all()


def test_splits_keep_co_ordination_and_halve_volume():
    s = Sample(grid=(1, 1, 1))
    t = int(s.leaves()[0])
    a, b = s.split(t)
    va, vb, vt = (
        np.abs(np.linalg.det(s.vertices([x])[0, 1:] - s.vertices([x])[0, :1])) for x in (a, b, t)
    )
    assert va == vb == vt / 2
    assert s.size_orders[a] == 1 and s.binary_string(a).endswith("0")
    leaves = s.leaves()
    assert (s.search_coordination(leaves) == s.coordination[leaves]).all()
    assert all(n in set(leaves.tolist()) for n in s.neighbours(a))


@pytest.mark.parametrize("grid", [(3, 2), (2, 2, 1)])
@pytest.mark.parametrize("boundary", ["walls", "periodic"])
def test_affected_are_those_whose_co_ordination_rises(grid, boundary):
    s = Sample(grid=grid, boundary=boundary)
    rng = np.random.default_rng(4)
    raised = 0
    for _ in range(150):
        leaves = s.leaves()
        t = int(leaves[rng.integers(len(leaves))])
        predicted = s.affected(t)
        before = s.coordination.copy()
        a, b = s.split(t)
        after = s.coordination[: len(before)]
        rose = np.flatnonzero(after != before)
        rose = rose[rose != t]
        assert sorted(set(predicted)) == rose.tolist()
        for e in set(predicted):
            assert after[e] == before[e] + predicted.count(e)
        assert len(predicted) <= (1 if len(grid) == 2 else 2)
        raised += len(predicted)
    assert raised > 100  # most splits raise someone: the check above is not vacuous


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"sampler": "classes"},
        {"strength": "quenched"},
        {"strength": "quenched", "stepping": "increments"},
        {"boundary": "periodic"},
    ],
)
def test_compressions_save_load_and_pickle(tmp_path, kw):
    s = Sample(grid=(2, 2, 2), seed=3, **kw)
    s.compress(until_triangles=1500)
    assert s.n_in_sample >= 1500
    leaves = s.leaves()
    assert (s.search_coordination(leaves) == s.coordination[leaves]).all()
    path = tmp_path / "s.fcs"
    s.save(path)
    for t in (Sample.load(path), pickle.loads(pickle.dumps(s))):
        assert t.grid == (2, 2, 2) and t.dimension == 3
        assert (t.coordination == s.coordination).all()
        assert t.n_increments == s.n_increments and t.stress == s.stress
    again = Sample(**s.parameters())
    assert again.grid == s.grid


def test_bad_grids_name_grid_and_the_range():
    for grid in [(0, 1, 1), (1, 1, 257), (1, 2, 3, 4)]:
        with pytest.raises((ValueError, TypeError), match="grid"):
            Sample(grid=grid)
    with pytest.raises(ValueError, match="dimension"):
        Sample(grid=(2, 2), dimension=3)


def test_scene_grids_and_sweep_cells_take_three_sides():
    import importlib

    from fractalcrush.cli import options as cli

    sweep = importlib.import_module("fractalcrush.sweep")

    assert cli._grid("5x5x5") == (5, 5, 5) and cli._grid("4x3") == (4, 3)
    with pytest.raises(Exception, match="5x5x5"):
        cli._grid("5x5x5x5")
    assert sweep._cell([5, 5, 5], "grid") == "5x5x5"
    s = Sample(grid=[2, 2, 2])  # a scene's list
    assert s.grid == (2, 2, 2)


def test_the_plane_pictures_refuse_a_block_in_one_line():
    """raster and edge_coverage draw the plane grid; a block is drawn by its sections."""
    s = Sample(grid=(1, 1, 1))
    for draw in (lambda: s.raster(pixels=(8, 8)), lambda: s.edge_coverage(0.5, pixels=(8, 8))):
        with pytest.raises(RuntimeError, match="drawn by its planar sections"):
            draw()
