"""The compression: eq. (1), the paper's passes, stress stepping, determinism, and the
quantities derived from the history."""

import math
import warnings

import mpmath
import numpy as np
import pytest
from test_sample import check_geometry

import fractalcrush as fc
from fractalcrush import History, Sample

mpmath.mp.dps = 50


def test_initial_stress_is_the_papers():
    assert Sample(m=5).initial_stress() == pytest.approx(0.458228, abs=5e-7)
    s = Sample(m=5)
    assert s.survival_probability(0, 3, s.initial_stress()) == pytest.approx(0.98, rel=1e-14)
    s = Sample(m=2.5, sigma0=3.0, initial_survival=0.5)
    assert s.initial_stress() == pytest.approx(3.0 * math.log(2) ** (1 / 2.5), rel=1e-14)


def reference(r, c, sigma, m, a, sigma0=1.0):
    """ln Ps and 1 − Ps of eq. (1) in 50-digit arithmetic."""
    x = mpmath.mpf(2) ** (-r) * (mpmath.mpf(sigma) / sigma0) ** m / mpmath.mpf(c - 2) ** a
    # beyond x = 800, 1 − Ps = 1 − e^-800 is 1 to every double digit (and mpmath is slow)
    return -x, (-mpmath.expm1(-x) if x < 800 else mpmath.mpf(1))


@pytest.mark.parametrize("m", [1e-3, 0.5, 5.0, 1000.0])
@pytest.mark.parametrize("a", [0.0, 4.0, 100.0])
@pytest.mark.parametrize("sigma", [1e-300, 1e-5, 0.458228, 1.0, 7.0, 1e300])
@pytest.mark.parametrize("r,c", [(0, 3), (1, 4), (40, 17), (1000, 3), (65000, 2**32 - 1)])
def test_eq1_against_high_precision(m, a, sigma, r, c):
    s = Sample(m=m, a=a)
    log_ps = s.log_survival_probability(r, c, sigma)
    q = s.fracture_probability(r, c, sigma)
    ref_log, ref_q = reference(r, c, sigma, m, a)
    assert not math.isnan(log_ps) and not math.isnan(q)
    assert 0.0 <= q <= 1.0
    if ref_log < -1e308:  # Ps underflows: ln Ps overflows to -inf, 1 - Ps is exactly 1
        assert log_ps == -math.inf and q == 1.0
    else:
        # relative accuracy of 1e-12 wherever the value is a normal double
        assert log_ps == pytest.approx(float(ref_log), rel=1e-12, abs=1e-300)
        if ref_q > 1e-300:
            assert q == pytest.approx(float(ref_q), rel=1e-12)
        else:
            assert q < 1e-290
    assert math.isfinite(s.survival_probability(r, c, sigma))


def test_eq1_parameter_errors():
    s = Sample()
    with pytest.raises(ValueError, match="stress"):
        s.fracture_probability(0, 3, 0.0)
    with pytest.raises(ValueError, match="stress"):
        s.fracture_probability(0, 3, float("inf"))
    with pytest.raises(ValueError, match="c must be"):
        s.fracture_probability(0, 2, 1.0)


def test_pass_selects_with_the_survival_probability():
    """One pass over 8,192 initial triangles (r = 0, C = 3) at a stress where 1 − Ps = 0.1:
    the number fractured is Binomial(8192, 0.1) (mean 819.2, sd 27.2) for each of 40 seeds, so
    their total is Binomial(327,680, 0.1): sd 171.7. Tolerance 4 sd (false alarm 6e-5); the
    seeds are fixed, so the test is deterministic."""
    q = 0.1
    total = 0
    for seed in range(40):
        s = Sample(grid=(64, 64), m=5.0, a=4.0, seed=seed)
        sigma = (-math.log1p(-q)) ** (1 / 5.0)
        assert s.fracture_probability(0, 3, sigma) == pytest.approx(q, rel=1e-14)
        cand, splits, fractured, capped = s.fracture_pass(sigma)
        assert cand == 8192 and not capped and splits[0] == fractured
        total += fractured
    n = 40 * 8192
    assert abs(total - n * q) < 4 * math.sqrt(n * q * (1 - q))


def test_pass_at_certain_fracture_splits_everything_and_at_tiny_stress_nothing():
    s = Sample(grid=(6, 10), m=5, a=0)
    cand, splits, fractured, _ = s.fracture_pass(1e200)
    assert fractured == cand == 120 and s.n_in_sample == 240
    s = Sample(grid=(6, 10), m=5, a=0)
    assert s.fracture_pass(1e-200).fractured == 0


def test_compress_is_deterministic_and_resumable_in_pieces():
    a = Sample(seed=3)
    ha = a.compress(until_triangles=8000)
    b = Sample(seed=3)
    b.compress(increments=40)
    b.compress(increments=17)
    hb = b.compress(until_triangles=8000)
    assert len(ha) == len(hb)
    for name in ("stress", "n_triangles", "passes", "splits"):
        np.testing.assert_array_equal(getattr(ha, name), getattr(hb, name))
    np.testing.assert_array_equal(a.coordination, b.coordination)
    np.testing.assert_array_equal(a.parents, b.parents)
    c = Sample(seed=4)
    hc = c.compress(until_triangles=8000)
    assert not np.array_equal(hc.n_triangles[: len(ha)], ha.n_triangles[: len(hc)])


def test_stress_steps_by_the_factor():
    s = Sample(m=5, factor=1.01)
    h = s.compress(increments=60)
    assert h.stress[0] == s.initial_stress()
    np.testing.assert_allclose(h.stress[1:] / h.stress[:-1], 1.01, rtol=1e-14)
    h = s.compress(until_stress=h.stress[-1] * 1.05)
    assert h.stress[-1] <= h.stress[59] * 1.05 and h.stress[-1] * 1.01 > h.stress[59] * 1.05
    assert h.stopped_by == "until_stress"


def test_history_counts_agree_with_the_engine():
    s = Sample(seed=1)
    h = s.compress(until_triangles=20000)
    counts = s.counts_by_order()
    np.testing.assert_array_equal(h.counts(-1)[: len(counts)], counts)
    assert h.counts(-1)[len(counts) :].sum() == 0
    assert h.counts(-1).sum() == h.n_triangles[-1] == s.n_in_sample
    assert np.all(h.counts() >= 0)
    # every increment: the rule "passes until fewer than 2 % fracture"
    assert not h.hit_max_passes.any()
    assert np.all(h.passes >= 1)


def test_coordination_equals_geometry_after_compression():
    s = Sample(grid=(5, 5), seed=2)
    s.compress(until_triangles=2500)
    assert s.coordination[s.leaves()].min() >= 3
    check_geometry(s)


def test_tolerance_zero_runs_until_a_pass_without_fracture_or_the_cap():
    # Where nothing can break (Ps = 1 − 1e-12 for the largest), one pass without fracture ends
    # the increment at once...
    s = Sample(tolerance=0.0, max_passes=1000, initial_survival=1 - 1e-12)
    h = s.compress(increments=3)
    assert h.passes.tolist() == [1, 1, 1] and h.splits.sum() == 0
    # ... while in the paper's scene small C = 3 triangles keep breaking: passes run to the cap,
    # and the increments that reached it are flagged.
    s = Sample(grid=(3, 3), tolerance=0.0, max_passes=3)
    h = s.compress(increments=30)
    assert h.hit_max_passes.any()
    assert np.all(h.passes[h.hit_max_passes] == 3) and np.all(h.passes <= 3)


def test_memory_cap_leaves_the_sample_intact():
    s = Sample(seed=0)
    with pytest.warns(fc.CapacityWarning, match="memory cap"):
        h = s.compress(until_triangles=10**6, max_triangles=5000)
    assert h.stopped_by == "max_triangles"
    assert s.n_in_sample <= 5000
    assert h.n_triangles[-1] == s.n_in_sample
    np.testing.assert_array_equal(h.counts(-1)[: len(s.counts_by_order())], s.counts_by_order())


def test_fracture_pass_only_before_compress():
    s = Sample(seed=1)
    s.fracture_pass(0.6)
    h = s.compress(increments=5)  # the history starts from the sample as fracture_pass left it
    assert h.counts(-1).sum() == s.n_in_sample
    with pytest.raises(RuntimeError, match="out of step"):
        s.fracture_pass(0.6)


def test_compress_argument_errors():
    s = Sample()
    # (every rule named, the void ratio's too: it is the engine's, as the others)
    rules = "until_triangles, until_stress, increments or until_void_ratio"
    with pytest.raises(ValueError, match=rules):
        s.compress()
    with pytest.raises(ValueError, match="until_stress"):
        s.compress(until_stress=-1.0)
    with pytest.raises(ValueError, match="increments"):
        s.compress(increments=-1)


# -- derived quantities on hand-made histories ----------------------------------------------


def handmade(splits, stress, initial=(50,), d0=0.2):
    splits = np.atleast_2d(np.asarray(splits, dtype=np.int64))
    n = len(stress)
    init = np.asarray(initial, dtype=np.int64)
    hist = History(
        stress=np.asarray(stress, float),
        n_triangles=np.zeros(n, np.int64),
        passes=np.ones(n, np.int64),
        splits=splits,
        hit_max_passes=np.zeros(n, bool),
        initial_counts=init,
        d0=d0,
    )
    return hist


def test_counts_and_distributions_of_a_handmade_history():
    # 50 triangles of order 0; increment 1 splits 10 of them; increment 2 splits 4 of order 1.
    h = handmade([[10, 0], [0, 4]], [1.0, 2.0])
    np.testing.assert_array_equal(h.counts(0)[:3], [40, 20, 0])
    np.testing.assert_array_equal(h.counts(1)[:3], [40, 16, 8])
    d, p = h.percent_larger_by_number(1)
    np.testing.assert_allclose(p[:3], [100 * 40 / 64, 100 * 56 / 64, 100.0])
    # masses ∝ d²: 40 · 1, 16 · 1/2, 8 · 1/4 (in units of d0²), total 50
    d, pm = h.percent_smaller_by_mass(1)
    np.testing.assert_allclose(pm[:3], [100.0, 100 * 10 / 50, 100 * 2 / 50])
    np.testing.assert_allclose(d[:3], 0.2 * np.array([1, 2**-0.5, 0.5]))
    # void ratio, eq. (10): e ← e − (K/σ) Σ B_r d_r/d0
    e = h.void_ratio(k=0.01, e0=0.7)
    np.testing.assert_allclose(e, [0.7 - 0.01 * 10 / 1.0, 0.7 - 0.1 - 0.01 * 4 * 2**-0.5 / 2.0])


def test_d10_d60_interpolate_in_log_d():
    # after increment 1: 20 % of the mass is at order 1 (10 of 50 d0² units), the rest at 0
    h = handmade([[10, 0], [0, 4]], [1.0, 2.0])
    # increment 0: finest class (order 1) holds 20 % >= 10 %, so d10 = d1
    assert h.dxx(10.0, 0) == pytest.approx(0.2 * 2**-0.5)
    # d60 between d1 (20 %) and d0 (100 %): t = (60 − 20) / 80 in log d
    expect = math.exp(math.log(0.2 * 2**-0.5) + 0.5 * (math.log(0.2) - math.log(0.2 * 2**-0.5)))
    assert h.dxx(60.0, 0) == pytest.approx(expect)
    uc = h.uniformity_coefficient()
    assert uc[0] == pytest.approx(expect / (0.2 * 2**-0.5))
    # uniform sample: U_c = 1
    assert handmade([[0]], [1.0]).uniformity_coefficient()[0] == 1.0


def test_fractal_dimension_of_an_exact_power_law():
    # N(>= d_r) = 2^(D r / 2) ⇔ N ∝ d^(−D) with d_r = d0 2^(−r/2); choose D = 1.5, r = 0..8
    D = 1.5
    cum = np.round(2.0 ** (D * np.arange(0, 9) / 2) * 64).astype(np.int64)
    counts = np.diff(np.concatenate([[0], cum]))
    h = handmade(np.zeros((1, 9), np.int64), [1.0], initial=counts)
    fit = h.fractal_dimension(fit=(0, 8))
    assert fit.dimension == pytest.approx(D, abs=2e-3)
    assert (fit.r_min, fit.r_max, fit.points) == (0, 8, 9) and fit.r2 > 0.9999
    assert "D = 1.50" in str(fit) and "0..8" in str(fit)
    with pytest.raises(ValueError, match="fit"):
        h.fractal_dimension(fit=(5, 5))


def test_void_ratio_recomputed_for_any_k_without_rerunning():
    s = Sample(seed=5)
    h = s.compress(until_triangles=5000)
    e1 = h.void_ratio(k=1e-3)
    with pytest.warns(fc.ModelWarning, match="below 0"):  # twice the fall from 0.9 ends < 0
        e2 = h.void_ratio(k=2e-3, e0=0.9)
    np.testing.assert_allclose(0.9 - e2, 2 * (0.7 - e1), rtol=1e-12)
    assert np.all(np.diff(e1) <= 0)


# -- the discussion's qualitative claims (fixed seeds) --------------------------------------


def test_without_coordination_effect_the_largest_break_first():
    """a = 0: size alone decides, so the initial triangles go first and the sample tends to a
    uniform fine array (U_c stays small, below 2.5, as the distribution moves down as a block)."""
    for seed in range(3):
        s = Sample(a=0.0, seed=seed)
        h = s.compress(until_triangles=20000)
        counts = h.counts(-1)
        assert counts[0] == 0 and counts[1] == 0  # no large triangle left
        assert h.uniformity_coefficient()[-1] < 2.5


def test_with_coordination_effect_the_largest_survive():
    """a = 4: the largest triangles survive among many neighbours, and the spread of sizes
    (U_c) grows."""
    for seed in range(3):
        s = Sample(a=4.0, seed=seed)
        h = s.compress(until_triangles=60000)
        counts = h.counts(-1)
        assert counts[0] > 0  # some initial triangles intact
        survivors = np.nonzero(s.size_orders[s.leaves()] == 0)[0]
        big = s.leaves()[survivors]
        assert s.coordination[big].mean() > 2 * s.coordination[s.leaves()].mean()
        uc = h.uniformity_coefficient()
        assert uc[-1] > 8


def test_void_ratio_falls_faster_as_crushing_spreads():
    """The paper's scene to 130,000 triangles, 4 seeds: the fall of e per increment (per unit
    of log stress) over the last quarter exceeds that over the first quarter. The measured
    ratio is about 1.15-1.3, not large: eq. (10) weights each split by d_r / σ, so the many
    small late splits count little. Threshold 1.05."""
    early, late = [], []
    for seed in range(4):
        h = Sample(seed=seed).compress(until_triangles=130_000)
        de = -np.diff(np.concatenate([[0.7], h.void_ratio()]))
        q = len(de) // 4
        early.append(de[:q].mean())
        late.append(de[-q:].mean())
    assert np.mean(late) > 1.05 * np.mean(early)


def test_no_triangle_has_coordination_below_three():
    for a in (0.0, 4.0, 40.0):
        s = Sample(a=a, seed=11)
        s.compress(until_triangles=5000)
        assert s.coordination[s.leaves()].min() >= 3


def test_saturated_breakage_stops_at_the_memory_cap():
    """m = 1000: one step of 1.01 raises (σ/σ0)^m by 1.01^1000 ≈ 2·10^4, and every triangle
    down to size order 8 then breaks in every pass. The run stops at the cap, intact, with a
    clear warning, rather than growing without bound."""
    for strength in ("paper", "quenched"):
        s = Sample(m=1000.0, a=4.0, strength=strength)
        with pytest.warns(fc.CapacityWarning, match="memory cap"):
            h = s.compress(until_triangles=10**7, max_triangles=20_000)
        assert h.stopped_by == "max_triangles"
        assert s.n_in_sample <= 20_000
        # so much new surface at once that eq. (10) may pass its end: finite all the same
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", fc.ModelWarning)
            e = h.void_ratio()
        assert np.all(np.isfinite(h.stress)) and np.all(np.isfinite(e))
        assert h.counts(-1).sum() == s.n_in_sample == h.n_triangles[-1]
        # with a larger cap the interrupted increment resumes at its stress
        if strength == "paper":
            h = s.compress(increments=1, max_triangles=5_000_000)
        else:  # events stop exactly at a count
            h = s.compress(until_triangles=40_000, max_triangles=40_000)
            assert s.n_in_sample == 40_000
        assert h.counts(-1).sum() == s.n_in_sample == h.n_triangles[-1]
        assert np.all(np.diff(h.stress) >= 0)


# -- the arguments of compress, and its callback -----------------------------------------------
@pytest.mark.parametrize(
    "kwargs, said",
    [
        ({"until_void_ratio": float("nan")}, "until_void_ratio must be a finite number"),
        ({"until_void_ratio": -math.inf}, "until_void_ratio must be a finite number"),
        ({"until_void_ratio": math.inf}, "until_void_ratio must be a finite number"),
        ({"until_void_ratio": 0.0, "k": 0.0}, r"k \(K of eq. \(10\)\) must be a finite number > 0"),
        ({"increments": 1, "k": float("nan")}, r"k \(K of eq. \(10\)\) must be"),
        ({"until_void_ratio": 0.0, "k": -1e-3}, r"k \(K of eq. \(10\)\) must be"),
        ({"until_void_ratio": 0.0, "k": math.inf}, r"k \(K of eq. \(10\)\) must be"),
        ({"until_void_ratio": 0.0, "e0": float("nan")}, "e0 must be a finite number"),
        ({"increments": 1, "e0": -math.inf}, "e0 must be a finite number"),
        ({"increments": 1, "e0": -0.1}, r"e0 must be a finite number >= 0 \(a void ratio\)"),
        ({"until_stress": float("nan")}, r"until_stress must be a finite number in \[1e-300"),
        ({"until_stress": math.inf}, r"until_stress must be a finite number in \[1e-300"),
        ({"until_stress": -1.0}, r"until_stress must be a finite number in \[1e-300"),
        ({"until_triangles": -5}, r"until_triangles must be an integer in \[1, "),
        ({"until_triangles": 0}, r"until_triangles must be an integer in \[1, "),
        ({"increments": -1}, r"increments must be an integer in \[0, "),
        ({"increments": 1, "max_triangles": -1}, r"max_triangles must be an integer in \[1, "),
        ({"increments": 1, "max_triangles": 0}, r"max_triangles must be an integer in \[1, "),
    ],
)
def test_compress_arguments_out_of_range_are_refused_before_anything_runs(kwargs, said):
    """The issue's `until_void_ratio=nan`, `-inf` and `k=0` ran to the memory cap. Every float
    argument NaN or infinite, and every count negative, is a ValueError naming the parameter
    and its range, raised before the record starts or any random number is drawn."""
    s = Sample(seed=1)
    before = s._engine.state_scalars()
    with pytest.raises(ValueError, match=said):
        # (a small cap: where the argument was taken, the run ended there, not at 10^7)
        s.compress(**{"max_triangles": 5000, **kwargs})
    assert s._engine.state_scalars() == before and s.n_increments == 0


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"until_triangles": True}, "until_triangles"),
        ({"increments": np.bool_(True)}, "increments"),
        ({"increments": 1, "max_triangles": False}, "max_triangles"),
        ({"increments": 1.0}, "increments"),
        ({"until_void_ratio": True}, "until_void_ratio"),
        ({"increments": 1, "k": True}, "k"),
        ({"increments": 1, "progress": "no"}, "progress"),
        ({"increments": 1, "callback": 5}, "callback"),
    ],
)
def test_compress_arguments_of_the_wrong_type_are_type_errors(kwargs, name):
    """A bool is not a count, nor a string a flag: TypeErrors naming the parameter (as every
    parameter of the package), before anything runs."""
    s = Sample(seed=1)
    with pytest.raises(TypeError, match=name):
        s.compress(**kwargs)
    assert s._engine.state_scalars()["record"] is False


@pytest.mark.parametrize(
    "rule",
    [
        {"increments": 7},
        {"until_triangles": 400},
        {"until_stress": 0.5},
        {"until_void_ratio": 0.69},
    ],
)
def test_the_callback_is_called_after_every_increment_the_last_included(rule):
    """The issue: the callback was not called after the increment that ended the call."""
    s = Sample(seed=3)
    seen = []
    h = s.compress(**rule, callback=lambda sample: seen.append(sample.n_increments))
    assert len(h) > 1
    assert seen == list(range(1, len(h) + 1))
    assert h.stopped_by == next(iter(rule))
    # and a second call's callbacks continue the count
    s.compress(increments=2, callback=lambda sample: seen.append(sample.n_increments))
    assert seen[-2:] == [len(h) + 1, len(h) + 2]


# -- the void ratio is intensive ---------------------------------------------------------------
def _per_grid_area(h: History, k: float = 5e-4, e0: float = 0.7) -> np.ndarray:
    """Eq. (10) as it was: new surface per unit area of the grid, whatever the grains in it
    (summed over the size orders in order, as `History.void_ratio` sums it)."""
    surface = sum(h.splits[:, r] * d for r, d in enumerate(h.sizes / h.d0))
    return e0 - np.cumsum(k * surface / h.stress)


def test_the_void_ratio_of_the_papers_scene_is_eq10_exactly():
    """The paper's scene (5 × 5, unit area, so its volume of solids is 1 in eq. (8)): the
    void ratio is eq. (10) itself, to the bit, for any K."""
    h = Sample(seed=7).compress(until_triangles=5000)
    assert h.solid_volume == 1.0
    for k in (5e-4, 2e-3):
        np.testing.assert_array_equal(h._void_ratio(k, 0.7), _per_grid_area(h, k))


@pytest.mark.parametrize("voids", [0, 2])
def test_boxes_of_the_same_crushing_per_grain_have_the_same_void_ratio(voids):
    """Eq. (8) counts new surface per volume of solids: a record whose every increment splits
    as many triangles per initial square, at the same stresses, gives the same void ratio in
    a box of any size and shape (here the splits of a real 5 × 5 run, once for every 5
    squares of each box), and with voids the same fraction of void gives the same explicit
    part. Exact but for rounding. (Per unit area of the grid, a 20 × 20 box fell 16 times as
    far as a 5 × 5 one.)"""
    base = Sample(seed=0).compress(until_triangles=2000)
    curves = {}
    for i, j in ((5, 5), (10, 10), (20, 20), (6, 10)):
        f = voids / 50  # (of a 5 × 5 grid's 50 triangles: the same fraction in every box)
        h = History(
            stress=base.stress,
            n_triangles=base.n_triangles,
            passes=base.passes,
            splits=base.splits * (i * j // 5),
            hit_max_passes=base.hit_max_passes,
            initial_counts=base.initial_counts * i * j,
            d0=1 / math.sqrt(i * j),
            void_area=f,
        )
        assert h.solid_volume == pytest.approx(i * j * (1 - f) / 25, rel=1e-15)
        curves[i, j] = h.void_ratio(k=1e-4, initial=True)
        assert curves[i, j][0] == pytest.approx(0.7 + f / (1 - f), rel=1e-15)
    for box, e in curves.items():
        np.testing.assert_allclose(e, curves[5, 5], rtol=1e-12, atol=1e-14, err_msg=str(box))
    assert curves[5, 5][-1] < 0.6  # (a curve that falls: there is something to compare)


def test_the_same_grains_give_the_same_void_ratio_in_any_box():
    """The issue: the same grains in a 10 × 10 box ended at e = −1.018 where a 5 × 5 box ended
    at 0.280. Now real runs of 5 × 5, 10 × 10, 20 × 20 and 6 × 10 boxes, the paper's grains
    (m = 5, a = 4) to the same stress σ = 2 σ0 (149 increments; 6,000 to 90,000 triangles),
    seeds 0-3, give the same e(σ): each box's mean curve lies within 0.02 of the 20 × 20
    box's at every increment (measured: 0.006), the 5 × 5 box's within 0.035 (measured:
    0.022). The 5 × 5 box is no noise: its walls crush it 12 % more per grain at the same
    stress (126 fragments per initial triangle against 112), an effect of the walls on a
    box that small, not of eq. (10); the seeds' spread of the mean is 0.004 there and 0.003
    or less elsewhere. Per unit area of the grid the curves ended 0.37 to 3.7 apart."""
    curves, old = {}, {}
    boxes = ((5, 5), (10, 10), (20, 20), (6, 10))
    for box in boxes:
        samples = [Sample(grid=box, seed=s, sampler="classes") for s in range(4)]
        hs = [s.compress(until_stress=2.0) for s in samples]
        assert {len(h) for h in hs} == {149}  # the same stress grid in every box
        curves[box] = np.mean([h.void_ratio() for h in hs], axis=0)
        old[box] = np.mean([_per_grid_area(h) for h in hs], axis=0)
    ref = curves[20, 20]
    for box in ((10, 10), (6, 10)):
        assert np.abs(curves[box] - ref).max() < 0.02, box
    assert np.abs(curves[5, 5] - ref).max() < 0.035
    # the tolerance tells the two counts apart by far
    for box in ((5, 5), (10, 10), (6, 10)):
        assert np.abs(old[box] - old[20, 20]).max() > 0.3, box


# -- the void-ratio rule is the engine's, on History's curve -----------------------------------
@pytest.mark.parametrize(
    "params",
    [
        {"seed": 5},
        {"seed": 6, "grid": (6, 10), "voids": [3, 40], "sampler": "classes"},
        {"seed": 7, "strength": "quenched"},
        {"seed": 8, "grid": (2, 2, 2)},
    ],
)
def test_until_void_ratio_stops_where_the_history_curve_crosses(params):
    """The engine computes eq. (10) as `History.void_ratio` does, in the same order: a target
    equal to a value of the curve (a tie, where one rounding apart would stop an increment
    later) stops at exactly that increment, and one between two values after the second;
    a run in pieces stops where one call does."""
    k = 2e-3 if len(params.get("grid", ())) < 3 else 1e-4  # (e stays above 0)
    h = Sample(**params).compress(increments=60)
    e = h.void_ratio(k=k)
    assert np.all(np.diff(e) <= 0) and e[-1] < e[0]  # (a curve that falls)
    for j in (3, 17, 41):
        for target in (e[j], np.nextafter(e[j], -1.0)):
            first = int(np.argmax(e <= target))  # (the first increment at or below it)
            assert first <= j if target == e[j] else first > j
            got = Sample(**params).compress(until_void_ratio=target, k=k)
            assert got.stopped_by == "until_void_ratio"
            assert len(got) == first + 1, (j, target)
            np.testing.assert_array_equal(got.void_ratio(k=k), e[: first + 1])
    # in pieces: five increments, then the rule
    s = Sample(**params)
    s.compress(increments=5)
    # (or at once, if the five reached it)
    expected = max(5, int(np.argmax(e <= e[17])) + 1)
    assert len(s.compress(until_void_ratio=e[17], k=k)) == expected


def test_until_void_ratio_already_met_stops_before_any_increment():
    s = Sample(seed=1)
    h = s.compress(until_void_ratio=0.7, e0=0.7)
    assert len(h) == 0 and h.stopped_by == "until_void_ratio"
