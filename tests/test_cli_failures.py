"""The command line when things go wrong: impossible arguments, files in the way, a full disk,
Ctrl-C at any moment, two runs in one folder; and extending a finished run."""

import errno
import json
import os
import signal
import subprocess
import time

import numpy as np
import pytest
from test_cli import CMD, run

from fractalcrush import cli, plot
from fractalcrush.cli import run as run_command

SMALL = ["--until-triangles", "4000", "--seed", "2", "--quiet"]
ARRAYS = ("stress", "n_triangles", "passes", "splits", "hit_max_passes")


def one_line(stderr: str, start: str = "fractalcrush: error: ") -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith(start) and "Traceback" not in stderr
    return lines[0]


def same_history(a, b) -> None:
    ha, hb = np.load(a / "history.npz"), np.load(b / "history.npz")
    for name in ARRAYS:
        np.testing.assert_array_equal(ha[name], hb[name], err_msg=name)
    assert (a / "history.csv").read_bytes() == (b / "history.csv").read_bytes()


def snapshot(folder) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


# -- impossible stopping rules: refused before anything is written -----------------------------
@pytest.mark.parametrize(
    "args,said",
    [
        (["--until-stress", "0.1"], "below the first stress, 0.458228"),
        (["--increments", "0"], "--increments must be at least 1, got 0"),
        (["--increments", "-1"], "--increments must be at least 1, got -1"),
        (["--max-triangles", "10"], "--max-triangles 10 leaves no room"),
        (["--until-triangles", "50"], "already met: the sample starts with 50 triangles"),
        (["--until-triangles", "4000", "--max-triangles", "3000"], "could never reach"),
        (["--until-stress", "inf"], "finite stress"),
        (["--until-void-ratio", "0.7"], "already met: the void ratio is 0.7"),
        (["--until-void-ratio", "0", "--k", "0"], "needs --k > 0"),
        (["--checkpoint-every", "-1"], "--checkpoint-every must be >= 0"),
        (["--m", "0"], "m must be"),
        (["--e0", "-0.1"], "--e0 must be a void ratio in [0, 100], got -0.1"),
        (["--e0", "1e308"], "--e0 must be a void ratio in [0, 100], got 1e+308"),
        # one range for both ends, (0, 1), in the same words
        (["--initial-survival", "0"], "initial_survival must be a finite number in (0, 1)"),
        (["--initial-survival", "1"], "initial_survival must be a finite number in (0, 1)"),
        (["--grid", "1x1x1", "--until-triangles", "6"], "starts with 6 tetrahedra"),
    ],
)
def test_impossible_runs_fail_in_one_line_before_writing(tmp_path, args, said):
    out = tmp_path / "out"
    r = run("run", "--out", str(out), *args)
    assert r.returncode == 2
    assert said in one_line(r.stderr)
    assert not out.exists()


def test_paths_that_are_files(tmp_path):
    """The issue's `--out afile` and `resume afile` ([Errno 17], [Errno 20], exit 1)."""
    afile = tmp_path / "afile"
    afile.write_text("mine\n")
    r = run("run", "--out", str(afile), *SMALL)
    assert r.returncode == 2 and f"--out {afile} is a file" in one_line(r.stderr)
    r = run("run", "--out", str(afile / "sub"), *SMALL)
    assert r.returncode == 2 and f"cannot create the folder {afile / 'sub'}" in one_line(r.stderr)
    r = run("resume", str(afile))
    assert r.returncode == 2 and f"{afile} is a file" in one_line(r.stderr)
    assert afile.read_text() == "mine\n"


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("finished") / "out"
    r = run("run", "--out", str(out), *SMALL)
    assert r.returncode == 0, r.stderr
    return out


def copy_run(src, dst):
    dst.mkdir()
    for name, data in snapshot(src).items():
        (dst / name).write_bytes(data)
    return dst


@pytest.mark.parametrize(
    "edit,said",
    [
        (lambda m: m.pop("stopping"), "lacks stopping"),
        (lambda m: m["stopping"].pop("until_stress"), "lacks stopping.until_stress"),
        (lambda m: m["derived"].pop("k"), "lacks derived.k"),
        (lambda m: m["stopping"].update(increments="10"), "stopping.increments must be"),
        # the two runs into one folder: one's record beside the other's checkpoint
        (lambda m: m["parameters"].update(m=7.0, seed=1), "is not the run of"),
    ],
)
def test_a_damaged_run_json_is_one_line(tmp_path, finished, edit, said):
    """The issue's `run.json` without its `stopping` keys (a KeyError traceback)."""
    out = copy_run(finished, tmp_path / "out")
    meta = json.loads((out / "run.json").read_text())
    edit(meta)
    meta["complete"] = False
    (out / "run.json").write_text(json.dumps(meta))
    before = snapshot(out)
    r = run("resume", str(out))
    assert r.returncode == 2 and said in one_line(r.stderr)
    assert snapshot(out) == before
    (out / "run.json").write_text("{not json")
    r = run("resume", str(out))
    assert r.returncode == 2 and "is not valid JSON" in one_line(r.stderr)


# -- OS errors name the path (in-process, the disk "fills" by monkeypatching) -----------------
def failing_fsync(monkeypatch, after: int, err: int):
    """os.fsync raises `err` from its (after + 1)-th call on: every file the run writes is
    flushed to disk before it is renamed into place, so this is where a full disk shows."""
    real = os.fsync
    calls = {"n": 0}

    def fsync(fd):
        calls["n"] += 1
        if calls["n"] > after:
            raise OSError(err, os.strerror(err))
        return real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    return calls


# the writes of a run with figures, in order
WRITES = [
    "run.json",
    "checkpoint.fcs",
    "checkpoint.fcs",
    "run.json",
    "history.csv",
    "history.npz",
    "figure12.png",
    "figure13.png",
    "run.json",
]


@pytest.mark.parametrize("after", range(len(WRITES)))
def test_disk_full_at_any_write_is_one_line_naming_the_file(tmp_path, monkeypatch, capsys, after):
    out = tmp_path / "out"
    failing_fsync(monkeypatch, after, errno.ENOSPC)
    assert cli.main(["run", "--out", str(out), *SMALL]) == 2
    line = one_line(capsys.readouterr().err)
    assert (
        line == f"fractalcrush: error: cannot write {out / WRITES[after]}: No space left on device"
    )
    assert not (out / ".fractalcrush.lock").exists()
    assert not list(out.glob(".*.tmp"))  # the failed temporary file is gone
    monkeypatch.undo()
    if after >= 1:  # run.json was written: the folder is resumable, and resume finishes it
        assert cli.main(["resume", str(out), "--quiet"]) == 0
        assert json.loads((out / "run.json").read_text())["complete"] is True


def test_permission_denied_names_the_file(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    failing_fsync(monkeypatch, 4, errno.EACCES)
    assert cli.main(["run", "--out", str(out), *SMALL, "--no-figures"]) == 2
    assert one_line(capsys.readouterr().err).endswith(f"{out / 'history.csv'}: Permission denied")


# -- Ctrl-C at any moment ----------------------------------------------------------------------
def interrupt_during(monkeypatch, owner, name, nth=1):
    """Send this process a real SIGINT from inside `owner.name` on its nth call."""
    real = getattr(owner, name)
    calls = {"n": 0}

    def wrapped(*a, **kw):
        calls["n"] += 1
        if calls["n"] == nth:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # the handler runs here, unless the interrupt is held
        return real(*a, **kw)

    monkeypatch.setattr(owner, name, wrapped)
    return calls


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    out = tmp_path_factory.mktemp("straight") / "out"
    assert cli.main(["run", "--out", str(out), *SMALL, "--checkpoint-every", "20"]) == 0
    return out


@pytest.mark.parametrize(
    "where",
    [
        ("run", "_check_stopping", 1),  # before anything is written
        ("run", "_save", 1),  # the initial checkpoint (held)
        ("run", "_save", 3),  # a checkpoint during the compression (held by compress)
        ("run", "_write_history", 1),  # the outputs (held)
        ("plot", "figure12", 1),  # drawing (not held: it can take minutes)
        ("plot", "figure13", 1),  # drawing Figure 13, after Figure 12 is written
        ("run", "_write_json", 3),  # the last record
    ],
)
def test_ctrl_c_at_any_moment_leaves_a_resumable_folder(
    tmp_path, monkeypatch, capsys, straight, where
):
    """The issue: Ctrl-C while the figures were drawn printed a traceback through matplotlib
    and left run.json incomplete. Now: one line, status 130, and `resume` finishes the run to
    the same result as one never interrupted."""
    module, name, nth = where
    out = tmp_path / "out"
    interrupt_during(monkeypatch, {"run": run_command, "plot": plot}[module], name, nth)
    rc = cli.main(["run", "--out", str(out), *SMALL, "--checkpoint-every", "20"])
    assert rc == 130
    line = one_line(capsys.readouterr().err, "fractalcrush: interrupted")
    monkeypatch.undo()
    if name == "_check_stopping":
        assert "before anything was written" in line and not out.exists()
        return
    assert f"fractalcrush resume {out}" in line
    assert not (out / ".fractalcrush.lock").exists()
    meta = json.loads((out / "run.json").read_text())
    if name != "_write_json":
        assert meta["complete"] is False
        assert cli.main(["resume", str(out), "--quiet"]) == 0
    meta = json.loads((out / "run.json").read_text())
    assert meta["complete"] is True and meta["final"]["stopped_by"] == "until_triangles"
    same_history(out, straight)
    assert {"figure12.png", "figure13.png"} <= set(os.listdir(out))


# -- a folder belongs to one run -----------------------------------------------------------------
def test_a_folder_holding_a_run_is_refused_unless_forced(tmp_path, finished):
    out = copy_run(finished, tmp_path / "out")
    (out / "notes.txt").write_text("mine\n")
    before = snapshot(out)
    r = run("run", "--out", str(out), *SMALL, "--seed", "9")
    assert r.returncode == 2
    assert "holds a finished run (figure12.png" in one_line(r.stderr)
    assert snapshot(out) == before
    r = run("run", "--out", str(out), *SMALL, "--seed", "9", "--no-figures", "--force")
    assert r.returncode == 0, r.stderr
    names = set(os.listdir(out))
    assert "notes.txt" in names and "figure12.png" not in names  # only the run's files go
    assert json.loads((out / "run.json").read_text())["seed"] == 9


def test_a_second_live_run_is_refused_and_a_dead_ones_lock_taken_over(tmp_path):
    """The issue: two runs into one folder both exited 0 and left one's run.json beside the
    other's checkpoint. The lock holds the owner's pid; `kill -9` leaves the lock file and a
    temporary file, and the next start takes the one over and removes the other."""
    out = tmp_path / "out"
    first = subprocess.Popen(
        [*CMD, "run", "--out", str(out), "--until-triangles", "3000000", "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        lock = out / ".fractalcrush.lock"
        t0 = time.time()
        while not (lock.exists() and lock.read_text().strip()):
            assert first.poll() is None, first.communicate()
            assert time.time() - t0 < 60
            time.sleep(0.01)
        for args in (["run", "--out", str(out), "--force", *SMALL], ["resume", str(out)]):
            r = run(*args)
            assert r.returncode == 2
            assert f"in use by a live run (process {first.pid}" in one_line(r.stderr)
        while not (out / "checkpoint.fcs").exists():
            time.sleep(0.01)
    finally:
        first.kill()
        first.communicate()
    assert lock.exists()  # left by the kill
    stale = [out / ".checkpoint.fcs.abc123.tmp", out / ".history.csv.999.tmp"]
    for p in stale:
        p.write_bytes(b"partial")
    r = run("resume", str(out), "--until-triangles", "5000", "--quiet", "--no-figures")
    assert r.returncode == 0, r.stderr
    assert not lock.exists() and not any(p.exists() for p in stale)
    assert json.loads((out / "run.json").read_text())["final"]["n_triangles"] >= 5000


# -- resume: extend a finished run, or say it is finished ---------------------------------------
@pytest.mark.parametrize(
    "first,then",
    [
        (["--until-triangles", "4000"], ["--until-triangles", "12000"]),
        (["--until-stress", "1.2"], ["--until-stress", "2.5"]),
        (["--increments", "60"], ["--increments", "170"]),
    ],
)
def test_resume_extends_a_run_bit_identically(tmp_path, first, then):
    """`fractalcrush resume DIR --until-triangles N` was refused. Extending a finished run
    gives, to the bit, the run made to the new target in one go."""
    common = ["--seed", "4", "--quiet", "--no-figures", "--checkpoint-every", "7"]
    a, b = tmp_path / "pieces", tmp_path / "whole"
    assert run("run", "--out", str(a), *first, *common).returncode == 0
    r = run("resume", str(a), *then, "--quiet", "--no-figures")
    assert r.returncode == 0, r.stderr
    assert run("run", "--out", str(b), *then, *common).returncode == 0
    same_history(a, b)
    ma, mb = (json.loads((p / "run.json").read_text()) for p in (a, b))
    for key in ("stopping", "final", "parameters", "complete"):
        assert ma[key] == mb[key], key


def test_the_summary_after_resume_gives_this_calls_compression_time(tmp_path, capsys):
    """The issue: after `resume`, "in 8.08 s of compression" was the whole run's. Now the
    summary gives this call's time, and run.json's wall_time_s keeps the whole run's."""
    out = tmp_path / "out"
    common = ["--seed", "4", "--no-figures"]
    assert cli.main(["run", "--out", str(out), "--increments", "20", *common, "--quiet"]) == 0
    meta = json.loads((out / "run.json").read_text())
    meta["wall_time_s"] = 5000.0  # (as if the calls before took that long)
    (out / "run.json").write_text(json.dumps(meta))
    capsys.readouterr()
    assert cli.main(["resume", str(out), "--increments", "30", "--no-figures"]) == 0
    printed = capsys.readouterr().out.splitlines()
    (line,) = [x for x in printed if x.startswith("stopped by increments")]
    seconds = float(line.split(" in ")[-1].removesuffix(" s of compression"))
    meta = json.loads((out / "run.json").read_text())
    assert meta["timings"]["compression_s"] == pytest.approx(seconds, abs=0.01)
    assert 0 <= seconds < 5000 and meta["wall_time_s"] == pytest.approx(5000 + seconds, abs=0.01)


def test_resuming_a_finished_run_changes_nothing(tmp_path, finished):
    out = copy_run(finished, tmp_path / "out")
    before = snapshot(out)
    r = run("resume", str(out))
    assert r.returncode == 0
    assert f"{out} is finished (stopped by until_triangles" in one_line(r.stderr, "fractalcrush:")
    assert snapshot(out) == before
    # a target the run has already met is refused, and changes nothing either
    n = json.loads((out / "run.json").read_text())["final"]["n_triangles"]
    for args, said in [
        (["--until-triangles", "3000"], f"the sample already has {n} triangles"),
        (["--increments", "5"], "the run has made"),
        (["--until-stress", "0.5"], "below the next stress"),
        (["--max-triangles", "9000"], "goes with a new target"),
    ]:
        r = run("resume", str(out), *args)
        assert r.returncode == 2 and said in one_line(r.stderr), args
    assert snapshot(out) == before


# -- warnings and the void ratio -----------------------------------------------------------------
def test_no_fractal_and_a_negative_void_ratio_are_said(tmp_path):
    """The issue's a = 0 to 20,000 triangles: D = 4.9 printed as a dimension and a negative
    void ratio without a word. Now the summary, run.json and the warning say what they are."""
    out = tmp_path / "out"
    r = run("run", "--out", str(out), "--a", "0", "--until-triangles", "20000", "--no-figures")
    assert r.returncode == 0
    warning = one_line(r.stderr, "fractalcrush: warning: eq. (10) drives the void ratio below 0")
    assert "fractal dimension: no fractal range (the slope gives D = " in r.stdout
    meta = json.loads((out / "run.json").read_text())
    fd = meta["final"]["fractal_dimension"]
    assert (
        fd["is_fractal"] is False and fd["dimension"] is None and "outside (0, 2]" in fd["reason"]
    )
    end = meta["final"]["void_ratio_below_zero"]
    rows = np.genfromtxt(out / "history.csv", delimiter=",", names=True)
    first = int(np.flatnonzero(rows["void_ratio"] < 0)[0])
    assert end["increment"] == rows["increment"][first]
    assert (
        end["stress"] == rows["stress"][first]
        and end["void_ratio"] < 0 <= rows["void_ratio"][first - 1]
    )
    assert f"stress {end['stress']:.6g}" in warning
    assert meta["warnings"] == [warning.removeprefix("fractalcrush: warning: ")]


def test_until_void_ratio_ends_the_run_where_asked(tmp_path):
    out, ref = tmp_path / "out", tmp_path / "ref"
    common = ["--quiet", "--no-figures", "--k", "0.002"]
    r = run("run", "--out", str(out), "--until-void-ratio", "0.3", *common)
    assert r.returncode == 0, r.stderr
    meta = json.loads((out / "run.json").read_text())
    assert meta["final"]["stopped_by"] == "until_void_ratio"
    e = np.genfromtxt(out / "history.csv", delimiter=",", names=True)["void_ratio"]
    assert e[-1] <= 0.3 < e[-2]
    # the same run as one stopped by its number of increments
    r = run("run", "--out", str(ref), "--increments", str(meta["final"]["increments"]), *common)
    assert r.returncode == 0
    same_history(out, ref)
    # and it extends: to e = 0, where eq. (10) ends
    r = run("resume", str(out), "--until-void-ratio", "0", "--quiet", "--no-figures")
    assert r.returncode == 0
    assert "fractalcrush: warning: eq. (10) drives" in r.stderr
    e = np.genfromtxt(out / "history.csv", delimiter=",", names=True)["void_ratio"]
    assert e[-1] <= 0 < e[-2]


def test_the_memory_cap_is_one_line(tmp_path):
    out = tmp_path / "out"
    r = run("run", "--out", str(out), "--until-stress", "3", "--max-triangles", "2000", "--quiet")
    assert r.returncode == 0
    assert "memory cap" in one_line(r.stderr, "fractalcrush: warning: stopped at the memory cap")
    assert json.loads((out / "run.json").read_text())["final"]["stopped_by"] == "max_triangles"


# -- run.json on resume: ranges checked before anything is compressed or written (issue 19) ----
@pytest.mark.parametrize(
    "edit,complete,said",
    [
        # resumed as "finished after 50 increments"
        (
            lambda m: m["stopping"].update(until_triangles=-5),
            False,
            "stopping.until_triangles must be [1,",
        ),
        (
            lambda m: m["stopping"].update(increments=0),
            False,
            "stopping.increments must be at least 1",
        ),
        (lambda m: m["stopping"].update(max_triangles=-1), False, "stopping.max_triangles must be"),
        (
            lambda m: m["stopping"].update(until_stress=-1.0),
            False,
            "stopping.until_stress must be a finite",
        ),
        (
            lambda m: m.update(final=5),
            True,
            "final must be a mapping or null, got 5",
        ),  # a traceback
        # failed only after compressing
        (lambda m: m.update(wall_time_s="soon"), False, "wall_time_s must be a finite number"),
        (lambda m: m.update(wall_time_s=-1.0), False, "wall_time_s must be a finite number"),
        (
            lambda m: m.update(checkpoint_every=-3),
            False,
            "checkpoint_every must be an integer >= 0",
        ),
        (lambda m: m.update(complete="yes"), True, "complete must be true or false"),
        (
            lambda m: m["stopping"].update(until_triangles=None),
            False,
            "stopping names no rule",
        ),
    ],
)
def test_a_run_json_out_of_range_is_refused_before_resuming(
    tmp_path, finished, edit, complete, said
):
    out = copy_run(finished, tmp_path / "out")
    meta = json.loads((out / "run.json").read_text())
    edit(meta)
    if not complete:
        meta["complete"] = False
    (out / "run.json").write_text(json.dumps(meta))
    before = snapshot(out)
    r = run("resume", str(out))
    assert r.returncode == 2 and said in one_line(r.stderr), r.stderr
    assert snapshot(out) == before


def test_an_extension_killed_part_way_resumes_to_its_target(tmp_path):
    """The issue: SIGKILL during `resume DIR --until-triangles N`, and the next `resume` said
    "finished" while the checkpoint held part of the extension. The new target is in run.json
    before the compression starts; the resumed extension equals a run made to it in one go."""
    a, b = tmp_path / "pieces", tmp_path / "whole"
    common = ["--seed", "6", "--quiet", "--no-figures", "--checkpoint-every", "5"]
    assert run("run", "--out", str(a), "--until-triangles", "4000", *common).returncode == 0
    first = (a / "checkpoint.fcs").stat().st_ino
    ext = subprocess.Popen(
        [*CMD, "resume", str(a), "--until-triangles", "400000", "--quiet", "--no-figures"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # kill it once part of the extension is in the checkpoint (saved every 5 increments)
    t0 = time.time()
    while (a / "checkpoint.fcs").stat().st_ino == first:
        assert ext.poll() is None, ext.communicate()
        assert time.time() - t0 < 120  # a guard against a hang, not a timing test
        time.sleep(0.002)
    ext.kill()
    ext.communicate()
    assert ext.returncode == -signal.SIGKILL, "the extension ended before it could be killed"
    meta = json.loads((a / "run.json").read_text())
    assert meta["stopping"]["until_triangles"] == 400000 and meta["complete"] is False
    r = run("resume", str(a), "--quiet", "--no-figures")
    assert r.returncode == 0, r.stderr
    assert "is finished" not in r.stderr
    assert run("run", "--out", str(b), "--until-triangles", "400000", *common).returncode == 0
    same_history(a, b)
    ma, mb = (json.loads((p / "run.json").read_text()) for p in (a, b))
    for key in ("stopping", "final", "parameters", "complete"):
        assert ma[key] == mb[key], key


# -- plot and animate of a run folder (issue 28) -----------------------------------------------
def test_special_run_json_is_refused_without_blocking(tmp_path, finished):
    """The issue's run.json a FIFO (plot, resume and animate blocked for ever) or a link to
    /dev/zero (animate grew until killed): each a line naming the file, at once."""
    for i, make in enumerate((os.mkfifo, lambda p: os.symlink("/dev/zero", p))):
        out = copy_run(finished, tmp_path / f"out{i}")
        (out / "run.json").unlink()
        make(out / "run.json")
        for args in (
            ["plot", str(out), "--out", str(tmp_path / "figs")],
            ["resume", str(out)],
            ["animate", str(out), "--out", str(tmp_path / "m.gif"), "--frames", "2"],
        ):
            r = run(*args)
            said = one_line(r.stderr)
            assert r.returncode == 2 and f"{out / 'run.json'} is not a regular file" in said


def test_the_movie_of_a_folder_reads_run_json_by_the_guarded_reader(tmp_path, finished):
    from fractalcrush.plot import movie

    out = copy_run(finished, tmp_path / "out")
    (out / "run.json").unlink()
    os.symlink("/dev/zero", out / "run.json")
    with pytest.raises(ValueError, match="not a regular file"):
        movie.animate(out, frames=2)
    (out / "run.json").unlink()
    (out / "run.json").write_text(json.dumps({"derived": [1, 2]}))
    with pytest.raises(ValueError, match=r"run.json: derived must be a mapping"):
        movie.animate(out, frames=2)


@pytest.fixture(scope="module")
def other_seed(tmp_path_factory):
    out = tmp_path_factory.mktemp("other") / "out"
    r = run("run", "--out", str(out), *SMALL[:-3], "--seed", "5", "--quiet", "--figures", "none")
    assert r.returncode == 0, r.stderr
    return out


@pytest.mark.parametrize("name", ["checkpoint.fcs", "history.npz"])
def test_plot_and_animate_refuse_the_files_of_another_run(tmp_path, finished, other_seed, name):
    """The issue's checkpoint.fcs or history.npz of another seed, drawn with exit 0 where
    `resume` refuses: refused as resume refuses, before anything is drawn."""
    out = copy_run(finished, tmp_path / "out")
    (out / name).write_bytes((other_seed / name).read_bytes())
    before = snapshot(out)
    figures = "12" if name == "checkpoint.fcs" else "13"
    r = run("plot", str(out), "--figures", figures, "--out", str(tmp_path / "figs"))
    assert r.returncode == 2
    assert f"{out / name} is not the run of {out / 'run.json'}: they differ in seed" in one_line(
        r.stderr
    )
    assert not list((tmp_path / "figs").glob("figure*"))
    if name == "checkpoint.fcs":
        r = run("animate", str(out), "--out", str(tmp_path / "m.gif"), "--frames", "2")
        assert r.returncode == 2 and "they differ in seed" in one_line(r.stderr)
        assert not list(tmp_path.glob("m.gif*"))
    assert snapshot(out) == before


def test_a_run_folder_that_cannot_be_written_is_drawn_elsewhere(tmp_path, finished):
    """The issue's read-only run folder, which could not be drawn elsewhere (`cannot write
    DIR/.fractalcrush.lock`). Its lock file cannot be made here (a folder holds its name: the
    tests may run as root, whom a read-only mode does not stop): drawing elsewhere needs no
    lock, drawing into the folder still takes it."""
    out = copy_run(finished, tmp_path / "out")
    (out / ".fractalcrush.lock").mkdir()
    before = snapshot(out)
    r = run("plot", str(out), "--out", str(tmp_path / "figs"), "--figures", "13")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "figs" / "figure13.png").is_file()
    r = run("animate", str(out), "--out", str(tmp_path / "m.gif"), "--frames", "2", "--quiet")
    assert r.returncode == 0, r.stderr
    assert snapshot(out) == before
    r = run("plot", str(out), "--figures", "13")
    assert r.returncode == 2 and "cannot write" in one_line(r.stderr)


def test_outputs_are_checked_before_drawing(tmp_path, finished):
    """The issue's `--out m.gif` that is a folder, which failed after the whole movie and
    left m.gif.part: now at once, and nothing is written."""
    gif = tmp_path / "m.gif"
    gif.mkdir()
    r = run("animate", str(finished), "--out", str(gif), "--frames", "40")
    assert r.returncode == 2 and f"--out {gif} is a folder" in one_line(r.stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.gif"] and not any(gif.iterdir())
    r = run("animate", str(finished), "--out", str(tmp_path / "no" / "m.gif"))
    assert r.returncode == 2 and "does not exist" in one_line(r.stderr)
    figs = tmp_path / "figs"
    (figs / "figure12.png").mkdir(parents=True)
    r = run("plot", str(finished), "--out", str(figs))
    assert r.returncode == 2 and f"--out {figs / 'figure12.png'} is a folder" in one_line(r.stderr)
    assert not (figs / "figure13.png").exists()


@pytest.mark.parametrize(
    "edit,said",
    [
        # the issue's `_write_figures() got an unexpected keyword argument 'zzz'`
        (lambda m: m["derived"].update(zzz=1), "run.json: derived holds zzz"),
        # the issue's `arange: cannot compute length`
        (lambda m: m["derived"].update(e0=1e308), "run.json: derived.e0 must be a void ratio in"),
        (lambda m: m["derived"].update(k="x"), "run.json: derived.k must be a number"),
    ],
)
def test_a_run_json_field_out_of_range_is_named_by_plot(tmp_path, finished, edit, said):
    out = copy_run(finished, tmp_path / "out")
    meta = json.loads((out / "run.json").read_text())
    edit(meta)
    (out / "run.json").write_text(json.dumps(meta))
    for args in (["plot", str(out), "--out", str(tmp_path / "figs")], ["resume", str(out)]):
        r = run(*args)
        assert r.returncode == 2 and said in one_line(r.stderr)


def test_a_damaged_history_is_one_line_from_plot(tmp_path, finished):
    """The issue's truncated history.npz: a traceback and exit 1 from `plot DIR`."""
    out = copy_run(finished, tmp_path / "out")
    data = (out / "history.npz").read_bytes()
    (out / "history.npz").write_bytes(data[: len(data) // 2])
    r = run("plot", str(out), "--figures", "13", "--out", str(tmp_path / "figs"))
    assert r.returncode == 2
    assert f"cannot draw Figure 13: {out / 'history.npz'}" in one_line(r.stderr)


def test_a_scene_key_typo_is_told_the_key_it_resembles(tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text("unitl_triangles = 5000\n")
    r = run("run", "--scene", str(scene), "--out", str(tmp_path / "out"))
    said = one_line(r.stderr)
    assert r.returncode == 2 and "unitl_triangles (did you mean until_triangles?)" in said
