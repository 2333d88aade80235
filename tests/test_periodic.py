"""The wrap-around boundary (`boundary="periodic"`) through the Python API: contacts against an
independent torus geometry after random splits and after a compression, saving and restoring,
the command line, and walls left as they were."""

import json

import numpy as np
import pytest

import fractalcrush as fc
from fractalcrush import Sample, _store
from fractalcrush.cli import main
from oracle import torus_contacts

BITS = 160


def _check_torus(s: Sample) -> None:
    leaves = [int(t) for t in s.leaves()]
    strings = {t: s.binary_string(t) for t in leaves}
    unit = 1 << (BITS - s.n)
    i, j = s.grid
    geo = torus_contacts(strings, BITS, i * unit, j * unit)
    coordination = s.coordination
    for t in leaves:
        assert coordination[t] == len(geo[t]) >= 3, t
        assert sorted(s.neighbours(t)) == geo[t], t
        assert not s.on_base_or_left(t)
    np.testing.assert_array_equal(s.search_coordination(leaves), coordination[leaves])


@pytest.mark.parametrize("grid", [(1, 1), (2, 1), (1, 3), (4, 3), (5, 5)])
def test_random_splits_agree_with_the_torus(grid):
    s = Sample(grid=grid, boundary="periodic")
    assert s.boundary == "periodic" and s.parameters()["boundary"] == "periodic"
    rng = np.random.default_rng(sum(grid))
    for k in range(300):
        leaves = s.leaves()
        s.split(int(leaves[rng.integers(len(leaves))]))
        if k % 60 == 0:
            _check_torus(s)
    _check_torus(s)


def test_a_compression_on_a_torus_and_its_file(tmp_path):
    s = Sample(grid=(3, 4), boundary="periodic", seed=2)
    s.compress(until_triangles=2000)
    _check_torus(s)
    path = tmp_path / "torus.fcs"
    s.save(path)
    t = Sample.load(path)
    assert t.boundary == "periodic"
    np.testing.assert_array_equal(t.coordination, s.coordination)
    s.compress(until_triangles=4000)
    t.compress(until_triangles=4000)
    np.testing.assert_array_equal(t.parents, s.parents)
    # the boundary is part of the state: a file whose scalar was changed is refused, or read
    # as the boundary it names (the contacts recomputed for it, never read)
    state = _store.state_of(s._engine)
    for bad in ("torus", 1, None):
        state["scalars"]["boundary"] = bad
        with pytest.raises(fc.SampleFileError, match="boundary"):
            _store.engine_from(state)
    del state["scalars"]["boundary"]
    with pytest.raises(fc.SampleFileError, match="boundary"):
        _store.engine_from(state)
    state["scalars"]["boundary"] = "walls"
    walls = Sample._wrap(_store.engine_from(state))
    assert walls.boundary == "walls"
    assert not np.array_equal(walls.coordination, s.coordination)


def test_walls_are_the_default_and_unchanged():
    a, b = Sample(seed=4), Sample(seed=4, boundary="walls")
    assert a.boundary == "walls"
    a.compress(until_triangles=5000)
    b.compress(until_triangles=5000)
    np.testing.assert_array_equal(a.parents, b.parents)
    with pytest.raises(ValueError, match="boundary must be 'walls' or 'periodic'"):
        Sample(boundary="torus")
    with pytest.raises(TypeError, match="boundary"):
        Sample(boundary=1)


def test_cli_periodic(tmp_path):
    out = tmp_path / "run"
    code = main(
        ["run", "--boundary", "periodic", "--until-triangles", "800", "--out", str(out)]
        + ["--no-figures", "--quiet"]
    )
    assert code == 0
    run = json.loads((out / "run.json").read_text())
    assert run["parameters"]["boundary"] == "periodic"
    assert Sample.load(out / "checkpoint.fcs").boundary == "periodic"


@pytest.mark.parametrize("boundary", ["walls", "periodic"])
def test_a_zero_computes_coordination_when_asked(boundary):
    """With a = 0 the engine keeps no co-ordination; `coordination` computes it on demand, equal
    to the paper's search on every triangle."""
    s = Sample(a=0.0, boundary=boundary, seed=5)
    s.compress(until_triangles=3000)
    leaves = s.leaves()
    c = s.coordination
    assert np.all(c[leaves] >= 3)
    np.testing.assert_array_equal(s.search_coordination(leaves), c[leaves])


def test_skipping_coordination_changes_no_draw():
    """a = 1e-300 changes no probability of eq. (1) in floating point ((C − 2)^a rounds to 1)
    but keeps co-ordination; a = 0 skips it: the paper's sampler draws the same either way."""
    fast, kept = Sample(a=0.0, seed=7), Sample(a=1e-300, seed=7)
    fast.compress(until_triangles=4000)
    kept.compress(until_triangles=4000)
    np.testing.assert_array_equal(fast.parents, kept.parents)
    np.testing.assert_array_equal(fast.coordination, kept.coordination)
