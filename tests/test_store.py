"""Saving, loading and pickling a sample: the whole state round-trips, a damaged file loads
nothing, and a resumed compression is bit-identical to an uninterrupted one."""

import pickle

import numpy as np
import pytest

import fractalcrush as fc
from fractalcrush import Sample

ARRAYS = ("parents", "children0", "children1", "digits", "flags", "coordination", "size_orders")
HISTORY = ("stress", "n_triangles", "passes", "splits", "hit_max_passes", "initial_counts")


def assert_same(a: Sample, b: Sample) -> None:
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.parameters() == b.parameters()
    assert a._engine.rng_state() == b._engine.rng_state()
    ha, hb = a.history, b.history
    for name in HISTORY:
        np.testing.assert_array_equal(getattr(ha, name), getattr(hb, name), err_msg=name)
    assert ha.stopped_by == hb.stopped_by


@pytest.fixture
def compressed():
    s = Sample(grid=(6, 10), m=4.0, a=3.0, seed=9, tolerance=0.01, snapshot_every=20)
    s.compress(until_triangles=6000)
    return s


def test_save_load_round_trip(tmp_path, compressed):
    path = tmp_path / "s.fcs"
    compressed.save(path)
    loaded = Sample.load(path)
    assert_same(compressed, loaded)
    # both continue identically
    ha = compressed.compress(increments=25)
    hb = loaded.compress(increments=25)
    np.testing.assert_array_equal(ha.splits, hb.splits)
    assert_same(compressed, loaded)


def test_fresh_sample_round_trip(tmp_path):
    s = Sample(grid=(1, 1))
    s.save(tmp_path / "a")
    t = Sample.load(tmp_path / "a")
    assert_same(s, t)
    assert len(t.history) == 0


def test_resumed_compression_is_bit_identical(tmp_path):
    straight = Sample(seed=21)
    straight.compress(until_triangles=30000)
    pieces = Sample(seed=21)
    pieces.compress(increments=70)
    pieces.save(tmp_path / "c")
    resumed = Sample.load(tmp_path / "c")
    resumed.compress(until_triangles=30000)
    assert_same(straight, resumed)


def test_pickle(compressed):
    clone = pickle.loads(pickle.dumps(compressed))
    assert_same(compressed, clone)


def test_damaged_files_are_rejected(tmp_path, compressed):
    path = tmp_path / "s.fcs"
    compressed.save(path)
    data = path.read_bytes()
    cases = {
        "truncated": data[: len(data) // 2],
        "tiny": data[:10],
        "flipped": data[:5000] + bytes([data[5000] ^ 1]) + data[5001:],
        "tail": data[:-1],
        "foreign": b"PK\x03\x04" + data[4:],
        "empty": b"",
    }
    for label, blob in cases.items():
        bad = tmp_path / label
        bad.write_bytes(blob)
        with pytest.raises(fc.SampleFileError):
            Sample.load(bad)
    assert issubclass(fc.SampleFileError, ValueError)
    other = tmp_path / "version"
    other.write_bytes(data[:20] + b"\x07" + data[21:])
    with pytest.raises(fc.SampleFileError, match="version 7"):
        Sample.load(other)


def test_a_consistent_but_wrong_state_is_rejected(compressed):
    state = compressed.__getstate__()
    arrays = dict(state["arrays"])
    coord = arrays["coordination"].copy()
    leaf = int(compressed.leaves()[0])
    coord[leaf] += 1
    arrays["coordination"] = coord
    with pytest.raises(ValueError, match="co-ordination"):
        Sample._from_state(state["header"], arrays)
    arrays = dict(state["arrays"])
    parents = arrays["parents"].copy()
    parents[-1] = 0
    arrays["parents"] = parents
    with pytest.raises(ValueError, match="child"):
        Sample._from_state(state["header"], arrays)


def test_save_is_atomic(tmp_path, compressed, monkeypatch):
    path = tmp_path / "s.fcs"
    compressed.save(path)
    before = path.read_bytes()
    compressed.compress(increments=5)

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr("os.replace", boom)
    with pytest.raises(OSError, match="disk full"):
        compressed.save(path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["s.fcs"]  # no temporary left behind
