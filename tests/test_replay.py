"""`Sample.at_increment` and `Sample.replay`: the sample after increment k brought back from the
split sequence, equal in every saved array and scalar to a run stopped after k increments, and
continuing bit for bit as the original did. Fixed seeds throughout; every comparison exact."""

from __future__ import annotations

import numpy as np
import pytest

import fractalcrush as fc
from fractalcrush import Sample, _store

ARRAYS = (
    "parents",
    "children0",
    "children1",
    "digits",
    "flags",
    "coordination",
    "material",
    "size_orders",
)

MELANGE = np.r_[np.full(25, 5.0), np.full(25, 3.0)]
#: (formulation and scene, triangles of the original run)
CASES = {
    "paper": ({}, 3000),
    "classes": ({"sampler": "classes"}, 3000),
    "events": ({"strength": "quenched"}, 3000),
    "batches": ({"strength": "quenched", "stepping": "increments"}, 3000),
    "periodic classes": ({"boundary": "periodic", "sampler": "classes"}, 2000),
    "periodic paper": ({"boundary": "periodic"}, 2000),
    "voids": ({"voids": [3, 7, 20, 33]}, 2000),
    "melange classes": ({"m": MELANGE, "a": 2.0, "sampler": "classes"}, 2000),
    "melange events": ({"m": MELANGE, "strength": "quenched"}, 2000),
}


def assert_same(a: Sample, b: Sample) -> None:
    """Every scalar and array of the saved state, the Python arrays and the history equal."""
    sa, sb = _store.state_of(a._engine), _store.state_of(b._engine)
    assert sa["scalars"] == sb["scalars"]
    assert sa["arrays"].keys() == sb["arrays"].keys()
    for name, x in sa["arrays"].items():
        y = sb["arrays"][name]
        assert x.dtype == y.dtype and np.array_equal(x, y), name
    for name in ARRAYS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.array_equal(a.leaves(), b.leaves())
    ha, hb = a.history, b.history
    assert ha.stopped_by == hb.stopped_by
    for name in ("stress", "n_triangles", "passes", "splits", "hit_max_passes"):
        x, y = getattr(ha, name), getattr(hb, name)
        assert x.shape == y.shape and np.array_equal(x, y), name


def stopped_after(kw: dict, k: int, seed: int = 3) -> Sample:
    s = Sample(seed=seed, **kw)
    s.compress(increments=k)
    return s


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    kw, n = CASES[request.param]
    s = Sample(seed=3, **kw)
    s.compress(until_triangles=n)
    return kw, s


def test_at_increment_is_the_run_stopped_there_and_continues_as_it_did(case):
    kw, s = case
    k = s.n_increments // 2
    original = stopped_after(kw, 2 * k)  # the 2k increments, in one go
    a = s.at_increment(k)
    assert_same(a, stopped_after(kw, k))
    a.compress(increments=k)
    assert_same(a, original)
    # the source is left as it was
    assert s.n_increments > k and len(s.history) == s.n_increments


def test_the_ends_are_the_start_and_the_sample_itself(case):
    kw, s = case
    assert_same(s.at_increment(0), stopped_after(kw, 0))
    last = s.at_increment(s.n_increments)
    assert_same(last, s)
    assert last._engine is not s._engine


def test_a_loaded_checkpoint_goes_back_too(case, tmp_path):
    kw, s = case
    s.save(tmp_path / "s.fcs")
    t = Sample.load(tmp_path / "s.fcs")
    k = s.n_increments // 3
    assert_same(t.at_increment(k), stopped_after(kw, k))
    # and a replayed sample saves and loads like any other
    t.at_increment(k).save(tmp_path / "k.fcs")
    assert_same(Sample.load(tmp_path / "k.fcs"), stopped_after(kw, k))


def test_replay_advances_one_sample_through_the_increments(case):
    kw, s = case
    n = s.n_increments
    ks = [0, 0, 1, n // 4, n // 2, n - 1, n]
    seen = []
    for k, r in zip(ks, s.replay(ks), strict=True):
        seen.append(r)
        assert r.n_increments == k
        assert_same(r, s if k == n else stopped_after(kw, k))
    assert all(r is seen[0] for r in seen)  # one object, advanced in place


def test_increment_elements_are_the_split_sequence_prefixes(case):
    _, s = case
    e = s.increment_elements()
    assert e.dtype == np.int64 and len(e) == s.n_increments + 1
    assert e[0] == Sample(seed=3, **case[0]).n_elements and e[-1] == s.n_elements
    assert np.array_equal(np.diff(e) // 2, s.history.splits.sum(axis=1))
    for k in (1, s.n_increments // 2):
        a = s.at_increment(k)
        assert a.n_elements == e[k]
        # the prefix: the new sample's parents are the first e[k] of the source's
        assert np.array_equal(a.parents, s.parents[: e[k]])


def test_a_k_out_of_range_is_named_with_its_range():
    s = stopped_after({}, 20)
    for k in (-1, 21):
        with pytest.raises(ValueError, match=r"k must be an increment in \[0, 20\]"):
            s.at_increment(k)
    with pytest.raises(TypeError, match="k must be an integer"):
        s.at_increment(2.0)
    with pytest.raises(ValueError, match=r"increments must be an increment in \[5, 20\]"):
        list(s.replay([5, 4]))
    with pytest.raises(ValueError, match=r"\[0, 20\]"):
        list(s.replay([21]))
    # before any compression only k = 0 exists
    fresh = Sample(seed=1)
    assert_same(fresh.at_increment(0), fresh)
    with pytest.raises(ValueError, match=r"\[0, 0\]"):
        fresh.at_increment(1)


def test_a_replayed_sample_changed_during_the_replay_ends_it():
    s = stopped_after({}, 30)
    it = s.replay([5, 10])
    r = next(it)
    r.compress(increments=1)
    with pytest.raises(RuntimeError, match="changed since its last increment"):
        next(it)


def test_splits_made_by_hand_before_the_compression():
    def by_hand(kw):
        s = Sample(seed=4, **kw)
        s.split(int(s.leaves()[0]))
        s.fracture_pass(0.6)
        return s

    s = by_hand({})
    s.compress(increments=40)
    f = by_hand({})
    f.compress(increments=15)
    assert_same(s.at_increment(15), f)
    g = by_hand({})
    g.compress(increments=0)
    assert_same(s.at_increment(0), g)
    c = by_hand({"sampler": "classes"})
    c.compress(increments=10)
    with pytest.raises(ValueError, match="class sampler's lists are not kept for splits made"):
        c.at_increment(5)
    assert_same(c.at_increment(10), c)


def test_a_run_cut_by_the_memory_cap():
    kw = {"sampler": "classes"}
    s = Sample(seed=2, **kw)
    with pytest.warns(fc.CapacityWarning):
        s.compress(until_triangles=5000, max_triangles=3000)
    n = s.n_increments
    assert s.history.stopped_by == "max_triangles"
    assert_same(s.at_increment(n - 1), stopped_after(kw, n - 1, seed=2))
    s.compress(until_triangles=5000)
    original = Sample(seed=2, **kw)
    with pytest.warns(fc.CapacityWarning):
        original.compress(until_triangles=5000, max_triangles=3000)
    a = s.at_increment(n)
    # the row the cap cut short: stopped by the cap, and it resumes as the original did
    assert a.history.stopped_by == "max_triangles"
    assert_same(a, original)
    a.compress(until_triangles=5000)
    assert_same(a, s)


@pytest.mark.parametrize(("kw", "cap"), [({"sampler": "classes"}, 2097), ({}, 2000)])
def test_a_pass_the_cap_refused_before_its_increment_split_anything(kw, cap):
    """The refused pass drew from the generator but made no row: the state after the last
    row is after those draws, as the run with that cap has it, and goes on as it did."""

    def capped():
        s = Sample(seed=2, **kw)
        with pytest.warns(fc.CapacityWarning):
            s.compress(until_triangles=10**5, max_triangles=cap)
        return s

    s = capped()
    n = s.n_increments
    assert s._engine.state_chunk("history_complete", 0, n)[-1] == 1  # (no row of the cap's)
    s.compress(until_triangles=5000)
    a = s.at_increment(n)
    assert a.history.stopped_by == "max_triangles"
    assert_same(a, capped())
    a.compress(until_triangles=5000)
    assert_same(a, s)


def old_file(s: Sample, path, monkeypatch) -> Sample:
    """`s` written as a version-4 file (without the arrays of version 5) and loaded."""
    state = _store.state_of(s._engine)
    arrays = {k: v for k, v in state["arrays"].items() if k not in _store._REPLAY}
    monkeypatch.setattr(_store, "VERSION", 4)
    _store.write_state(path, {**state, "version": 4, "arrays": arrays})
    monkeypatch.undo()
    return Sample.load(path)


@pytest.mark.parametrize("kw", [{}, {"sampler": "classes"}, {"strength": "quenched"}])
def test_a_version_4_file_says_what_it_cannot_do(kw, tmp_path, monkeypatch):
    s = stopped_after(kw, 30)
    t = old_file(s, tmp_path / "v4.fcs", monkeypatch)
    with pytest.raises(ValueError, match="file of version 4 or older, which kept no generator"):
        t.at_increment(10)
    # (k = 0 too, as the docstring says: the generator's position at the start is not kept)
    with pytest.raises(ValueError, match="file of version 4 or older"):
        t.at_increment(0)
    assert_same(t.at_increment(30), t)
    # compressed further, it still cannot (its first rows have no marks) ...
    t.compress(increments=5)
    with pytest.raises(ValueError, match="version 4"):
        t.at_increment(32)
    # ... and a version-5 file holding only rows of version 4 says so again
    t.save(tmp_path / "again.fcs")
    with pytest.raises(ValueError, match="version 4"):
        Sample.load(tmp_path / "again.fcs").at_increment(1)


def test_a_version_4_file_with_arrays_of_version_5_is_refused(tmp_path, monkeypatch):
    s = stopped_after({}, 10)
    monkeypatch.setattr(_store, "VERSION", 4)
    _store.write_state(tmp_path / "v4.fcs", _store.state_of(s._engine))
    with pytest.raises(fc.SampleFileError, match="version 4 files hold no history_row_width"):
        Sample.load(tmp_path / "v4.fcs")


@pytest.mark.parametrize(
    ("kw", "name", "at", "message"),
    [
        # a pass's selection one triangle longer: its picks are not the split sequence's
        ({"sampler": "classes"}, "class_passes", 0, "class_passes"),
        # the generator one word back after the first increment: the class sampler's picks
        # went further
        ({"sampler": "classes"}, "history_word_pos", 1, "class_passes"),
        # a row's own width beyond the table
        ({}, "history_row_width", 0, "history_row_width"),
        # the event stresses must end where the events are
        ({"strength": "quenched"}, "history_event_stress", -1, "history_event_stress"),
    ],
)
def test_damaged_marks_are_refused(kw, name, at, message):
    s = stopped_after(kw, 40)
    state = _store.state_of(s._engine)
    a = state["arrays"][name].copy()
    if name == "history_word_pos":
        a[at] -= 1
    else:
        a[at] += 10**6 if name == "history_row_width" else 1
    hostile = {**state, "arrays": {**state["arrays"], name: a}}
    with pytest.raises(fc.SampleFileError, match=message):
        Sample._wrap(_store.engine_from(hostile)).at_increment(39)


@pytest.mark.parametrize("boundary", ["walls", "periodic"])
@pytest.mark.parametrize(
    "kw", [{"sampler": "classes"}, {"sampler": "paper"}, {"strength": "quenched"}], ids=str
)
def test_a_block_of_tetrahedra_comes_back_and_continues(kw: dict, boundary: str) -> None:
    """The same replay on a 3-D sample (the seam's other side): after increment 20 of 40 equal
    to a run stopped there, and continued 20 more equal to the original."""
    kw = dict(kw, grid=(2, 2, 2), boundary=boundary)
    original = stopped_after(kw, 40)
    back = original.at_increment(20)
    assert_same(back, stopped_after(kw, 20))
    back.compress(increments=20)
    assert_same(back, original)
