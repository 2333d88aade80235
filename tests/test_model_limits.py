"""Derived quantities that say when they mean nothing: the fractal fit's flag and reason, and
the `ModelWarning` of eq. (10) driven below a void ratio of 0."""

import math
import warnings

import numpy as np
import pytest
from test_compression import handmade

import fractalcrush as fc
from fractalcrush import Sample
from fractalcrush.history import FRACTAL_MAX_DIMENSION, FRACTAL_MIN_ORDERS, FRACTAL_MIN_R2


def power_law(dimension, orders):
    """A history whose only state is N(≥ d_r) = 64 · 2^(D r / 2), r = 0 … orders − 1."""
    cum = np.round(2.0 ** (dimension * np.arange(orders) / 2) * 64).astype(np.int64)
    counts = np.diff(np.concatenate([[0], cum]))
    return handmade(np.zeros((1, orders), np.int64), [1.0], initial=counts)


def test_thresholds_are_the_stated_ones():
    # docs/model.md states these; a change of one must change the text there too
    assert (FRACTAL_MAX_DIMENSION, FRACTAL_MIN_R2, FRACTAL_MIN_ORDERS) == (2.0, 0.97, 5)


def test_an_exact_power_law_in_the_plane_is_fractal():
    fit = power_law(1.5, 9).fractal_dimension(fit=(0, 8))
    assert fit.is_fractal and fit.reason == ""
    assert fit.dimension == pytest.approx(1.5, abs=2e-3) and fit.populated == 9
    assert str(fit).startswith("D = 1.50")


def test_a_power_law_steeper_than_the_plane_allows_is_not():
    fit = power_law(2.5, 9).fractal_dimension(fit=(0, 8))
    assert fit.r2 > 0.9999  # a perfect line, and still no fractal of the plane
    assert not fit.is_fractal
    assert "outside (0, 2]" in fit.reason and "R²" not in fit.reason
    assert str(fit).startswith("no fractal range (the slope gives D = 2.5")


def test_two_points_are_not_a_fractal_range():
    """The issue's `fit=(0, 1)`: a line through two points has R² = 1 and means nothing."""
    h = Sample(seed=0).compress(until_triangles=4000)
    fit = h.fractal_dimension(fit=(0, 1))
    assert fit.r2 == 1.0 and fit.points == 2
    assert not fit.is_fractal
    assert fit.reason == f"2 size orders hold triangles in the fit, fewer than {FRACTAL_MIN_ORDERS}"
    # and the default fit of the same sample is one
    assert h.fractal_dimension().is_fractal


def test_a_fit_outside_the_populated_orders_is_an_error_naming_them():
    """The issue's `fit=(0, 99)`, once clipped without a word."""
    h = Sample(seed=0).compress(until_triangles=4000)
    present = np.nonzero(h.counts(-1))[0]
    lo, hi = int(present[0]), int(present[-1])
    assert lo == 0
    with pytest.raises(ValueError, match=rf"populated size orders {lo}\.\.{hi}\b"):
        h.fractal_dimension(fit=(0, 99))
    # a = 0 empties the largest orders: a range starting at 0 reaches outside them
    h0 = Sample(a=0.0, seed=0).compress(until_triangles=20000)
    lo0 = int(np.nonzero(h0.counts(-1))[0][0])
    assert lo0 > 0
    with pytest.raises(ValueError, match=rf"populated size orders {lo0}\.\."):
        h0.fractal_dimension(fit=(0, lo0 + 5))
    fit = h0.fractal_dimension(fit=(lo0, hi))
    assert fit.r_max <= hi
    with pytest.raises(TypeError, match="fit"):
        h.fractal_dimension(fit=(0,))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_without_coordination_effect_there_is_no_fractal(seed):
    """The issue's first case: a = 0 to 20,000 triangles gave D = 4.87–5.27 with no warning.
    It is a uniform fine array, not a fractal: D is above 2 and the cumulative count is
    curved (R² 0.82–0.85 measured, far below the threshold)."""
    h = Sample(a=0.0, seed=seed).compress(until_triangles=20000)
    fit = h.fractal_dimension()
    assert not fit.is_fractal
    assert "outside (0, 2]" in fit.reason and f"below {FRACTAL_MIN_R2:g}" in fit.reason
    assert str(fit).startswith("no fractal range (")


@pytest.mark.parametrize("seed", range(5))
def test_the_papers_scene_is_fractal(seed):
    """The paper's scene at 4000 triangles: R² ≥ 0.9946 and 9–10 orders over 20 seeds
    measured, so the thresholds leave a wide margin on the case the paper reports."""
    fit = Sample(seed=seed).compress(until_triangles=4000).fractal_dimension()
    assert fit.is_fractal, fit.reason
    assert fit.r2 > FRACTAL_MIN_R2 + 0.02 and fit.populated >= FRACTAL_MIN_ORDERS + 3


def test_an_empty_history_has_the_initial_sample_and_no_fractal():
    """The issue's `compress(until_stress=0.1)`: an empty History whose fit raised
    `IndexError: increment -1 out of range`. Increment -1 of an empty history is now the
    initial sample: one size order, so no line and no dimension."""
    s = Sample(seed=0)
    h = s.history
    assert len(h) == 0
    np.testing.assert_array_equal(h.counts(-1)[:2], [50, 0])
    fit = h.fractal_dimension()
    assert not fit.is_fractal and math.isnan(fit.dimension) and math.isnan(fit.r2)
    assert fit.reason.startswith("1 size order holds triangles")
    with pytest.raises(IndexError):
        h.counts(0)


def test_fit_fields_are_frozen():
    fit = power_law(1.5, 9).fractal_dimension(fit=(0, 8))
    with pytest.raises(AttributeError):
        fit.is_fractal = False  # type: ignore[misc]


# -- eq. (10) at its end -----------------------------------------------------------------------
def test_model_warning_is_a_user_warning_exported_by_the_package():
    assert issubclass(fc.ModelWarning, UserWarning)
    assert "ModelWarning" in fc.__all__


def test_void_ratio_below_zero_warns_with_the_stress():
    """The issue's `h.void_ratio(k=1.0)` returned −395 without a word."""
    h = Sample(seed=0).compress(until_triangles=4000)
    e = h._void_ratio(1.0, 0.7)
    first = int(np.flatnonzero(e < 0)[0])
    assert h.void_ratio_exhausted(k=1.0) == first
    with pytest.warns(fc.ModelWarning) as caught:
        values = h.void_ratio(k=1.0)
    assert len(caught) == 1
    text = str(caught[0].message)
    assert f"increment {first + 1}, stress {h.stress[first]:.6g}" in text
    np.testing.assert_array_equal(values, e)  # the numbers are still returned
    # with the default K this scene never gets there, and nothing warns (warnings are errors)
    assert h.void_ratio_exhausted() is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert h.void_ratio()[-1] > 0


def test_void_ratio_with_the_initial_state_first():
    h = Sample(seed=0).compress(until_triangles=2000)
    e = h.void_ratio(initial=True)
    assert len(e) == len(h) + 1 and e[0] == 0.7
    np.testing.assert_array_equal(e[1:], h.void_ratio())
    uc = h.uniformity_coefficient(initial=True)
    assert uc[0] == 1.0 and len(uc) == len(h) + 1
    np.testing.assert_array_equal(uc[1:], h.uniformity_coefficient())
    assert h.d10_ratio(initial=True)[0] == 1.0


@pytest.mark.parametrize("bad", ["1", True, None])
def test_void_ratio_parameters_are_real_numbers(bad):
    h = Sample(seed=0).compress(until_triangles=500)
    if bad is not None:  # k=None is the dimension's default K (`history.default_k`)
        with pytest.raises(TypeError, match="real number"):
            h.void_ratio(k=bad)
    with pytest.raises(TypeError, match="real number"):
        h.void_ratio(e0=bad)
    assert h.void_ratio(k=np.float32(1e-4), e0=np.int64(1))[0] < 1
    np.testing.assert_array_equal(h.void_ratio(k=None), h.void_ratio(k=5e-4))


@pytest.mark.parametrize("e0", [-0.1, -math.inf, math.nan, math.inf])
def test_void_ratio_refuses_an_initial_void_ratio_below_zero_or_not_finite(e0):
    h = Sample(seed=0).compress(until_triangles=500)
    with pytest.raises(ValueError, match=r"e0 must be a finite number >= 0 \(a void ratio\)"):
        h.void_ratio(e0=e0)
    with pytest.warns(fc.ModelWarning, match="below 0"):  # e0 = 0 is allowed, and warned of
        assert h.void_ratio(e0=0.0)[0] < 0
