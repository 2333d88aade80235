"""Sample files that describe their own consistency. A file with a valid checksum that no run
could have written — quenched strengths of another material, key or event stress, a record
that breaks its own `max_passes`, splits that disagree with the tree, a generator of another
seed, fields its version cannot hold — is a `SampleFileError` naming the field; and every
state a run can reach (capped, interrupted, split by hand first, every formulation) still
loads and continues bit for bit. The files are made as the hostile files of test_store.py:
the state of a real run, changed, written with `_store.write_state` (a valid checksum)."""

import contextlib
import copy
import pickle
import warnings

import numpy as np
import pytest

import fractalcrush as fc
from fractalcrush import Sample, _store


def refused(tmp_path, state: dict, field: str) -> None:
    """`state` written as a file (valid checksum) and given as a pickle: both refused, naming
    `field`."""
    path = tmp_path / "hostile.fcs"
    _store.write_state(path, state)
    with pytest.raises(fc.SampleFileError, match=field) as info:
        Sample.load(path)
    assert info.type is fc.SampleFileError
    with pytest.raises(fc.SampleFileError, match=field):
        _store.engine_from(state)


def changed(state: dict, scalars=None, **arrays) -> dict:
    s = copy.deepcopy(state)
    s["scalars"].update(scalars or {})
    s["arrays"].update(arrays)
    return s


def state_of(**kwargs) -> dict:
    rule = {k: kwargs.pop(k) for k in ("until_triangles", "max_triangles") if k in kwargs}
    s = Sample(**kwargs)
    s.compress(**rule)
    return _store.state_of(s._engine)


@pytest.fixture(scope="module")
def events():
    return state_of(strength="quenched", seed=9, until_triangles=5000)


@pytest.fixture(scope="module")
def batches():
    return state_of(strength="quenched", stepping="increments", seed=9, until_triangles=5000)


@pytest.fixture(scope="module")
def paper():
    return state_of(seed=4, until_triangles=5000)


# -- quenched strengths against the event stress and the record ---------------------------------
def same_first_stress(m: float) -> dict:
    """m, with the σ0 that keeps the first stress σ0 (ln(1/0.98))^(1/m) of m = 5, σ0 = 1 (so
    that the record's stress grid alone cannot tell the materials apart)."""
    return {"m": m, "sigma0": (-np.log(0.98)) ** (1 / 5) / (-np.log(0.98)) ** (1 / m)}


@pytest.mark.parametrize("formulation", ["events", "batches"])
@pytest.mark.parametrize(
    "scalars",
    [{"a": 3.0}, same_first_stress(4.0), same_first_stress(6.0)],
    ids=["a 3", "m 4, same first stress", "m 6, same first stress"],
)
def test_quenched_strengths_of_another_material_are_refused(
    tmp_path, request, formulation, scalars
):
    """The issue: a file with another material loaded, and continued below its own last
    stress. Every in-sample triangle of a quenched sample breaks above the stress of the
    last increment (or it would have broken in it), and every triangle split broke at a
    stress the record reached: a material that breaks either is refused. (One that changes
    the first stress is refused by the record's stress grid, as before. One that makes every
    triangle stronger at its present co-ordination, a larger a, continues above its stress,
    and only a replay of every event would tell it: a load does not replay them.)"""
    state = request.getfixturevalue(formulation)
    refused(tmp_path, changed(state, scalars), "critical stresses")
    if "sigma0" in scalars:  # the first stress, and so the record's grid, is the same
        s = Sample(strength="quenched", **scalars)
        assert s.initial_stress() == pytest.approx(Sample().initial_stress(), rel=1e-15)


def test_quenched_strengths_of_another_of_several_materials_are_refused(tmp_path):
    """With two materials the first stress is the weaker's: the stronger's σ0 is known only
    by the strengths it gives."""
    sigma0 = np.repeat([1.0, 2.0], 25)
    s = Sample(strength="quenched", sigma0=sigma0, seed=5)
    s.compress(until_triangles=4000)
    state = _store.state_of(s._engine)
    materials = state["arrays"]["materials"].copy()
    assert materials.tolist() == [5.0, 4.0, 1.0, 5.0, 4.0, 2.0]
    materials[5] = 1.2
    refused(tmp_path, changed(state, materials=materials), "critical stresses")


@pytest.mark.parametrize("formulation", ["events", "batches"])
def test_quenched_strengths_of_another_key_are_refused(tmp_path, request, formulation):
    state = request.getfixturevalue(formulation)
    key = state["scalars"]["quenched_seed_key"]
    refused(tmp_path, changed(state, {"quenched_seed_key": key ^ 1}), "quenched_seed_key")
    # another seed's key, with that seed's generator and seed: the strengths then disagree
    # with the sample's own record
    other = _store.state_of(Sample(strength="quenched", seed=10)._engine)["scalars"]
    names = ("seed", "rng_seed", "quenched_seed_key")
    refused(tmp_path, changed(state, {k: other[k] for k in names}), "critical stresses")


@pytest.mark.parametrize("formulation", ["events", "batches"])
def test_an_event_stress_the_record_cannot_lead_to_is_refused(tmp_path, request, formulation):
    """The stress reached by the events lies within the last increment that split (events:
    above the increment before it; increments: exactly its stress)."""
    state = request.getfixturevalue(formulation)
    stress = state["scalars"]["quenched_stress"]
    last = state["arrays"]["history_stress"][-1]
    wrong = [2 * stress, stress / 2, last * (1 + 1e-12)]
    if formulation == "batches":
        wrong.append(stress * (1 - 2**-40))
    for value in wrong:
        refused(tmp_path, changed(state, {"quenched_stress": value}), "quenched_stress")


# -- the record against max_passes, the splits and the counts ----------------------------------
def test_passes_that_no_run_makes_are_refused(tmp_path, paper, events, batches):
    a = paper["arrays"]
    passes = a["history_passes"].copy()
    passes[3] = 2**64 - 1  # read back as -1 by the History
    refused(tmp_path, changed(paper, history_passes=passes), "history_passes")
    # more than max_passes (the max_passes 1 under rows of 4)
    many = int(a["history_passes"].max())
    assert many > 1
    refused(tmp_path, changed(paper, {"max_passes": many - 1}), "max_passes")
    # passes 0 in a row that splits
    row = int(np.flatnonzero(a["history_n_triangles"] > np.roll(a["history_n_triangles"], 1))[1])
    passes = a["history_passes"].copy()
    passes[row] = 0
    refused(tmp_path, changed(paper, history_passes=passes), "history_passes")
    # more passes than a run makes for its splits (each pass but the last splits one or more)
    splits = a["history_splits"].reshape(len(passes), -1).sum(axis=1)
    passes = a["history_passes"].copy()
    passes[row] = splits[row] + 2
    refused(tmp_path, changed(paper, history_passes=passes), "history_passes")
    # the cap on passes flagged where it was not reached
    hit = a["history_hit_max_passes"].copy()
    hit[row] = 1
    refused(tmp_path, changed(paper, history_hit_max_passes=hit), "history_hit_max_passes")
    # event-driven increments make no passes
    passes = events["arrays"]["history_passes"].copy()
    passes[-1] = 1
    refused(tmp_path, changed(events, history_passes=passes), "history_passes")
    # quenched passes each split something, and an increment that split nothing made none
    b = batches["arrays"]
    splits = b["history_splits"].reshape(len(b["history_passes"]), -1).sum(axis=1)
    quiet = int(np.flatnonzero(splits == 0)[0])
    passes = b["history_passes"].copy()
    passes[quiet] = 1
    refused(tmp_path, changed(batches, history_passes=passes), "history_passes")


def test_splits_moved_between_increments_are_refused(tmp_path, paper):
    """Each row's splits per size order are those of its stretch of the split sequence: a
    split moved to the next increment (the counts adjusted to follow) is refused."""
    a = paper["arrays"]
    n = len(a["history_stress"])
    splits = a["history_splits"].reshape(n, -1).copy()
    rows = np.flatnonzero(splits[:-1, 0] > 0)
    k = int(rows[0])
    splits[k, 0] -= 1
    splits[k + 1, 0] += 1
    n_tri = a["history_n_triangles"].copy()
    n_tri[k] -= 1
    hostile = changed(paper, history_splits=splits.reshape(-1), history_n_triangles=n_tri)
    refused(tmp_path, hostile, "history_splits")


# -- the generator -------------------------------------------------------------------------------
def test_a_generator_of_another_seed_is_refused(tmp_path, paper, events):
    refused(tmp_path, changed(paper, {"seed": 5}), "rng_seed")
    refused(tmp_path, changed(paper, {"rng_stream": 1}), "rng_stream")
    # quenched strengths draw nothing from the generator of the passes
    refused(tmp_path, changed(events, {"rng_word_pos": 16}), "rng_word_pos")


# -- which fields each version may hold ----------------------------------------------------------
def test_a_version_3_file_with_materials_is_refused(tmp_path, monkeypatch):
    """Version 3 is version 4 without per-triangle materials: a version-3 file that holds
    them is no file version 3 wrote."""
    m = np.full(50, 5.0)
    m[:10] = 4.0
    s = Sample(m=m, seed=1)
    s.compress(until_triangles=1000)
    state = _store.state_of(s._engine)
    path = tmp_path / "v3.fcs"
    monkeypatch.setattr(_store, "VERSION", 3)
    _store.write_state(path, state)
    with pytest.raises(fc.SampleFileError, match="materials"):
        Sample.load(path)
    with pytest.raises(fc.SampleFileError, match="materials"):
        _store.engine_from({**state, "version": 3})
    # one material: version 3 holds it, and it loads
    plain = Sample(seed=1)
    plain.compress(until_triangles=1000)
    state = _store.state_of(plain._engine)
    arrays = {k: v for k, v in state["arrays"].items() if k not in _store._REPLAY}
    _store.write_state(path, {**state, "arrays": arrays})
    assert Sample.load(path).n_in_sample == plain.n_in_sample


# -- every state a run reaches still loads ---------------------------------------------------------
LEGITIMATE = {
    "events capped mid-increment": (
        {"strength": "quenched", "seed": 1},
        {"until_triangles": 10**6, "max_triangles": 3001},
    ),
    "events stopped at exactly the count": (
        {"strength": "quenched", "seed": 1},
        {"until_triangles": 3000, "max_triangles": 3000},
    ),
    "batches at their cap on passes": (
        {"strength": "quenched", "stepping": "increments", "max_passes": 1, "seed": 3},
        {"until_triangles": 3000},
    ),
    "batches capped": (
        {"strength": "quenched", "stepping": "increments", "seed": 3},
        {"until_triangles": 10**6, "max_triangles": 2500},
    ),
    "paper at its cap on passes": ({"max_passes": 2, "seed": 3}, {"until_triangles": 3000}),
    "paper capped": ({"m": 1000.0, "seed": 0}, {"until_triangles": 10**6, "max_triangles": 20_000}),
    "classes, tolerance 0": ({"sampler": "classes", "tolerance": 0.0}, {"until_triangles": 3000}),
    "quenched materials, voids, periodic": (
        {
            "strength": "quenched",
            "m": np.repeat([4.0, 6.0], 25),
            "a": np.repeat([0.0, 4.0], 25),
            "voids": [3, 17],
            "boundary": "periodic",
            "grid": (5, 5),
        },
        {"until_triangles": 4000},
    ),
    "quenched a = 0": ({"strength": "quenched", "a": 0.0, "grid": (6, 10)}, {"until_stress": 2.0}),
}


@pytest.mark.parametrize("label", list(LEGITIMATE))
def test_every_state_a_run_reaches_loads_and_continues_bit_for_bit(tmp_path, label):
    params, rule = LEGITIMATE[label]
    s = Sample(**params)
    with pytest.warns(fc.CapacityWarning) if "capped" in label else contextlib.nullcontext():
        s.compress(**rule)
    path = tmp_path / "s.fcs"
    s.save(path)
    t = Sample.load(path)
    u = pickle.loads(pickle.dumps(s))
    more = {"increments": 3, "max_triangles": 10**6}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fc.CapacityWarning)
        hs, ht, hu = (x.compress(**more) for x in (s, t, u))
    for h in (ht, hu):
        np.testing.assert_array_equal(h.splits, hs.splits)
        np.testing.assert_array_equal(h.stress, hs.stress)
    np.testing.assert_array_equal(t.leaves(), s.leaves())


def test_splits_made_by_hand_before_the_compression_load(tmp_path):
    s = Sample(seed=2, strength="quenched")
    for _ in range(3):
        s.split(int(s.leaves()[-1]))
    s.compress(until_triangles=2000)
    path = tmp_path / "s.fcs"
    s.save(path)
    assert Sample.load(path).n_in_sample == s.n_in_sample


# -- the generator, the cap and the stopping against each other (issue 28) -----------------------
@pytest.fixture(scope="module")
def capped():
    """A run the memory cap stopped mid-increment (its last row cut short)."""
    s = Sample(m=1000.0, seed=0)
    with pytest.warns(fc.CapacityWarning):
        s.compress(until_triangles=10**6, max_triangles=20_000)
    return _store.state_of(s._engine)


def test_a_generator_past_the_last_mark_of_an_uncapped_run_is_refused(tmp_path, paper):
    """The issue: a position one word past the record's last mark loaded on a run no cap
    stopped, and its continuation differed from the run's."""
    last = int(paper["arrays"]["history_word_pos"][-1])
    assert paper["scalars"]["capped_at"] is None and paper["scalars"]["rng_word_pos"] == last
    refused(tmp_path, changed(paper, {"rng_word_pos": last + 1}), "rng_word_pos")


def test_a_cap_that_disagrees_with_the_stopping_is_refused(tmp_path, paper, capped):
    n = len(paper["arrays"]["history_stress"])
    assert capped["scalars"]["stopped_by"] == "max_triangles"
    # the issue's `stopped_by = "max_triangles"` with `capped_at = null`
    refused(tmp_path, changed(paper, {"stopped_by": "max_triangles"}), "capped_at")
    # the issue's `capped_at = null` on a capped run
    refused(tmp_path, changed(capped, {"capped_at": None}), "capped_at")
    # the issue's `capped_at = 0` after complete rows, on a capped run
    assert np.all(paper["arrays"]["history_complete"] == 1) and n > 80
    refused(tmp_path, changed(paper, {"stopped_by": "max_triangles", "capped_at": 0}), "capped_at")
    # (the cap just after the last row, the pass after it refused, is a state a run leaves)
    ok = changed(paper, {"stopped_by": "max_triangles", "capped_at": n})
    _store.write_state(tmp_path / "ok.fcs", ok)
    assert Sample.load(tmp_path / "ok.fcs").history.stopped_by == "max_triangles"


def test_a_version_5_record_without_its_marks_is_a_damaged_version_5(tmp_path, paper):
    """The issue: such a file loaded, and `at_increment` then called it "version 4 or
    older"."""
    arrays = {k: v[:0] for k, v in paper["arrays"].items() if k in _store._REPLAY}
    refused(tmp_path, changed(paper, **arrays), "history_word_pos: missing, in a version 5 record")


def test_a_version_5_file_of_the_writer_before_record_marks_loads(tmp_path, paper):
    """A version-5 file that does not say whether it keeps marks (written before
    ``record_marks`` existed, e.g. a version-4 sample saved again) loads as it did, and
    `at_increment` says why it cannot go back."""
    arrays = {k: v[:0] for k, v in paper["arrays"].items() if k in _store._REPLAY}
    old = changed(paper, **arrays)
    del old["scalars"]["record_marks"]
    _store.write_state(tmp_path / "old5.fcs", old)
    s = Sample.load(tmp_path / "old5.fcs")
    with pytest.raises(ValueError, match="kept no generator position"):
        s.at_increment(1)


def test_a_version_4_file_saved_again_loads(tmp_path, monkeypatch, paper):
    """A version-4 file (no marks) loaded and saved again is a version-5 file whose record
    says it has none (record_marks = false): it loads, as before."""
    arrays = {k: v for k, v in paper["arrays"].items() if k not in _store._REPLAY}
    path = tmp_path / "v4.fcs"
    monkeypatch.setattr(_store, "VERSION", 4)
    _store.write_state(path, {**paper, "arrays": arrays})
    monkeypatch.undo()
    s = Sample.load(path)
    s.save(tmp_path / "again.fcs")
    assert _store.state_of(s._engine)["scalars"]["record_marks"] is False
    assert Sample.load(tmp_path / "again.fcs").n_in_sample == s.n_in_sample
