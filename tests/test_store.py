"""Saving, loading and pickling a sample: the whole state round-trips, a resumed compression is
bit-identical to an uninterrupted one, and loading is validation: every damaged or hostile
file (truncated, bit-flipped, or rewritten with a valid checksum to hold huge sizes,
duplicates, wrong derived values, NaN) raises `SampleFileError` and builds nothing."""

import copy
import hashlib
import json
import os
import pickle
import struct
import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest

import fractalcrush as fc
from fractalcrush import Sample, _store

ARRAYS = ("parents", "children0", "children1", "digits", "flags", "coordination", "size_orders")
HISTORY = ("stress", "n_triangles", "passes", "splits", "hit_max_passes", "initial_counts")


def assert_same(a: Sample, b: Sample) -> None:
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.parameters() == b.parameters()
    assert a._engine.state_scalars() == b._engine.state_scalars()  # generator position too
    ha, hb = a.history, b.history
    for name in HISTORY:
        np.testing.assert_array_equal(getattr(ha, name), getattr(hb, name), err_msg=name)
    assert ha.stopped_by == hb.stopped_by


@pytest.fixture(params=["paper", "classes", "quenched"])
def compressed(request):
    kind = request.param
    kw = {"strength": "quenched"} if kind == "quenched" else {"sampler": kind}
    s = Sample(grid=(6, 10), m=4.0, a=3.0, seed=9, tolerance=0.01, snapshot_every=20, **kw)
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
    for s in (Sample(grid=(1, 1)), Sample(sampler="classes"), Sample(strength="quenched")):
        s.save(tmp_path / "a")
        t = Sample.load(tmp_path / "a")
        assert_same(s, t)
        assert len(t.history) == 0


def test_resumed_compression_is_bit_identical(tmp_path):
    for kw in ({}, {"sampler": "classes"}):
        straight = Sample(seed=21, **kw)
        straight.compress(until_triangles=30000)
        pieces = Sample(seed=21, **kw)
        pieces.compress(increments=70)
        pieces.save(tmp_path / "c")
        resumed = Sample.load(tmp_path / "c")
        resumed.compress(until_triangles=30000)
        assert_same(straight, resumed)


def test_pickle(compressed):
    clone = pickle.loads(pickle.dumps(compressed))
    assert_same(compressed, clone)


def test_a_capped_run_round_trips(tmp_path):
    s = Sample(seed=3, strength="quenched")
    with pytest.warns(fc.CapacityWarning):
        s.compress(until_triangles=5000, max_triangles=3001)
    s.save(tmp_path / "capped")
    t = Sample.load(tmp_path / "capped")
    assert_same(s, t)
    assert t.history.stopped_by == "max_triangles"


def test_damaged_files_are_rejected(tmp_path):
    s = Sample(seed=9, sampler="classes")
    s.compress(until_triangles=6000)
    path = tmp_path / "s.fcs"
    s.save(path)
    data = path.read_bytes()
    rng = np.random.default_rng(0)
    cases = {
        "tiny": data[:10],
        "empty": b"",
        "tail": data[:-1],
        "foreign": b"PK\x03\x04" + data[4:],
    }
    for cut in np.linspace(0, len(data) - 1, 40).astype(int):
        cases[f"truncated at {cut}"] = data[:cut]
    for at in rng.integers(0, len(data), 40):
        flipped = bytearray(data)
        flipped[at] ^= 1 << int(rng.integers(8))
        cases[f"bit flip at {at}"] = bytes(flipped)
    for label, blob in cases.items():
        bad = tmp_path / "bad"
        bad.write_bytes(blob)
        with pytest.raises(fc.SampleFileError):
            Sample.load(bad)
        assert label
    assert issubclass(fc.SampleFileError, ValueError)
    other = tmp_path / "version"
    other.write_bytes(data[:20] + b"\x07" + data[21:])
    with pytest.raises(fc.SampleFileError, match="version 7"):
        Sample.load(other)


@pytest.mark.parametrize("beside", [False, True], ids=["hashed first", "hashed beside"])
def test_a_corrupted_file_is_refused_as_such_wherever_it_is_hashed(tmp_path, monkeypatch, beside):
    """A large file's checksum is computed on a thread while the engine rebuilds the sample
    (here every file's, `CHECKSUM_THREAD_BYTES` = 0): a file that fails it is refused as
    corrupted whatever the engine made of it, a good one loads as before, and the thread is
    joined before the load returns or raises."""
    if beside:
        monkeypatch.setattr(_store, "CHECKSUM_THREAD_BYTES", 0)
    s = Sample(seed=9, sampler="classes")
    s.compress(until_triangles=6000)
    path = tmp_path / "s.fcs"
    s.save(path)
    data = path.read_bytes()
    threads = set(threading.enumerate())
    assert_same(s, Sample.load(path))
    (head_len,) = struct.unpack("<Q", data[len(_store.MAGIC) + 4 : len(_store.MAGIC) + 12])
    rng = np.random.default_rng(1)
    # flips in the header and in the arrays (the split sequence, the class lists...), and
    # cuts: the engine refuses most of these for itself, the checksum must be what is named
    starts = rng.integers(len(_store.MAGIC) + 12, len(data) - 32, 30)
    cases = {f"bit flip at {at}": (at, None) for at in starts}
    cases.update(
        {f"truncated at {cut}": (None, cut) for cut in rng.integers(head_len, len(data), 10)}
    )
    for label, (at, cut) in cases.items():
        blob = bytearray(data)
        if at is not None:
            blob[at] ^= 1 << int(rng.integers(8))
        bad = tmp_path / "bad"
        bad.write_bytes(bytes(blob[:cut]))
        with pytest.raises(fc.SampleFileError, match="checksum mismatch") as caught:
            Sample.load(bad)
        assert caught.value.__context__ is None or caught.value.__suppress_context__, label
    assert set(threading.enumerate()) == threads


def test_files_that_are_not_regular_are_refused(tmp_path):
    with pytest.raises(fc.SampleFileError, match="not a regular file"):
        Sample.load("/dev/zero")  # would otherwise be read until memory ran out
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(fc.SampleFileError, match="not a regular file"):
        Sample.load(fifo)  # would otherwise block for ever
    with pytest.raises(fc.SampleFileError, match="not a regular file"):
        Sample.load(tmp_path)


def hostile_cases(state: dict) -> dict:
    """Valid-checksum states that no run of the engine could have made, each with the field
    the error must name."""
    cases = {}

    def case(label, field, scalars=None, arrays=None):
        s = copy.deepcopy(state)
        s["scalars"].update(scalars or {})
        for name, a in (arrays or {}).items():
            s["arrays"][name] = a
        cases[label] = (field, s)

    a = state["arrays"]
    seq, entries, lists = a["split_sequence"], a["class_entries"], a["class_lists"]
    case("huge grid, tiny file", "grid_flags", {"grid_i": 4096, "grid_j": 4096})
    case("grid side 0", "grid_i", {"grid_i": 0})
    case("grid side a string", "grid_i", {"grid_i": "5"})
    case("missing field", "seed", {"seed": None})
    case("m NaN", "m", {"m": float("nan")})
    case("m infinite", "m", {"m": float("inf")})
    case("factor 1", "factor", {"factor": 1.0})
    case("tolerance 2", "tolerance", {"tolerance": 2.0})
    case("max_passes 10^12", "max_passes", {"max_passes": 10**12})
    case("snapshot_every 0", "snapshot_every", {"snapshot_every": 0})
    case("seed -1", "seed", {"seed": -1})
    case("seed 2^100", "seed", {"seed": 2**100})
    case("a sampler that does not exist", "sampler", {"sampler": "magic"})
    case("rng seed not hex", "rng_seed", {"rng_seed": "zz" * 32})
    case("rng word position 2^70", "rng_word_pos", {"rng_word_pos": 2**70})
    case("quenched key on a paper sample", "quenched_seed_key", {"quenched_seed_key": 7})
    case(
        "paper sample said quenched, no key",
        "quenched_seed_key",
        {"strength": "quenched", "sampler": "paper", "stepping": "continuous"},
        {"class_lists": np.zeros(0, np.uint64), "class_entries": np.zeros(0, np.uint32)},
    )
    case("stopped_by unknown", "stopped_by", {"stopped_by": "boredom"})
    case("capped_at 10^12", "capped_at", {"capped_at": 10**12})
    case("record width 10^12", "record_width", {"record_width": 10**12})
    case("record width wrong", "history_splits", {"record_width": 3})
    case("record flag a string", "record", {"record": "yes"})
    case("split of a split element", "split_sequence", arrays={"split_sequence": seq.copy()})
    cases["split of a split element"][1]["arrays"]["split_sequence"][-1] = seq[0]
    case("split beyond the arrays", "split_sequence", arrays={"split_sequence": seq.copy()})
    cases["split beyond the arrays"][1]["arrays"]["split_sequence"][5] = 2**32 - 1
    case("split of an outside element", "split_sequence", arrays={"split_sequence": seq.copy()})
    boundary = int(np.nonzero(a["grid_flags"] == fc.BOUNDARY)[0][0])
    cases["split of an outside element"][1]["arrays"]["split_sequence"][0] = boundary
    case("split sequence shortened", "class sampler lists", arrays={"split_sequence": seq[:-2]})
    flags = a["grid_flags"].copy()
    flags[flags == fc.BOUNDARY] = fc.DISCARDED
    case("grid flags changed", "grid_flags", arrays={"grid_flags": flags})
    case("grid flags too many", "grid_flags", arrays={"grid_flags": np.tile(a["grid_flags"], 2)})
    live = int(entries[-1])
    case(
        "a live class entry repeated 20 times",
        "class sampler lists",
        arrays={
            "class_entries": np.concatenate([entries, np.full(20, live, np.uint32)]),
            "class_lists": _grow_last_class(lists, 20),
        },
    )
    case(
        "class entry out of range",
        "class sampler lists",
        arrays={"class_entries": np.where(entries == live, 10**9, entries).astype(np.uint32)},
    )
    swapped = lists.reshape(-1, 4)[::-1].reshape(-1).copy()
    case("classes out of order", "class sampler lists", arrays={"class_lists": swapped})
    wrong_live = lists.copy()
    wrong_live[2] += 1
    case("class live count wrong", "class sampler lists", arrays={"class_lists": wrong_live})
    case(
        "class sizes overflow",
        "class sampler lists",
        arrays={"class_lists": np.where(np.arange(len(lists)) % 4 == 3, 2**63, lists)},
    )
    n_tri = a["history_n_triangles"].copy()
    n_tri[3] += 1
    case("history count wrong", "history_n_triangles", arrays={"history_n_triangles": n_tri})
    stress = a["history_stress"].copy()
    stress[4] = np.nan
    case("history stress NaN", "history_stress", arrays={"history_stress": stress})
    stress = a["history_stress"].copy()
    stress[4] *= 1 + 2**-40
    case("history stress off the grid", "history_stress", arrays={"history_stress": stress})
    case(
        "history initial counts widened",
        "history_n_triangles",
        arrays={"history_initial_counts": np.concatenate([a["history_initial_counts"], [1] * 9])},
    )
    case(
        "history rows of unequal length",
        "history_passes",
        arrays={"history_passes": a["history_passes"][:-1]},
    )
    splits = a["history_splits"].copy()
    splits[0] += 10**6
    case("history splits more than there are", "history_splits", {}, {"history_splits": splits})
    case(
        "history complete flag 7",
        "history_complete",
        arrays={"history_complete": np.full_like(a["history_complete"], 7)},
    )
    return cases


def _grow_last_class(lists: np.ndarray, extra: int) -> np.ndarray:
    out = lists.copy()
    out[-1] += extra
    return out


def test_hostile_states_with_valid_checksums_are_refused(tmp_path):
    s = Sample(seed=4, sampler="classes")
    s.compress(until_triangles=20000)
    state = _store.state_of(s._engine)
    for label, (field, hostile) in hostile_cases(state).items():
        path = tmp_path / "hostile.fcs"
        _store.write_state(path, hostile)
        with pytest.raises(fc.SampleFileError, match=field) as info:
            Sample.load(path)
        assert info.type is fc.SampleFileError, label
        with pytest.raises(fc.SampleFileError, match=field):
            _store.engine_from(hostile)  # pickles take the same checks


def test_wrong_stored_values_cannot_be_given(tmp_path):
    """Co-ordination numbers, the paper's arrays and the quenched queue are not in the file at
    all: each is recomputed from the split sequence, so no edit can make them wrong."""
    names = {name for name, _ in fc._core.STATE_ARRAYS}
    assert names.isdisjoint({"parents", "children0", "children1", "digits", "coordination"})
    s = Sample(seed=4, strength="quenched")
    s.compress(until_triangles=5000)
    s.save(tmp_path / "q")
    t = Sample.load(tmp_path / "q")
    np.testing.assert_array_equal(t.coordination, s.coordination)
    assert t.next_critical_stress() == s.next_critical_stress()


def test_header_and_layout_attacks(tmp_path):
    s = Sample(seed=1)
    s.compress(until_triangles=3000)
    path = tmp_path / "s.fcs"
    s.save(path)
    state = _store.state_of(s._engine)
    magic, fixed = _store.MAGIC, len(_store.MAGIC) + 12

    def forge(head: bytes, body: bytes = b"") -> bytes:
        blob = magic + struct.pack("<IQ", _store.VERSION, len(head)) + head + body
        return blob + hashlib.sha256(blob).digest()

    data = path.read_bytes()
    (head_len,) = struct.unpack("<Q", data[fixed - 8 : fixed])
    header = json.loads(data[fixed : fixed + head_len])
    assert header["format"] == "fractalcrush.sample"
    blobs = {
        "not JSON": forge(b"{nope"),
        "deeply nested JSON": forge(b"[" * 100_000 + b"]" * 100_000),
        "a list": forge(b"[]"),
        "no arrays": forge(json.dumps({"format": "fractalcrush.sample", "scalars": {}}).encode()),
        "header longer than the file": forge(b"{}")[:-40] + b"\0" * 8,
    }
    for spec_edit in [
        {"length": 10**15},
        {"length": -1},
        {"offset": 3},
        {"offset": 10**12},
        {"dtype": "<f8"},
        {"name": "parents"},
        {"length": 1.5},
    ]:
        h = copy.deepcopy(header)
        h["arrays"][1].update(spec_edit)
        blobs[f"array spec {spec_edit}"] = forge(json.dumps(h).encode())
    h = copy.deepcopy(header)
    h["arrays"].append(h["arrays"][0])
    blobs["array repeated"] = forge(json.dumps(h).encode())
    for label, blob in blobs.items():
        bad = tmp_path / "bad"
        bad.write_bytes(blob)
        with pytest.raises(fc.SampleFileError):
            Sample.load(bad)
        assert label
    assert state["version"] == _store.VERSION


def test_random_mutations_never_escape_as_another_error(tmp_path):
    """Random values written into the arrays (fixed seed): each file either loads (the edit
    happened to describe another valid state) or raises SampleFileError; nothing else."""
    s = Sample(seed=2, sampler="classes")
    s.compress(until_triangles=4000)
    state = _store.state_of(s._engine)
    rng = np.random.default_rng(12345)
    names = [n for n, a in state["arrays"].items() if len(a)]
    loaded = 0
    for _ in range(150):
        hostile = copy.deepcopy(state)
        name = names[rng.integers(len(names))]
        arr = hostile["arrays"][name]
        at = rng.integers(len(arr))
        info = np.iinfo(arr.dtype) if arr.dtype.kind == "u" else None
        arr[at] = rng.integers(0, info.max, dtype=arr.dtype) if info else rng.normal() * 1e3
        try:
            _store.engine_from(hostile)
            loaded += 1
        except fc.SampleFileError:
            pass
    assert loaded < 150  # the checks do refuse edits


def test_hostile_files_stay_within_memory(tmp_path):
    """The hostile files load (or fail) in a process whose address space is capped 200 MB
    above what it uses before loading: nothing is allocated for sizes a file does not back."""
    s = Sample(seed=4, sampler="classes")
    s.compress(until_triangles=20000)
    state = _store.state_of(s._engine)
    folder = tmp_path / "cases"
    folder.mkdir()
    for k, (_, hostile) in enumerate(hostile_cases(state).values()):
        _store.write_state(folder / f"{k}.fcs", hostile)
    script = textwrap.dedent(
        f"""
        import os, resource, sys
        import fractalcrush as fc
        vm = int(open("/proc/self/status").read().split("VmSize:")[1].split()[0]) * 1024
        resource.setrlimit(resource.RLIMIT_AS, (vm + 200 * 2**20, vm + 200 * 2**20))
        wrong = []
        for name in sorted(os.listdir({str(folder)!r})):
            try:
                fc.Sample.load(os.path.join({str(folder)!r}, name))
                wrong.append((name, "loaded"))
            except fc.SampleFileError:
                pass
            except BaseException as e:
                wrong.append((name, repr(e)))
        print(wrong)
        sys.exit(1 if wrong else 0)
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_save_is_atomic(tmp_path, monkeypatch):
    s = Sample(seed=9)
    s.compress(until_triangles=3000)
    path = tmp_path / "s.fcs"
    s.save(path)
    before = path.read_bytes()
    s.compress(increments=5)

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr("os.replace", boom)
    with pytest.raises(OSError, match="disk full"):
        s.save(path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["s.fcs"]  # no temporary left behind
    mask = os.umask(0o022)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask  # an ordinary file, not a private one
