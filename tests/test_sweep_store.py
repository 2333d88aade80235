"""The sweep store when things go wrong (issue 19): two sweeps into one folder, batches damaged on
disk, truncated or copied from another sweep, NaN points; study files that are not studies; and
issue 18's sweep in a script without a main guard."""

import math
import os
import subprocess
import sys
import textwrap
import time
import warnings

import pandas as pd
import pyarrow.parquet as pq
import pytest
from test_cli import CMD
from test_sweep import CountingExecutor

from fractalcrush import read_sweep, sweep
from fractalcrush._files import FolderLock
from fractalcrush.cli import main
from fractalcrush.sweep import MAX_RUNS, SweepStoreWarning

PARAMS = {"a": [0.0, 4.0]}
SEEDS = [0, 1]
FIXED = {"until_triangles": 300}


def table(runs: pd.DataFrame) -> pd.DataFrame:
    return runs.drop(columns="wall_time_s").reset_index(drop=True)


@pytest.fixture(scope="module")
def clean():
    return sweep(PARAMS, SEEDS, workers=1, **FIXED)


def stored(tmp_path, name="store", **kw):
    out = tmp_path / name
    sweep(PARAMS, SEEDS, workers=1, out=out, **FIXED, **kw)
    (batch,) = (out / "runs").glob("*.parquet")
    return out, batch


def resumed(out, **kw):
    """The sweep again into `out`: the warnings it gave, the runs it made, its table."""
    ex = CountingExecutor()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        runs = sweep(PARAMS, SEEDS, executor=ex, out=out, **FIXED, **kw)
    return [w for w in caught if issubclass(w.category, SweepStoreWarning)], ex.runs, runs


# -- one sweep at a time -------------------------------------------------------------------------
def test_a_second_sweep_into_a_live_store_is_refused_and_changes_nothing(tmp_path):
    """The issue: two sweeps into one `out=` shared one temporary name, concatenated two
    definitions in sweep.json and left one's definition over the other's rows."""
    out = tmp_path / "store"
    code = textwrap.dedent(
        f"""
        import fractalcrush
        fractalcrush.sweep({{"a": [2.0, 4.0]}}, range(40), workers=1, out={str(out)!r},
                           until_triangles=200_000)
        """
    )
    first = subprocess.Popen([sys.executable, "-c", code])
    try:
        lock = out / ".fractalcrush.lock"
        deadline = time.monotonic() + 120  # a guard against a hang, not a timing test
        while not (lock.exists() and lock.read_text().strip() and (out / "sweep.json").exists()):
            assert first.poll() is None, "the first sweep ended before the second started"
            assert time.monotonic() < deadline
            time.sleep(0.01)
        definition = (out / "sweep.json").read_bytes()
        # the same sweep and another sweep alike: the folder is the live sweep's
        for params in ({"a": [2.0, 4.0]}, {"m": [3.0]}):
            with pytest.raises(RuntimeError, match=f"in use by a live sweep .process {first.pid}"):
                sweep(params, range(40), workers=1, out=out, until_triangles=200_000)
        assert first.poll() is None, "the refusal must not end on the first sweep's exit"
        assert (out / "sweep.json").read_bytes() == definition
    finally:
        first.kill()
        first.wait()
    # the dead owner's lock is taken over; the store resumes
    assert lock.exists()
    again = sweep(
        {"a": [2.0, 4.0]}, range(2), workers=1, out=tmp_path / "other", until_triangles=300
    )
    assert len(again) == 4
    # the command line says it in one line, exit 2
    study = tmp_path / "study.toml"
    study.write_text("seeds = 1\nuntil_triangles = 300\n[parameters]\na = [4.0]\n")
    held = tmp_path / "held"
    held.mkdir()
    with FolderLock(held, "run"):  # held by this process (flock is per open file)
        r = subprocess.run(
            [*CMD, "sweep", str(study), "--out", str(held), "--quiet"],
            capture_output=True,
            text=True,
            timeout=300,
        )
    assert r.returncode == 2, r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("fractalcrush: error: ") and f"(process {os.getpid()}," in line
    assert not (held / "sweep.json").exists()


def test_temporary_names_are_unique_per_writer(tmp_path):
    from fractalcrush._files import tmp_name

    names = {tmp_name(tmp_path / "a.parquet") for _ in range(1000)}
    assert len(names) == 1000
    assert all(
        n.name.startswith(f".a.parquet.{os.getpid()}-") and n.suffix == ".tmp" for n in names
    )


# -- damaged, truncated and foreign batches ------------------------------------------------------
def test_every_single_bit_flip_of_a_batch_is_found_or_harmless(tmp_path, clean):
    """The issue: 7-14 of ~90 single-bit flips of a batch read back as other numbers (U_c
    18.4 -> 2.1e78). Now a flip is either found (Parquet's page checksums, the footer's
    parse, the sweep's identity: a warning naming the file, and its runs run again) or changes
    no cell; the table is always the clean one. 96 flips spread evenly over
    the file (every part of it: data pages, footer, metadata), a fixed set."""
    out, batch = stored(tmp_path)
    good = batch.read_bytes()
    positions = [(i * len(good)) // 96 for i in range(96)]
    found = 0
    for n, pos in enumerate(positions):
        bad = bytearray(good)
        bad[pos] ^= 1 << (n % 8)
        for f in (out / "runs").iterdir():
            f.unlink()
        batch.write_bytes(bytes(bad))
        said, ran, runs = resumed(out)
        pd.testing.assert_frame_equal(
            table(runs), table(clean), check_exact=True, obj=f"flip at {pos}"
        )
        if said:
            found += 1
            assert len(said) == 1 and str(batch) in str(said[0].message)
            assert sorted(ran) == [(p, s) for p in (0, 1) for s in SEEDS]
            assert (out / "runs" / f".{batch.name}.damaged").exists()
        else:
            assert ran == []  # the flip changed nothing the table holds
    # most bytes of a small batch are its content or its structure (60 of these 96 were found
    # by the page checksums and the row count, 63 by the SHA-256 of the content they replaced:
    # every other flip reads back the clean table, as the assertion above checks)
    assert found > len(positions) // 2, found


@pytest.mark.parametrize("keep", [0, 4, 100, -8, -1])
def test_a_truncated_batch_is_said_and_run_again(tmp_path, clean, keep):
    """The issue: a truncated batch was a raw ArrowInvalid that blocked the store for good."""
    out, batch = stored(tmp_path)
    data = batch.read_bytes()
    batch.write_bytes(data[: keep if keep >= 0 else len(data) + keep])
    with pytest.warns(SweepStoreWarning, match="unreadable") as said:
        again = read_sweep(out)  # a reader skips it, and says so
    assert str(batch) in str(said[0].message) and len(again) == 0
    said, ran, runs = resumed(out)
    assert len(said) == 1 and str(batch) in str(said[0].message)
    assert sorted(ran) == [(p, s) for p in (0, 1) for s in SEEDS]
    pd.testing.assert_frame_equal(table(runs), table(clean), check_exact=True)
    said, ran, _ = resumed(out)  # the store is whole again
    assert said == [] and ran == []


def test_a_batch_of_another_sweep_is_not_taken_as_this_ones(tmp_path, clean):
    """A batch copied from another store with the same columns (another fixed value) is
    found by the sweep identity it carries."""
    out, batch = stored(tmp_path)
    other = tmp_path / "other"
    sweep(PARAMS, SEEDS, workers=1, out=other, until_triangles=400)
    (foreign,) = (other / "runs").glob("*.parquet")
    assert pq.read_schema(foreign).remove_metadata() == pq.read_schema(batch).remove_metadata()
    batch.unlink()
    copied = out / "runs" / foreign.name
    copied.write_bytes(foreign.read_bytes())
    said, ran, runs = resumed(out)
    assert len(said) == 1 and "not a batch of this sweep" in str(said[0].message)
    assert str(copied) in str(said[0].message)
    assert len(ran) == 4
    pd.testing.assert_frame_equal(table(runs), table(clean), check_exact=True)


def test_a_damaged_curve_batch_runs_its_runs_again(tmp_path):
    out = tmp_path / "store"
    first = sweep(PARAMS, SEEDS, workers=1, out=out, curves=True, **FIXED)
    (batch,) = (out / "curves").glob("*.parquet")
    batch.write_bytes(batch.read_bytes()[:50])
    said, ran, runs = resumed(out, curves=True)
    assert len(said) == 1 and str(batch) in str(said[0].message)
    assert sorted(ran) == [(p, s) for p in (0, 1) for s in SEEDS]
    _, curves = read_sweep(out, curves=True)
    assert len(curves) == first["increments"].sum()


def test_a_nan_point_runs_again_into_its_own_store(tmp_path):
    """The issue: NaN != NaN, so a definition with a NaN never equalled itself read back, and
    the second call was refused as another sweep."""
    out = tmp_path / "store"
    params = {"initial_survival": [0.98, math.nan]}
    first = sweep(params, [0], workers=1, out=out, until_triangles=300)
    assert first["stopped_by"].tolist() == ["until_triangles", "error"]
    ex = CountingExecutor()
    again = sweep(params, [0], executor=ex, out=out, until_triangles=300)
    assert ex.runs == []
    pd.testing.assert_frame_equal(table(again), table(first))


# -- study files -------------------------------------------------------------------------------
def study_run(tmp_path, text, *extra):
    study = tmp_path / "study.toml"
    study.write_text(text)
    out = tmp_path / "out"
    return main(["sweep", str(study), "--out", str(out), "--quiet", "--no-figure", *extra]), out


@pytest.mark.parametrize(
    "text,said",
    [
        (
            'seeds = 2\ncurves = "no"\nuntil_triangles = 300\n[parameters]\na = [4.0]\n',
            "curves must be true or false",
        ),
        (
            "seeds = 20\nuntil_triangles = 300\n[parameters]\n"
            + "\n".join(
                f"{k} = {list(range(200))}" for k in ("a", "m", "sigma0", "factor", "tolerance")
            )
            + "\n",
            "320,000,000,000 points x 20 seeds",
        ),
        (
            "seeds = 1_000_000_000\nuntil_triangles = 300\n[parameters]\na = [4.0]\n",
            "seeds = N must be in [1, 1,000,000]",
        ),
        (
            "seeds = 1000\nuntil_triangles = 300\n[parameters]\na = "
            + str(list(range(1001)))
            + "\n",
            "1,001 points x 1,000 seeds",
        ),
        ('seeds = "all"\nuntil_triangles = 300\n[parameters]\na = [4.0]\n', "seeds must be a list"),
        ("\ufeffseeds = [\n", "not valid TOML"),
        ("a = " + "[" * 5000 + "]" * 5000 + "\n", "nest too deeply"),
    ],
)
def test_a_bad_study_is_one_line_before_anything_is_written(tmp_path, capsys, text, said):
    """The issue: `curves = "no"` turned curves on; a 200^5-point product or 10^9 seeds built
    the list until memory ran out."""
    rc, out = study_run(tmp_path, text)
    assert rc == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and said in err, err
    assert not out.exists()


def test_special_files_are_refused_as_studies(tmp_path, capsys):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    for path, said in [
        (fifo, "not a regular file"),
        ("/dev/zero", "not a regular file"),
        (tmp_path, "a folder"),
    ]:
        assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and said in err, err
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * (1 << 20) + "\n")
    assert main(["sweep", str(big), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert "at most 1,048,576 bytes" in capsys.readouterr().err


def test_the_api_refuses_more_than_a_million_runs_before_listing_them():
    with pytest.raises(ValueError, match=r"200,000 points x 10 seeds = 2,000,000 runs"):
        sweep({"a": range(200_000)}, range(10), until_triangles=300)
    with pytest.raises(ValueError, match=f"at most {MAX_RUNS:,} runs"):
        sweep({"a": [4.0]}, range(10**12), until_triangles=300)
    with pytest.raises(ValueError, match="more than 1,000,000"):
        sweep({"a": [4.0, 5.0]}, (s for s in range(10**12)), until_triangles=300)


def test_a_study_whose_runs_all_failed_exits_1(tmp_path, capsys):
    rc, out = study_run(
        tmp_path, "seeds = 2\nuntil_triangles = 300\n[parameters]\nm = [-1.0, -2.0]\n"
    )
    assert rc == 1
    err = capsys.readouterr().err
    assert (
        "every run of" in err
        and "ValueError: m must be" in err
        and len(err.strip().splitlines()) == 1
    )
    assert len(read_sweep(out)) == 4  # the failures are rows, kept
    # one run succeeding is a result: exit 0
    (tmp_path / "some").mkdir()
    text = "seeds = 2\nuntil_triangles = 300\n[parameters]\nm = [5.0, -2.0]\n"
    assert study_run(tmp_path / "some", text)[0] == 0


# -- a sweep in a script without a main guard (issue 18) ------------------------------------------
README_BLOCK = """
from fractalcrush import sweep, summarize_sweep

runs = sweep({{"a": [0, 4]}}, seeds=range(2), until_triangles=2000, workers=2, out={out!r})
summary = summarize_sweep(runs)
print(len(runs), len(summary))
"""


def test_a_sweep_in_a_script_without_a_main_guard_runs(tmp_path):
    """The README's block saved as a script: the pool's spawned workers ran it again
    (RuntimeError, then BrokenProcessPool, and a half-made store). Loky's workers do not
    import the script, and the table is the one of a serial sweep."""
    out = tmp_path / "store"
    script = tmp_path / "study.py"
    script.write_text(README_BLOCK.format(out=str(out)))
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["4", "2"] and "Traceback" not in r.stderr
    serial = sweep({"a": [0, 4]}, range(2), until_triangles=2000, workers=1)
    pd.testing.assert_frame_equal(table(read_sweep(out)), table(serial), check_exact=True)


def test_an_unguarded_script_with_a_thread_running_runs_too(tmp_path):
    """Forked workers (the fix before loky) were unsafe beside another thread, and such a
    script was refused; loky's workers are fresh interpreters, whatever threads are running."""
    out = tmp_path / "store"
    script = tmp_path / "study.py"
    script.write_text(
        "import threading, time\n"
        "threading.Thread(target=time.sleep, args=(30,), daemon=True).start()\n"
        + README_BLOCK.format(out=str(out))
    )
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["4", "2"] and "Traceback" not in r.stderr


# -- the definition read back, and a lost worker (issue 28) ---------------------------------------
def bounded(code: str, timeout: float = 120):
    """`code` in a fresh interpreter that must end within `timeout` (a hang fails the test
    instead of holding the suite)."""
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.parametrize("special", ["fifo", "/dev/zero"])
def test_a_definition_that_is_a_fifo_or_a_device_is_refused_at_once(tmp_path, special):
    """The issue: a sweep.json that was a FIFO blocked `read_sweep` and `sweep` for ever (a
    link to /dev/zero read until memory ran out)."""
    out, _ = stored(tmp_path)
    definition = out / "sweep.json"
    definition.unlink()
    if special == "fifo":
        os.mkfifo(definition)
    else:
        definition.symlink_to(special)
    for call in (
        "read_sweep(out)",
        f"sweep({PARAMS!r}, {SEEDS!r}, workers=1, out=out, **{FIXED!r})",
    ):
        r = bounded(
            f"""
            import pathlib, sys
            from fractalcrush import read_sweep, sweep
            out = pathlib.Path({str(out)!r})
            try:
                {call}
            except ValueError as e:
                print(type(e).__name__, e)
            """
        )
        assert r.returncode == 0 and r.stderr == "", r.stderr
        assert str(definition) in r.stdout and "not a regular file" in r.stdout, r.stdout


@pytest.mark.parametrize(
    "text,field",
    [
        ("{", "not valid JSON"),
        ("[1]", "an object"),
        ("{}", "format"),
        ('{"format": "fractalcrush.sweep", "version": 1}', "swept"),
        ("swept=5", "swept"),
        ("points=[1, 2]", "points[0]"),
        ('points=[{"a": 1}, "b"]', "points[1]"),
        ('seeds=["x"]', "seeds"),
        ("seeds=[true]", "seeds"),
        ('fixed=["until_triangles"]', "fixed"),
        ('curves="no"', "curves"),
        ("version=2", "version"),
    ],
)
def test_a_damaged_definition_is_one_error_naming_the_file_and_the_field(tmp_path, text, field):
    """The issue: `read_sweep` of a damaged sweep.json raised a raw JSONDecodeError,
    TypeError, KeyError: 'swept' or AttributeError, where `sweep()` named the file."""
    import json

    from fractalcrush import SweepDefinitionError

    out, _ = stored(tmp_path)
    path = out / "sweep.json"
    if "=" in text and not text.startswith("{"):
        key, value = text.split("=", 1)
        definition = json.loads(path.read_text())
        definition[key] = json.loads(value)
        text = json.dumps(definition)
    path.write_text(text)
    for call in (
        lambda: read_sweep(out),
        lambda: sweep(PARAMS, SEEDS, workers=1, out=out, **FIXED),
    ):
        with pytest.raises(SweepDefinitionError) as said:
            call()
        message = str(said.value)
        assert str(path) in message and field in message and "\n" not in message, message


def test_a_killed_pool_worker_is_one_line_and_calling_again_completes(tmp_path):
    """The issue: a pool worker killed mid-sweep ended it with `BrokenProcessPool`, naming
    neither the store nor the remedy, and once in 12 tries it hung. A worker is killed (by
    SIGKILL, from a thread of the sweep's own process) once a batch is stored."""
    out = tmp_path / "store"
    seeds = list(range(16))
    fixed = {"until_triangles": 20_000}
    r = bounded(
        f"""
        import multiprocessing, os, pathlib, signal, threading, time
        import fractalcrush

        out = pathlib.Path({str(out)!r})

        def kill_a_worker():
            while not list(out.glob("runs/*.parquet")):
                time.sleep(0.01)
            os.kill(multiprocessing.active_children()[0].pid, signal.SIGKILL)

        threading.Thread(target=kill_a_worker, daemon=True).start()
        fractalcrush.sweep({PARAMS!r}, {seeds!r}, workers=2, out=out, **{fixed!r})
        """,
        timeout=300,
    )
    assert r.returncode == 1, (r.stdout, r.stderr)
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("RuntimeError: sweep: a worker process"), r.stderr
    assert str(out) in last and "calling sweep again" in last, last
    assert "BrokenProcessPool" not in r.stderr and "TerminatedWorkerError" not in r.stderr
    kept = read_sweep(out)
    assert 1 <= len(kept) < 2 * len(seeds)
    ex = CountingExecutor()
    again = sweep(PARAMS, seeds, executor=ex, out=out, **fixed)
    assert len(ex.runs) == 2 * len(seeds) - len(kept)
    whole = sweep(PARAMS, seeds, workers=1, **fixed)
    pd.testing.assert_frame_equal(table(again), table(whole), check_exact=True)
