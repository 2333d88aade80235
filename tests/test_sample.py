"""The binary-triangle sample through the Python API: arrays, splitting, errors, and an
independent geometric check of the co-ordination numbers and vertices."""

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fractalcrush as fc
from fractalcrush import Sample
from oracle import geometric_neighbours, vertices_from_string

BITS = 160  # exact to strings of about 300 digits


def test_flag_constants():
    assert (fc.SPLIT, fc.IN_SAMPLE, fc.BOUNDARY, fc.DISCARDED) == (0, 1, 2, 3)


def test_papers_5x5_grid():
    s = Sample()
    assert s.n_in_sample == 50
    assert s.z == 28
    assert s.n_elements == 2 * (50 + 28) - 1 == s.elements_for(50)
    assert s.master_height == pytest.approx(3.2, rel=1e-15)
    assert s.d0 == pytest.approx(0.2, rel=1e-15)
    assert s.binary_string(0) == "0"
    leaves = s.leaves()
    assert len(leaves) == 50
    assert np.all(s.coordination[leaves] == 3)
    assert np.all(s.flags[leaves] == fc.IN_SAMPLE)
    assert all(s.depth(t) == 9 and s.size_order(t) == 0 for t in leaves)
    assert all(s.size(t) == pytest.approx(0.2) for t in leaves)


@pytest.mark.parametrize("grid", [(1, 1), (6, 10), (7, 3), (16, 16), (1, 4096), (4096, 1)])
def test_grid_shapes(grid):
    s = Sample(grid=grid)
    i, j = grid
    assert s.n_in_sample == 2 * i * j
    assert s.n_elements == s.elements_for(2 * i * j)
    assert np.all(s.coordination[s.leaves()] == 3)
    assert s.master_height == pytest.approx(2 ** int(np.ceil(np.log2(i + j))) / np.sqrt(i * j))


def test_arrays_are_read_only_copies_with_paper_dtypes():
    s = Sample()
    for name, dtype in [
        ("parents", np.uint32),
        ("children0", np.uint32),
        ("children1", np.uint32),
        ("digits", np.uint8),
        ("flags", np.uint8),
        ("coordination", np.uint32),
    ]:
        a = getattr(s, name)
        assert a.dtype == dtype and len(a) == s.n_elements
        with pytest.raises(ValueError):
            a[0] = 1
    p, c0, c1, z = s.parents, s.children0, s.children1, s.digits
    split = np.nonzero(s.flags == fc.SPLIT)[0]
    assert np.all(p[c0[split]] == split) and np.all(p[c1[split]] == split)
    assert np.all(c1[split] == c0[split] + 1)
    assert np.all(z[c0[split]] == 0) and np.all(z[c1[split]] == 1)
    assert np.all(p[1:] < np.arange(1, len(p)))  # children after parents


def test_split_returns_children_and_updates():
    s = Sample()
    t = int(s.leaves()[7])
    a, b = s.split(t)
    assert (a, b) == (s.n_elements - 2, s.n_elements - 1)
    assert s.flags[t] == fc.SPLIT and s.flags[a] == s.flags[b] == fc.IN_SAMPLE
    assert s.binary_string(a) == s.binary_string(t) + "0"
    assert s.binary_string(b) == s.binary_string(t) + "1"
    assert s.size(a) == pytest.approx(s.size(t) / np.sqrt(2))
    assert s.n_in_sample == 51
    assert s.n_elements == s.elements_for(51)


def test_bad_input_errors_name_the_parameter():
    s = Sample()
    with pytest.raises(fc.NotInSampleError, match="not an in-sample"):
        s.split(0)
    assert issubclass(fc.NotInSampleError, ValueError)
    with pytest.raises(IndexError, match="does not exist"):
        s.split(10**6)
    with pytest.raises(IndexError):
        s.binary_string(-1)
    with pytest.raises(IndexError):
        s.vertices([0, 10**6])
    boundary = int(np.nonzero(s.flags == fc.BOUNDARY)[0][0])
    with pytest.raises(fc.NotInSampleError):
        s.neighbours(boundary)
    for kwargs, name in [
        ({"grid": (0, 5)}, "grid columns i"),
        ({"grid": (5, 4097)}, "grid rows j"),
        ({"m": 0.0}, "m"),
        ({"m": float("nan")}, "m"),
        ({"m": 1001}, "m"),
        ({"a": -1e-9}, "a"),
        ({"a": float("inf")}, "a"),
        ({"seed": -1}, "seed"),
        ({"tolerance": 1.5}, "tolerance"),
        ({"factor": 1.0}, "factor"),
        ({"initial_survival": 1.0}, "initial_survival"),
    ]:
        with pytest.raises(ValueError, match=f"^{name} must"):
            Sample(**kwargs)
    with pytest.raises(TypeError, match="grid"):
        Sample(grid=5)
    with pytest.raises(TypeError, match="integer"):
        s.split(1.5)
    with pytest.raises(ValueError, match="^i must"):
        s.split(2**70)
    with pytest.raises(ValueError, match="^k must"):
        s.elements_for(2**63)
    with pytest.raises(ValueError, match="m=0.001, sigma0=1"):
        Sample(m=0.001).compress(increments=1)  # the first stress underflows: said, naming them


def test_repr_says_what_the_sample_is():
    r = repr(Sample(grid=(6, 10), m=3, a=2, seed=4))
    assert "6x10" in r and "120 triangles" in r and "m=3" in r and "a=2" in r and "seed=4" in r


def check_geometry(s: Sample) -> None:
    """Stored co-ordination, the search's neighbour lists and the engine's vertices against the
    oracle; neighbour symmetry; children tile their parents; in-sample area exactly 1."""
    flags = s.flags
    leaves = [int(t) for t in s.leaves()]
    in_sample = set(leaves)
    counted = {int(e) for e in np.nonzero((flags == fc.IN_SAMPLE) | (flags == fc.BOUNDARY))[0]}
    strings = {e: s.binary_string(e) for e in counted}
    nbrs, base_left = geometric_neighbours(strings, in_sample, BITS)
    coord = s.coordination
    for t in leaves:
        assert coord[t] == len(nbrs[t]) + (t in base_left), s.binary_string(t)
        assert set(s.neighbours(t)) == nbrs[t]
        assert s.on_base_or_left(t) == (t in base_left)
        for u in nbrs[t]:
            if u in in_sample:
                assert t in nbrs[u]
    h = Fraction(s.master_height)
    unit = s.master_height / 2**BITS
    verts = s.vertices(leaves)
    total = Fraction(0)
    for t, v in zip(leaves, verts, strict=False):
        r, a, b = vertices_from_string(strings[t], BITS)
        # right angle, clockwise (B), anticlockwise (A)
        expect = np.array([r, b, a], dtype=float) * unit
        np.testing.assert_allclose(v, expect, rtol=0, atol=1e-12)
        total += Fraction(1, 2 ** (len(strings[t]) - 1))
    # The grid has unit area: its share of the master's area h²/2 is exactly 2 / h²,
    # with h² = 4^n / (i j).
    i, j = s.grid
    n = (i + j - 1).bit_length()
    assert total == Fraction(2 * i * j, 4**n)
    assert abs(float(total * h * h / 2) - 1.0) < 1e-15


@pytest.mark.parametrize("grid", [(1, 1), (5, 5), (6, 10), (7, 3), (16, 16)])
def test_initial_grids_against_geometry(grid):
    check_geometry(Sample(grid=grid))


@settings(
    max_examples=150,
    deadline=None,
    derandomize=True,  # the same cases on every run, so a CI failure replays
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    grid=st.sampled_from([(1, 1), (5, 5), (6, 10), (7, 3), (2, 3)]),
    choices=st.lists(st.floats(0, 1, exclude_max=True), min_size=0, max_size=60),
    chain=st.booleans(),
)
def test_random_splits_against_geometry(grid, choices, chain):
    s = Sample(grid=grid)
    for u in choices:
        leaves = s.leaves()
        t = int(leaves[-1] if chain and u < 0.8 else leaves[int(u * len(leaves))])
        s.split(t)
    check_geometry(s)


def test_strings_deeper_than_64_digits():
    s = Sample(grid=(7, 3))
    t = int(s.leaves()[5])
    for _ in range(130):
        t = s.split(t)[1 if s.depth(t) % 3 else 0]
    assert s.depth(t) > 128
    assert len(s.binary_string(t)) == s.depth(t)
    assert s.size(t) == pytest.approx(s.d0 * 2 ** (-s.size_order(t) / 2), rel=1e-14)
    check_geometry(s)
