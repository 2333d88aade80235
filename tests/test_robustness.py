"""Valid input never aborts the interpreter, never loops for ever and never corrupts a sample:
allocations that fail are `CapacityError` (a MemoryError), runs that cannot progress are
ValueErrors, a sample used from two threads at once says it is busy, and parameters of the
wrong type are TypeErrors naming the parameter."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import fractalcrush as fc
from fractalcrush import Sample


def run_capped(body: str, limit_mb: int) -> subprocess.CompletedProcess:
    """Run `body` in a fresh interpreter whose address space is capped at `limit_mb` above
    what it holds once fractalcrush is imported."""
    script = textwrap.dedent(
        f"""
        import resource
        import fractalcrush as fc
        from fractalcrush import Sample
        vm = int(open("/proc/self/status").read().split("VmSize:")[1].split()[0]) * 1024
        limit = vm + {limit_mb} * 2**20
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        """
    ) + textwrap.dedent(body)
    return subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=600
    )


def test_a_grid_too_large_for_the_memory_is_a_memory_error():
    out = run_capped(
        """
        try:
            Sample(grid=(4096, 4096))
        except fc.CapacityError as e:
            assert isinstance(e, MemoryError)
            print("refused:", e)
        """,
        limit_mb=1024,
    )
    assert out.returncode == 0 and "refused: could not allocate" in out.stdout, out.stderr


def test_a_compression_beyond_the_memory_is_a_memory_error_and_the_sample_says_so():
    out = run_capped(
        """
        s = Sample(sampler="classes")
        try:
            s.compress(until_stress=1e3, max_triangles=2**31 - 1)
        except fc.CapacityError as e:
            print("refused:", e)
        try:
            s.compress(increments=1)
        except RuntimeError as e:
            print("then:", e)
        """,
        limit_mb=400,
    )
    assert out.returncode == 0, out.stderr
    assert "refused: could not allocate" in out.stdout
    assert "then: an allocation failed part-way" in out.stdout


def test_a_factor_that_cannot_move_the_stress_is_a_value_error():
    tiny = 1 + 2**-52
    with pytest.raises(ValueError, match="raise factor"):
        Sample(strength="quenched", factor=tiny).compress(until_triangles=1000)
    with pytest.raises(ValueError, match="raise factor"):
        Sample(factor=tiny).compress(until_stress=10.0)
    s = Sample(strength="quenched", stepping="increments", factor=tiny)
    with pytest.raises(ValueError, match="raise factor"):
        s.compress(until_triangles=1000)
    assert s.history.n_triangles[-1:].tolist() in ([], [s.n_in_sample])  # record intact


def test_a_second_thread_is_told_the_sample_is_busy(compressing, tmp_path):
    """While an increment runs, another thread's calls are refused; between increments (the
    sample shared while the callbacks run) a save may go through, and is then one state."""
    s = Sample(sampler="classes", seed=5)
    errors, histories = [], []
    worker = compressing(s, until_triangles=3_000_000)
    deadline = time.monotonic() + 60
    saved = tmp_path / "meanwhile.fcs"
    while worker.is_alive() and time.monotonic() < deadline:
        for action in (lambda: s.compress(increments=1), lambda: s.save(saved)):
            try:
                action()
            except fc.SampleBusyError as e:
                errors.append(str(e))
        try:
            h = s.history
            histories.append(h)
        except fc.SampleBusyError:
            pass
        for attr in ("n_in_sample", "flags"):
            try:
                getattr(s, attr)
            except fc.SampleBusyError as e:
                errors.append(str(e))
        time.sleep(0.001)
    worker.join()
    assert errors and all("sample is busy" in e for e in errors)
    if saved.exists():  # a save between increments: a whole state, its history to its last row
        t = Sample.load(saved)
        assert t.history.n_triangles[-1] == t.n_in_sample
    for h in histories:  # every history seen meanwhile is whole
        n = len(h)
        assert h.n_triangles.shape == h.stress.shape == h.passes.shape == (n,)
        assert h.splits.shape[0] == n
        assert h.counts(None)[-1].sum() == (h.n_triangles[-1] if n else h.initial_counts.sum())
    assert s.history.n_triangles[-1] == s.n_in_sample >= 3_000_000


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"m": "5"}, "m"),
        ({"a": "4"}, "a"),
        ({"m": True}, "m"),
        ({"sigma0": np.bool_(True)}, "sigma0"),
        ({"factor": None}, "factor"),
        ({"seed": 1.5}, "seed"),
        ({"grid": ("5", 5)}, "grid columns i"),
        ({"sampler": 1}, "sampler"),
    ],
)
def test_parameters_of_the_wrong_type_are_type_errors(kwargs, name):
    with pytest.raises(TypeError, match=f"^{name} must be"):
        Sample(**kwargs)


def test_numpy_reals_and_integers_are_accepted():
    s = Sample(grid=(np.int64(5), np.int32(5)), m=np.float32(5.0), a=np.int64(4), seed=np.uint64(0))
    assert (s.grid, s.m, s.a, s.seed) == ((5, 5), 5.0, 4.0, 0)
    assert s.compress(until_stress=np.float64(0.5)).stopped_by == "until_stress"


def test_compress_and_index_arguments_are_checked_for_type():
    s = Sample()
    with pytest.raises(TypeError, match="until_stress"):
        s.compress(until_stress="1")
    with pytest.raises(TypeError, match="until_triangles"):
        s.compress(until_triangles=1e4)
    with pytest.raises(TypeError, match="one-dimensional sequence of integers"):
        s.search_coordination([96.9])  # would have been truncated to 96
    with pytest.raises(TypeError, match="one-dimensional"):
        s.search_coordination(s.leaves().reshape(5, 10))  # would have been flattened
    leaves = s.leaves()
    np.testing.assert_array_equal(s.search_coordination(leaves), s.coordination[leaves])


def test_the_smallest_initial_survival_gives_its_first_stress():
    s = Sample(initial_survival=1e-17)
    assert s.initial_stress() == pytest.approx((-np.log(1e-17)) ** (1 / 5), rel=1e-14)
    with pytest.raises(ValueError, match="initial_survival"):
        Sample(initial_survival=1e-17, m=0.001).compress(increments=1)


def test_the_version_is_the_crates():
    import tomllib
    from pathlib import Path

    cargo = Path(__file__).resolve().parent.parent / "Cargo.toml"
    if cargo.exists():  # the source tree, not an installed wheel elsewhere
        assert fc.__version__ == tomllib.loads(cargo.read_text())["package"]["version"]
    from importlib.metadata import version

    assert version("fractalcrush") == fc.__version__


# -- signals -----------------------------------------------------------------------------------
class _SignalDuring:
    """An engine whose `at`-th increment receives signal `sig` while it is being made (the
    signal sent to this process just as the engine goes on to that increment: before the
    compression for the first, else when the callbacks of the one before have returned)."""

    def __init__(self, engine, sig: int, at: int) -> None:
        self._engine, self._sig, self._at, self.increments = engine, sig, at, 0

    def __getattr__(self, name: str):
        return getattr(self._engine, name)

    def compress(self, *args, between=None, **kwargs):
        def signalling_between() -> None:
            self.increments += 1
            if between is not None:
                between()
            if self.increments == self._at - 1:
                os.kill(os.getpid(), self._sig)

        if self._at == 1 and self.increments == 0:
            os.kill(os.getpid(), self._sig)
        return self._engine.compress(*args, between=signalling_between, **kwargs)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("at", [1, 2, 3])
def test_a_signal_in_any_increment_ends_the_call_after_it(sig, at):
    """The issue: a SIGINT or SIGTERM in the last increment was dropped (compress returned
    normally). Now a signal in any increment, the last included, ends the call after that
    increment, with its record (and its callback), by KeyboardInterrupt."""
    s = Sample(seed=2)
    s._engine = _SignalDuring(s._engine, sig, at)
    called = []
    with pytest.raises(KeyboardInterrupt):
        s.compress(increments=3, callback=lambda sample: called.append(sample.n_increments))
    assert s.n_increments == at and called == list(range(1, at + 1))
    h = s.history
    assert h.stopped_by == "interrupted" and len(h) == at
    assert h.n_triangles[-1] == s.n_in_sample
    # the handlers are given back, and the sample goes on from where it stopped
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert len(s.compress(increments=1)) == at + 1


def test_a_signal_in_the_last_increment_of_a_cli_run_saves_and_exits_130(tmp_path, monkeypatch):
    """`fractalcrush run`: a SIGTERM in the run's last increment is an interrupted run (the
    checkpoint written, exit 130), and `resume` then finishes it without compressing again."""
    from fractalcrush import cli

    attach = Sample._attach
    monkeypatch.setattr(
        Sample, "_attach", lambda self, e: attach(self, _SignalDuring(e, signal.SIGTERM, 3))
    )
    out = tmp_path / "run"
    args = ["run", "--out", str(out), "--increments", "3", "--no-figures", "--quiet"]
    assert cli.main(args) == 130
    meta = json.loads((out / "run.json").read_text())
    assert meta["complete"] is False and meta["final"]["stopped_by"] == "interrupted"
    assert Sample.load(out / "checkpoint.fcs").n_increments == 3
    monkeypatch.setattr(Sample, "_attach", attach)
    assert cli.main(["resume", str(out), "--quiet", "--no-figures"]) == 0
    meta = json.loads((out / "run.json").read_text())
    assert meta["complete"] is True and meta["final"]["increments"] == 3


# -- History.load: every field checked, as Sample.load checks its record (issue 28) ------------
@pytest.fixture(scope="module")
def saved_history(tmp_path_factory):
    """The arrays of a saved history (a 4 × 4 sample to 1,500 triangles), to edit one by one."""
    s = Sample(grid=(4, 4), seed=3)
    s.compress(until_triangles=1500)
    path = tmp_path_factory.mktemp("history") / "history.npz"
    s.history.save(path)
    with np.load(path) as npz:
        return {k: npz[k] for k in npz.files}


def write_npz(path, arrays: dict) -> None:
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)


def nan_at(a, i):
    a = a.copy()
    a[i] = np.nan
    return a


@pytest.mark.parametrize(
    "field,value,said",
    [
        ("stress", lambda a: nan_at(a["stress"], 3), "stress must be finite, > 0 and non-decr"),
        ("stress", lambda a: a["stress"][::-1].copy(), "stress must be finite, > 0 and non-decr"),
        ("stress", lambda a: a["stress"].astype(np.int64), "stress must be floating point"),
        ("n_triangles", lambda a: -a["n_triangles"], "n_triangles must be >= 0"),
        ("passes", lambda a: a["passes"] - 10, "passes must be >= 0"),
        ("splits", lambda a: -a["splits"], "splits must be >= 0"),
        (
            "hit_max_passes",
            lambda a: np.full(len(a["stress"]), 7),
            "hit_max_passes must be booleans",
        ),
        ("snapshot_every", lambda a: np.array(0), "snapshot_every must be an integer >= 1, got 0"),
        ("snapshot_every", lambda a: np.array(-3), "snapshot_every must be an integer >= 1"),
        ("snapshot_every", lambda a: np.array(3.5), "snapshot_every must be an integer, got dtype"),
        ("parameters", lambda a: np.array("[1]"), "parameters must be a mapping"),
        ("parameters", lambda a: np.array("{"), "parameters is not JSON text"),
        ("stopped_by", lambda a: np.array("bogus"), "stopped_by is 'bogus', not one of"),
        ("stopped_by", lambda a: np.array(3), "stopped_by must be text"),
        ("d0", lambda a: np.array([0.2, 0.2]), "d0 must be a single value, got shape (2,)"),
        ("d0", lambda a: np.array(np.inf), "d0 must be a finite size > 0"),
        ("void_area", lambda a: np.array(1.5), "void_area must be a fraction in [0, 1)"),
        ("passes", lambda a: a["passes"][:-1], "passes has shape"),
    ],
)
def test_a_history_with_a_field_out_of_range_is_a_value_error_naming_it(
    tmp_path, saved_history, field, value, said
):
    """The issue's NaN or decreasing stress, negative counts, ``hit_max_passes = 7``,
    ``snapshot_every`` 0 or −3, ``parameters = "[1]"`` (then ``'list' object has no attribute
    'get'``), ``stopped_by = "bogus"``, a ``d0`` of two values ("only 0-dimensional arrays can
    be converted to Python scalars"): each a ValueError naming the file and the field."""
    arrays = dict(saved_history)
    arrays[field] = value(saved_history)
    path = tmp_path / "history.npz"
    write_npz(path, arrays)
    with pytest.raises(ValueError) as e:
        fc.History.load(path)
    assert str(path) in str(e.value) and said in str(e.value), str(e.value)
    assert "\n" not in str(e.value)


def test_the_saved_history_loads_as_it_was(tmp_path, saved_history):
    """(The edits above are refused for what they change, not for the rewriting.)"""
    path = tmp_path / "history.npz"
    write_npz(path, saved_history)
    h = fc.History.load(path)
    np.testing.assert_array_equal(h.stress, saved_history["stress"])
    assert h.stopped_by == "until_triangles" and h.parameters["grid"] == [4, 4]


@pytest.mark.parametrize("keep", [0.1, 0.5, 0.9, 0.999])
def test_a_truncated_history_is_a_value_error(tmp_path, saved_history, keep):
    """The issue's ``EOFError`` / ``zipfile.BadZipFile`` where the docs promise ValueError."""
    path = tmp_path / "history.npz"
    write_npz(path, saved_history)
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(ValueError, match=str(path)):
        fc.History.load(path)


def test_a_sample_file_given_as_a_history_is_refused_in_one_line(tmp_path):
    s = Sample(grid=(2, 2), seed=1)
    s.compress(increments=2)
    s.save(tmp_path / "checkpoint.fcs")
    with pytest.raises(ValueError) as e:
        fc.History.load(tmp_path / "checkpoint.fcs")
    said = str(e.value)
    assert "is a sample file (.fcs)" in said and "Sample.load" in said
    assert "allow_pickle" not in said and "\n" not in said


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this platform")
def test_a_fifo_or_a_device_as_a_history_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "history.npz"
    os.mkfifo(fifo)
    for path in (fifo, "/dev/zero"):
        with pytest.raises(ValueError, match="not a regular file"):
            fc.History.load(path)


def test_a_history_archive_bomb_is_refused_before_it_unpacks(tmp_path):
    """The issue's 201 KB archive that grew the process by 191 MB before a shape was
    checked: here 25 million rows of zeros (200 MB a column) packed into a few hundred KB.
    Refused from the members' headers, under an address-space cap of 100 MB."""
    path = tmp_path / "bomb.npz"
    n = 25_000_000
    zeros = np.zeros(n)
    write_npz(
        path,
        {
            "stress": zeros,
            "n_triangles": zeros.astype(np.int64),
            "passes": zeros.astype(np.int64),
            "splits": np.zeros((n, 1), dtype=np.int64),
            "hit_max_passes": np.zeros(n, dtype=bool),
            "initial_counts": np.zeros(1, dtype=np.int64),
            "d0": np.array(0.2),
        },
    )
    del zeros
    assert path.stat().st_size < 2_000_000
    out = run_capped(
        f"""
        try:
            fc.History.load({str(path)!r})
        except ValueError as e:
            print("refused:", e)
        """,
        limit_mb=100,
    )
    assert out.returncode == 0, out.stderr
    assert "refused:" in out.stdout and "unpacks to 200,000,128 bytes" in out.stdout, out.stdout


def test_the_history_of_a_block_counts_tetrahedra():
    """The issue: the History repr said "triangles" for tetrahedra."""
    s = Sample(grid=(1, 1, 1), seed=1)
    s.compress(increments=3)
    said = repr(s.history)
    assert f"{s.n_in_sample} tetrahedra" in said and "triangles" not in said
    s = Sample(grid=(2, 2), seed=1)
    s.compress(increments=3)
    assert f"{s.n_in_sample} triangles" in repr(s.history)
