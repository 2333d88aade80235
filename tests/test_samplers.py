"""The class sampler against the paper's: same distribution of outcomes (a deterministic
two-sample test over fixed seeds), its own determinism and resumability, and a pin of the
paper sampler's history so that a speed-up that changes results fails."""

import hashlib
import math

import numpy as np
import pytest

from fractalcrush import Sample

ALPHA = 1e-3  # false-alarm rate of each two-sample test


def ks_two_sample(x, y):
    """Kolmogorov-Smirnov statistic and asymptotic p-value (Stephens' correction)."""
    x, y = np.sort(np.asarray(x, float)), np.sort(np.asarray(y, float))
    grid = np.concatenate([x, y])
    d = np.max(
        np.abs(
            np.searchsorted(x, grid, "right") / len(x) - np.searchsorted(y, grid, "right") / len(y)
        )
    )
    ne = len(x) * len(y) / (len(x) + len(y))
    lam = (math.sqrt(ne) + 0.12 + 0.11 / math.sqrt(ne)) * d
    p = 2 * sum((-1) ** (k - 1) * math.exp(-2 * (k * lam) ** 2) for k in range(1, 101))
    return d, min(max(p, 0.0), 1.0)


def test_ks_helper_detects_a_shift():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=300), rng.normal(size=300)
    assert ks_two_sample(a, b)[1] > 0.01
    assert ks_two_sample(a, b + 0.5)[1] < 1e-6


INCREMENTS = 170
SEEDS = 200


def outcomes(sampler, seed0):
    tri, dim = [], []
    for seed in range(seed0, seed0 + SEEDS):
        h = Sample(seed=seed, sampler=sampler).compress(increments=INCREMENTS)
        tri.append(h.n_triangles[-1])
        dim.append(h.fractal_dimension().dimension)
    return np.array(tri), np.array(dim)


@pytest.fixture(scope="module")
def both():
    # disjoint seed sets, so the two samples are independent
    return outcomes("paper", 0), outcomes("classes", 10_000)


def test_samplers_agree_in_distribution(both):
    """Triangles after 170 increments of the paper's scene (about 7,000) and the fractal
    dimension then, over 200 seeds per sampler: two-sample KS tests at level 1e-3 each. The
    seeds are fixed, so the verdict is deterministic."""
    (tri_p, dim_p), (tri_c, dim_c) = both
    for name, x, y in [("triangles", tri_p, tri_c), ("fractal dimension", dim_p, dim_c)]:
        d, p = ks_two_sample(x, y)
        assert p > ALPHA, f"{name}: KS D = {d:.3f}, p = {p:.2g}"
    # and the test has power: a 5 % shift in the triangle count is detected
    assert ks_two_sample(tri_p, 1.05 * tri_c)[1] < ALPHA


def test_class_sampler_is_deterministic_and_resumable(tmp_path):
    a = Sample(seed=8, sampler="classes")
    ha = a.compress(until_triangles=20000)
    b = Sample(seed=8, sampler="classes")
    b.compress(increments=90)
    b.save(tmp_path / "b")
    c = Sample.load(tmp_path / "b")
    assert c.sampler == "classes"
    hc = c.compress(until_triangles=20000)
    np.testing.assert_array_equal(ha.splits, hc.splits)
    np.testing.assert_array_equal(a.parents, c.parents)
    np.testing.assert_array_equal(a.coordination, c.coordination)


def test_class_sampler_after_manual_splits():
    s = Sample(seed=2, sampler="classes")
    for t in s.leaves()[:20]:
        s.split(int(t))  # before compressing: the class lists are rebuilt on the first pass
    h = s.compress(increments=120)
    assert s.coordination[s.leaves()].min() >= 3
    assert h.counts(-1).sum() == s.n_in_sample
    np.testing.assert_array_equal(h.counts(-1)[: len(s.counts_by_order())], s.counts_by_order())
    with pytest.raises(RuntimeError, match="out of step"):
        s.split(int(s.leaves()[0]))


def digest(h):
    m = hashlib.sha256()
    for a in (h.stress, h.n_triangles, h.passes, h.splits, h.hit_max_passes):
        m.update(np.ascontiguousarray(a).tobytes())
    return m.hexdigest()[:16]


def test_paper_sampler_history_is_pinned():
    """Seed 12345, the paper's scene, 200 increments. Pinned when the class sampler was added;
    a change here means the paper sampler's results changed."""
    h = Sample(seed=12345).compress(increments=200)
    assert (int(h.n_triangles[-1]), int(h.passes.sum())) == PINNED_COUNTS
    assert digest(h) == PINNED_DIGEST


PINNED_COUNTS = (36824, 351)
PINNED_DIGEST = "d3bb146aa225bced"
