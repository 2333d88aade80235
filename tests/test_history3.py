"""The derived quantities of a 3-D history (fractalcrush.history): sizes from volumes, mass by
volume, the new face of each split measured on the oracle's exact tetrahedra, the void ratio of
eq. (8) with it, the solid volume of a block, and the bound of a fractal dimension in 3-D."""

import math

import numpy as np
import oracle3
import pytest

from fractalcrush.history import NEW_FACE_AREA_3D, FractalFit, History


def _history(splits, initial, grid=(1, 1, 1), stress=None, dimension=3, void_area=0.0):
    splits = np.asarray(splits, dtype=np.int64)
    n = len(splits)
    stress = np.linspace(1.0, 2.0, n) if stress is None else np.asarray(stress, dtype=float)
    initial = np.asarray(initial, dtype=np.int64)
    states = initial.sum() + np.cumsum(splits.sum(axis=1))
    return History(
        stress=stress,
        n_triangles=states.astype(np.int64),
        passes=np.ones(n, dtype=np.int64),
        splits=splits,
        hit_max_passes=np.zeros(n, dtype=bool),
        initial_counts=initial,
        d0=1.0,
        parameters={"dimension": dimension, "grid": list(grid)},
        void_area=void_area,
    )


def _face_area2(t) -> int:
    """Four times the squared area of triangle t (three integer points), exactly."""
    a, b, c = (np.array(p, dtype=object) for p in t)
    u, v = b - a, c - a
    cross = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
    return sum(x * x for x in cross)


def test_the_new_face_of_each_order_on_exact_tetrahedra():
    s = oracle3.Bisection((1, 1, 1), 1 << 8)
    first = next(iter(s.tets))
    areas2, volumes = [], []
    t = first
    for r in range(9):
        volumes.append(abs(int(oracle3.volumes6(np.array([t], dtype=np.int64))[0])))
        c0, c1 = s.split(t)
        shared = [p for p in c0 if p in c1]
        assert len(shared) == 3
        areas2.append(_face_area2(shared))
        t = c0 if r % 2 else c1
    h = _history(np.zeros((1, 10), dtype=np.int64), [6])
    ratio = np.array([math.sqrt(a / areas2[0]) for a in areas2])
    np.testing.assert_allclose(h.new_surface[:9], ratio, rtol=1e-15)
    np.testing.assert_allclose(NEW_FACE_AREA_3D, ratio[:3], rtol=1e-15)
    # d ∝ V^(1/3): each split halves the volume, and the sizes follow
    assert volumes == [volumes[0] >> r for r in range(9)]
    np.testing.assert_allclose(h.sizes[:9] ** 3, np.exp2(-np.arange(9.0)), rtol=1e-15)


def test_mass_by_volume_and_the_void_ratio():
    # one of the six split once, then one of its children
    h = _history([[1, 0], [0, 1]], [6], grid=(1, 1, 1), stress=[2.0, 4.0])
    assert h.dimension == 3
    assert h.counts(-1).tolist() == [5, 1, 2]
    d, p = h.percent_smaller_by_mass(-1)
    mass = np.array([5.0, 0.5, 0.5])  # volumes 1, 1/2, 1/4 of an initial tetrahedron
    np.testing.assert_allclose(p, 100 * np.cumsum(mass[::-1])[::-1] / 6, rtol=1e-15)
    assert h.solid_volume == pytest.approx(1 / 125, rel=1e-15)
    k = 1e-3
    e = h.void_ratio(k=k, e0=0.7)
    expected = 0.7 - np.cumsum([k * 1.0 / 2.0, k * 0.5 / 4.0]) * 125
    np.testing.assert_allclose(e, expected, rtol=1e-15)
    # a block of 5 × 5 × 5 cubes is the unit of V_s; explicit voids take their share
    assert _history([[0]], [750], grid=(5, 5, 5)).solid_volume == 1.0
    assert _history([[0]], [600], grid=(5, 5, 5), void_area=0.2).solid_volume == 0.8


def test_a_fractal_dimension_in_three_dimensions():
    # counts N(>= d) ∝ d^-2.5 over 9 orders: a fractal of the volume, not of the plane
    r = np.arange(10)
    n_ge = np.round(6 * 2.0 ** (2.5 * r / 3)).astype(np.int64)
    counts = np.diff(np.concatenate([[0], n_ge]))
    fit = _history([[0]], counts).fractal_dimension(fit=(0, 9))
    assert fit.dimension == pytest.approx(2.5, abs=0.02) and fit.is_fractal, fit
    flat = FractalFit(2.5, 0.0, 0, 9, 0.1, 1.0, 10, 0.999, embedding=2)
    assert not flat.is_fractal and "outside (0, 2]" in flat.reason
    steep = FractalFit(3.2, 0.0, 0, 9, 0.1, 1.0, 10, 0.999, embedding=3)
    assert not steep.is_fractal and "outside (0, 3]" in steep.reason
    few = FractalFit(2.5, 0.0, 0, 3, 0.1, 1.0, 4, 0.999, embedding=3)
    assert "4 size orders hold tetrahedra" in few.reason


def test_two_dimensions_by_default():
    h = _history([[1, 0]], [50], grid=(5, 5), dimension=2)
    h.parameters.pop("dimension")
    assert h.dimension == 2
    np.testing.assert_array_equal(h.sizes, np.exp2(-np.arange(3) / 2.0))
    np.testing.assert_array_equal(h.new_surface, h.sizes)


def test_the_default_k_is_the_same_grains_in_either_dimension():
    """Eq. (10)'s default K follows the dimension (`default_k`): a tenth of the plane's for
    tetrahedra, so the same grains; an explicit K is taken as given."""
    from fractalcrush.history import DEFAULT_K, DEFAULT_K_3D, default_k

    assert default_k(2) == DEFAULT_K == 5e-4 and default_k(3) == DEFAULT_K_3D == 5e-5
    h = _history([[1, 0], [0, 1]], [6], grid=(1, 1, 1), stress=[2.0, 4.0])
    np.testing.assert_array_equal(h.void_ratio(), h.void_ratio(k=DEFAULT_K_3D))
    assert not np.array_equal(h.void_ratio(), h.void_ratio(k=DEFAULT_K))
    flat = _history([[1, 0]], [50], grid=(5, 5), dimension=2, stress=[2.0])
    np.testing.assert_array_equal(flat.void_ratio(), flat.void_ratio(k=DEFAULT_K))
