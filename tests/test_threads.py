"""A sample shared between threads, through pyo3's borrow checking: while an increment of a
compression runs (without the GIL) every other call is refused with `SampleBusyError` (for
`history`, the last record built is returned); between two increments, while the callbacks
run, the sample is shared: any thread may read, save or pickle it, none may change it; a save
or a pickle is one call of the engine, so it is one consistent state or a
`SampleBusyError`."""

import copy
import pickle
import threading
import time

import numpy as np
import pytest

import fractalcrush as fc
from fractalcrush import Sample


def _reader(s: Sample, stop: threading.Event, seen: dict) -> None:
    """Read the sample in a loop until `stop`, counting answers and refusals."""
    readers = (
        lambda: s.raster(pixels=(64, 64)),
        lambda: s.vertices(),
        lambda: s.coordination,
        lambda: s.history,
        lambda: s.n_in_sample,
    )
    while not stop.is_set():
        for read in readers:
            try:
                read()
                seen["answers"] += 1
            except fc.SampleBusyError:
                seen["busy"] += 1
            except BaseException as e:  # anything else is a failure of the test
                seen["other"].append(repr(e))


def test_readers_started_by_the_callback_never_fail_the_compression():
    """The issue's case: a callback that starts 4 reader threads calling raster() and
    vertices() made compress itself fail 5 of 5 times, and 21 of 103 at the very end, losing
    the History. Now the readers are refused while an increment runs (and answered between
    two), and the compression finishes every time with its whole record."""
    for trial in range(5):
        s = Sample(sampler="classes", seed=trial)
        stop = threading.Event()
        seen = {"answers": 0, "busy": 0, "other": []}
        threads: list[threading.Thread] = []

        def start_readers(sample, threads=threads, stop=stop, seen=seen) -> None:
            if not threads:
                for _ in range(4):
                    t = threading.Thread(target=_reader, args=(sample, stop, seen))
                    t.start()
                    threads.append(t)

        try:
            h = s.compress(until_triangles=60_000, callback=start_readers)
        finally:
            stop.set()
            for t in threads:
                t.join()
        assert not seen["other"], seen["other"][:3]
        assert seen["busy"] > 0  # the readers did meet the compression
        assert h.stopped_by == "until_triangles"
        assert len(h) == s.n_increments and h.n_triangles[-1] == s.n_in_sample >= 60_000


def test_readers_running_when_a_compression_ends_never_lose_its_history():
    """Readers already running in other threads when short compressions start and end: each
    call returns its history (the end of a call, which builds the History, once failed)."""
    s = Sample(sampler="classes", seed=1)
    stop = threading.Event()
    seen = {"answers": 0, "busy": 0, "other": []}
    threads = [threading.Thread(target=_reader, args=(s, stop, seen)) for _ in range(4)]
    for t in threads:
        t.start()
    try:
        lengths = [len(s.compress(increments=1)) for _ in range(103)]
    finally:
        stop.set()
        for t in threads:
            t.join()
    assert lengths == list(range(1, 104))
    assert not seen["other"], seen["other"][:3]
    assert seen["answers"] > 0


def _snapshots(s: Sample, stop: threading.Event, out: list, busy: list) -> None:
    while not stop.is_set():
        for take in (lambda: pickle.dumps(s), lambda: pickle.dumps(copy.copy(s))):
            try:
                out.append(take())
            except fc.SampleBusyError:
                busy.append(1)


def _until_free(call):
    """`call()`, tried again for as long as another thread holds the sample (a bounded
    number of times: a hold that never ends fails the test)."""
    for _ in range(100_000):
        try:
            return call()
        except fc.SampleBusyError:
            time.sleep(0)
    raise AssertionError("the sample stayed held by another thread")


def _state(s: Sample) -> tuple:
    sc = s._engine.state_scalars()
    return (
        sc["rng_word_pos"],
        s.n_in_sample,
        s.n_elements,
        s.leaves().tobytes(),
        s.history.n_triangles.tobytes(),
        s.history.splits.tobytes(),
    )


def test_a_pickle_taken_during_a_compression_is_one_real_state():
    """A pickle (or a copy) taken while another thread compresses is either refused with
    `SampleBusyError` or loads into a state the run really passed through: the state after
    the same number of increments of the same run. (Each array used to be taken under a
    lock of its own: some pickles did not load, some held no real state.)"""
    params = {"sampler": "classes", "seed": 3, "grid": (10, 10)}
    s = Sample(**params)
    stop = threading.Event()
    taken: list[bytes] = []
    busy: list[int] = []
    worker = threading.Thread(target=_snapshots, args=(s, stop, taken, busy))
    worker.start()
    try:
        for _ in range(60):
            # A pickle in progress in the worker shares the sample (it writes Python objects,
            # so the GIL goes back and forth): this thread's compress is refused meanwhile,
            # then tried again.
            _until_free(lambda: s.compress(increments=1))
            taken.append(_until_free(lambda: pickle.dumps(s)))  # between increments
    finally:
        stop.set()
        worker.join()
    loaded = [pickle.loads(p) for p in taken]  # every pickle loads
    reference = Sample(**params)
    for t in sorted(loaded, key=lambda x: x.n_increments):
        while reference.n_increments < t.n_increments:
            reference.compress(increments=1)
        assert _state(t) == _state(reference)
    assert len(loaded) > 60


def test_pickling_in_another_thread_during_a_compression_is_refused_not_torn(compressing):
    """One long compression, pickled from another thread meanwhile: refused, never torn."""
    s = Sample(sampler="classes", seed=2)
    got: list = []
    worker = compressing(s, until_triangles=1_000_000)
    refused = 0
    while worker.is_alive():
        try:
            got.append(pickle.dumps(s))
        except fc.SampleBusyError as e:
            assert "sample is busy" in str(e)
            refused += 1
    worker.join()
    assert refused > 0
    for p in got:  # taken before the compression started, or after (no callback: no pause)
        t = pickle.loads(p)
        assert t.n_increments in (0, s.n_increments)


def test_the_thread_that_compresses_reads_its_own_sample_in_its_callback():
    s = Sample(seed=4)
    seen = []

    def callback(sample):
        seen.append((sample.n_in_sample, sample.coordination.shape, len(sample.history)))
        pickle.dumps(sample)  # a checkpoint of one's own, from the compressing thread

    h = s.compress(increments=5, callback=callback)
    assert [n for _, _, n in seen] == [1, 2, 3, 4, 5]
    assert seen[-1][0] == h.n_triangles[-1]


def test_two_readers_in_two_threads_wait_for_each_other_rather_than_fail():
    """Outside a compression, two single calls from two threads take turns (each holds the
    GIL from start to end)."""
    s = Sample(grid=(40, 40), seed=0)
    s.compress(until_triangles=100_000)
    errors = []

    def draw():
        for _ in range(5):
            try:
                s.raster(pixels=(1024, 1024))
            except fc.SampleBusyError as e:
                errors.append(e)

    threads = [threading.Thread(target=draw) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    np.testing.assert_array_equal(s.raster(pixels=(32, 32)), s.raster(pixels=(32, 32)))


@pytest.mark.parametrize("verb", ["compress", "split", "reserve", "setstate"])
def test_a_callback_cannot_reenter_compress_or_change_the_sample(verb):
    s = Sample(seed=6)
    refused = []

    def callback(sample):
        act = {
            "compress": lambda: sample.compress(increments=1),
            "split": lambda: sample.split(int(sample.leaves()[0])),
            "reserve": lambda: sample.reserve(10**5),
            "setstate": lambda: sample.__setstate__(Sample(seed=1).__getstate__()),
        }[verb]
        try:
            act()
        except RuntimeError as e:
            refused.append(str(e))

    h = s.compress(increments=3, callback=callback)
    assert len(refused) == 3
    assert all("from its own callback" in e for e in refused), refused[0]
    assert len(h) == 3 and s.n_increments == 3 and s.seed == 6


def test_between_increments_other_threads_read_and_pickle_but_cannot_change_the_sample():
    """While the callback runs (between two increments) the sample is shared: another
    thread's reads and pickles answer, with the state after the increment just made, and
    its changes (split, compress, reserve) are refused; the compression goes on unharmed."""
    s = Sample(seed=9)
    seen: dict = {}

    def other_thread(sample) -> None:
        seen["n"] = sample.n_increments
        seen["pickled"] = pickle.loads(pickle.dumps(sample)).n_increments
        for verb, change in (
            ("split", lambda: sample.split(int(sample.leaves()[0]))),
            ("compress", lambda: sample.compress(increments=1)),
            ("reserve", lambda: sample.reserve(10**5)),
        ):
            try:
                change()
                seen[verb] = "done"
            except fc.SampleBusyError as e:
                seen[verb] = str(e)

    def callback(sample) -> None:
        if sample.n_increments == 2:
            t = threading.Thread(target=other_thread, args=(sample,))
            t.start()
            t.join()

    h = s.compress(increments=4, callback=callback)
    assert seen["n"] == seen["pickled"] == 2
    for verb in ("split", "compress", "reserve"):
        assert seen[verb].startswith("sample is busy"), (verb, seen[verb])
    assert len(h) == 4 and h.stopped_by == "increments"
    reference = Sample(seed=9)
    reference.compress(increments=4)
    assert _state(s) == _state(reference)


def test_a_save_from_the_callback_is_the_state_after_that_increment(tmp_path):
    """The callback's checkpoint (a save in one call of the engine) loads as the sample
    after that increment, and continues to the same result."""
    s = Sample(seed=10, sampler="classes")
    path = tmp_path / "c.fcs"

    def callback(sample) -> None:
        if sample.n_increments == 6:
            sample.save(path)

    s.compress(increments=9, callback=callback)
    saved = Sample.load(path)
    assert saved.n_increments == 6
    saved.compress(increments=3)
    assert _state(saved) == _state(s)
