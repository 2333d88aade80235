"""Grain strengths drawn once: thresholds, the exact event order, geometry after an
event-driven run, independence from the record grid, determinism, and how the paper-style
increments behave with the same thresholds."""

import numpy as np
import pytest
from test_sample import check_geometry
from test_store import assert_same

from fractalcrush import Sample


def test_thresholds_are_drawn_once_and_sigma_c_moves_only_with_c():
    s = Sample(seed=4, strength="quenched")
    s.compress(increments=100)
    leaves = s.leaves()
    before = {
        int(t): (s.threshold(int(t)), s.critical_stress(int(t)), s.coordination[t]) for t in leaves
    }
    s.compress(increments=20)
    coord = s.coordination
    moved = 0
    for t in s.leaves():
        t = int(t)
        if t not in before:
            continue
        x, sc, c = before[t]
        assert s.threshold(t) == x
        if coord[t] == c:
            assert s.critical_stress(t) == sc
        else:
            assert coord[t] > c and s.critical_stress(t) > sc
            moved += 1
    assert moved > 0
    # Every triangle ever created (not only the survivors, which are the strong ones) has an
    # Exp(1) threshold: mean 1, P(x* > 1) = 1/e; 2,000 of them, 4 sd bounds.
    s.compress(until_triangles=1100)
    xs = np.array([s.threshold(t) for t in range(s.n_elements - 2000, s.n_elements)])
    assert abs(xs.mean() - 1) < 4 / np.sqrt(2000)
    assert abs((xs > 1).mean() - np.exp(-1)) < 4 * np.sqrt(0.23 / 2000)


def test_events_follow_critical_stress_order():
    """The engine's event-driven run against a brute-force one that, at every step, splits
    the in-sample triangle of smallest σ_c: after 1,200 splits the two samples hold the
    same triangles (the same binary strings)."""
    n = 1200
    brute = Sample(seed=3, strength="quenched")
    last = 0.0
    for _ in range(n):
        leaves = brute.leaves()
        sc = np.array([brute.critical_stress(int(t)) for t in leaves])
        k = int(np.argmin(sc))
        last = max(last, sc[k])
        brute.split(int(leaves[k]))
    fast = Sample(seed=3, strength="quenched")
    h = fast.compress(until_triangles=50 + n, max_triangles=50 + n)
    assert h.stopped_by == "until_triangles" and fast.n_in_sample == 50 + n
    strings = sorted(brute.binary_string(int(t)) for t in brute.leaves())
    assert strings == sorted(fast.binary_string(int(t)) for t in fast.leaves())
    assert fast.event_stress == pytest.approx(last, rel=1e-14)
    assert h.stress[-1] == fast.event_stress  # the partial last row


def test_geometry_after_an_event_driven_run():
    s = Sample(grid=(6, 10), seed=1, strength="quenched")
    s.compress(until_triangles=3000)
    check_geometry(s)


def test_record_grid_does_not_change_the_simulation():
    a = Sample(seed=6, strength="quenched", factor=1.01)
    ha = a.compress(increments=250)
    n = int(ha.n_triangles[-1])
    b = Sample(seed=6, strength="quenched", factor=1.0007, snapshot_every=500)
    b.compress(until_triangles=n, max_triangles=n)
    assert b.n_in_sample == n
    np.testing.assert_array_equal(
        np.sort(a.size_orders[a.leaves()]), np.sort(b.size_orders[b.leaves()])
    )
    assert sorted(a.binary_string(int(t)) for t in a.leaves()) == sorted(
        b.binary_string(int(t)) for t in b.leaves()
    )


def test_event_order_does_not_depend_on_m():
    """ln σ_c is increasing in x* (C−2)^a 2^r for every m, so the events, and the sample after
    any number of them, are the same for any m (only their stresses differ)."""
    samples = []
    for m in (0.5, 5.0, 100.0):
        s = Sample(seed=2, m=m, strength="quenched")
        s.compress(until_triangles=4000, max_triangles=4000)
        samples.append(sorted(s.binary_string(int(t)) for t in s.leaves()))
    assert samples[0] == samples[1] == samples[2]


def test_quenched_runs_are_deterministic_and_resumable(tmp_path):
    for stepping in ("continuous", "increments"):
        a = Sample(seed=9, strength="quenched", stepping=stepping)
        a.compress(until_triangles=15000)
        b = Sample(seed=9, strength="quenched", stepping=stepping)
        b.compress(increments=60)
        b.save(tmp_path / stepping)
        c = Sample.load(tmp_path / stepping)
        assert (c.strength, c.stepping) == ("quenched", stepping)
        c.compress(until_triangles=15000)
        assert_same(a, c)


def test_a_sample_that_never_breaks_says_so():
    # σ_c = σ0 (x* (C−2)^a / (d/d0)²)^(1/m): with σ0 = 1e300 and m = 1000 only triangles with
    # x* < 1 break below the largest stress a run can reach; their children are stronger.
    for stepping in ("continuous", "increments"):
        s = Sample(strength="quenched", stepping=stepping, m=1000, sigma0=1e300)
        with pytest.raises(OverflowError, match="1e300"):
            s.compress(until_triangles=10_000)
        assert s.n_in_sample < 200
        assert s.history.n_triangles[-1] == s.n_in_sample  # the record is intact


def test_quenched_parameter_errors():
    with pytest.raises(ValueError, match="continuous"):
        Sample(stepping="continuous")
    with pytest.raises(ValueError, match="sampler"):
        Sample(strength="quenched", sampler="classes")
    with pytest.raises(ValueError, match="strength"):
        Sample(strength="annealed")
    with pytest.raises(ValueError, match="paper's strengths"):
        Sample().threshold(60)


def log_count_gap(h, ref, stresses):
    """max |Δ ln n| between two histories over the given stresses (interpolated in ln σ)."""
    a = np.interp(np.log(stresses), np.log(h.stress), np.log(h.n_triangles))
    b = np.interp(np.log(stresses), np.log(ref.stress), np.log(ref.n_triangles))
    return float(np.max(np.abs(a - b)))


def test_paper_style_increments_converge_but_not_to_the_events():
    """Seeds 0-4, the paper's scene up to σ = 6: with the same thresholds, the paper-style
    increments (all triangles past their threshold selected at the start of a pass, split at
    its end) settle as f → 1 — f = 1.001 and 1.0003 agree within 0.05 in ln n (measured: at
    most 0.031 over seeds 0-7) — but to a limit of their own, more than 0.2 in ln n above the
    event-driven count (measured: 0.26 to 1.17, a factor 1.3 to 3.2 in triangles). A cascade at one
    stress is resolved in synchronous rounds, and a triangle that a neighbour's split would
    have protected breaks in the same round; no stress step undoes that. docs/model.md
    gives the figures."""
    stresses = np.exp(np.linspace(0.0, np.log(5.9), 40))
    for seed in range(5):
        ev = Sample(seed=seed, strength="quenched").compress(until_stress=6.0)
        runs = {
            f: Sample(seed=seed, strength="quenched", stepping="increments", factor=f).compress(
                until_stress=6.0
            )
            for f in (1.01, 1.001, 1.0003)
        }
        assert log_count_gap(runs[1.001], runs[1.0003], stresses) < 0.05
        assert log_count_gap(runs[1.01], runs[1.0003], stresses) > log_count_gap(
            runs[1.001], runs[1.0003], stresses
        )
        assert log_count_gap(runs[1.0003], ev, stresses) > 0.2
