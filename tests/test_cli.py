"""The command line end to end, in temporary folders."""

import csv
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import fractalcrush

CMD = [sys.executable, "-m", "fractalcrush"]


def run(*args, **kw):
    return subprocess.run([*CMD, *args], capture_output=True, text=True, timeout=300, **kw)


def test_run_writes_every_output(tmp_path):
    out = tmp_path / "out"
    r = run("run", "--out", str(out), "--until-triangles", "4000", "--seed", "3", "--grid", "6x4")
    assert r.returncode == 0, r.stderr
    names = {p.name for p in out.iterdir()}
    assert {"figure12.png", "figure13.png", "history.csv", "history.npz", "run.json"} <= names
    assert "checkpoint.fcs" in names
    meta = json.loads((out / "run.json").read_text())
    assert meta["parameters"]["grid"] == [6, 4] and meta["seed"] == 3
    assert meta["package_version"] == fractalcrush.__version__
    assert meta["complete"] is True and meta["wall_time_s"] > 0
    final = meta["final"]
    assert final["n_triangles"] >= 4000 and final["stopped_by"] == "until_triangles"
    assert sum(final["counts_by_size_order"]) == final["n_triangles"]
    saved = fractalcrush.Sample.load(out / "checkpoint.fcs")
    assert final["counts_by_size_order"] == saved.counts_by_order().tolist()
    assert final["fractal_dimension"]["is_fractal"] is True
    assert 0 < final["fractal_dimension"]["dimension"] <= 2
    with open(out / "history.csv") as fh:
        rows = list(csv.DictReader(fh))
    # row 0 is the initial sample, unloaded: 48 triangles of order 0, e = e0, U_c = 1
    assert len(rows) == final["increments"] + 1
    first = rows[0]
    assert (first["increment"], first["stress"], first["n_triangles"]) == ("0", "0.0", "48")
    assert float(first["void_ratio"]) == 0.7 and float(first["uniformity_coefficient"]) == 1.0
    assert first["fractured"] == "0" and first["splits_r0"] == "0"
    for col in ("stress", "n_triangles", "passes", "void_ratio", "uniformity_coefficient"):
        assert col in rows[0]
    assert int(rows[-1]["n_triangles"]) == final["n_triangles"]
    assert [int(r["increment"]) for r in rows] == list(range(len(rows)))
    npz = np.load(out / "history.npz")
    assert npz["splits"].shape[0] == final["increments"]
    np.testing.assert_allclose(npz["stress"], [float(r["stress"]) for r in rows[1:]])
    assert "results in" in r.stdout
    assert not (out / ".fractalcrush.lock").exists()  # released at the end


def test_no_command_names_the_commands():
    r = run()
    assert r.returncode == 2
    last = r.stderr.strip().splitlines()[-1]
    assert "required: {run,resume,plot,sweep,animate,export,calibrate}" in last


def test_help_gives_units_and_defaults():
    r = run("run", "--help")
    assert r.returncode == 0
    for text in (
        "--grid",
        "--m",
        "--a",
        "--seed",
        "--until-triangles",
        "--tolerance",
        "--factor",
        "--k",
        "--e0",
        "default: 0.02",
        "default: 1.01",
        "default: 5x5",  # as the option is written, not as a Python tuple
        "in (0, 1)",  # --initial-survival's range
    ):
        assert text in " ".join(r.stdout.split())  # (argparse wraps lines anywhere)


@pytest.mark.parametrize(
    "args",
    [
        ["run", "--grid", "5y5"],
        ["run", "--m", "-1"],
        ["run", "--a", "nan"],
        ["run", "--tolerance", "2"],
        ["run", "--until-triangles", "many"],
        ["run", "--k", "-3"],
        ["launch"],
        ["resume", "/nonexistent/folder"],
    ],
)
def test_bad_arguments_exit_2_with_one_line(args):
    r = run(*args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fractalcrush")
    assert "Traceback" not in r.stderr


def wait_for(path, proc, timeout=60):
    t0 = time.time()
    while not path.exists():
        assert proc.poll() is None, "the run ended before its first checkpoint"
        assert time.time() - t0 < timeout
        time.sleep(0.002)


SCENE = ["--until-triangles", "400000", "--seed", "5", "--no-figures", "--quiet"]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("straight")
    r = run("run", "--out", str(out), *SCENE)
    assert r.returncode == 0, r.stderr
    return np.load(out / "history.npz")


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_interrupted_and_resumed_equals_uninterrupted(tmp_path, uninterrupted, sig):
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [*CMD, "run", "--out", str(out), "--checkpoint-every", "10", *SCENE],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    wait_for(out / "checkpoint.fcs", proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and "fractalcrush resume" in err
        assert "Traceback" not in err
    else:
        assert proc.returncode == -signal.SIGKILL
    meta = json.loads((out / "run.json").read_text())
    assert meta["complete"] is False  # the kill landed mid-run
    r = run("resume", str(out), "--no-figures", "--quiet")
    assert r.returncode == 0, r.stderr
    resumed = np.load(out / "history.npz")
    for name in ("stress", "n_triangles", "passes", "splits", "hit_max_passes"):
        np.testing.assert_array_equal(resumed[name], uninterrupted[name], err_msg=name)
    assert json.loads((out / "run.json").read_text())["complete"] is True


def test_module_and_console_script_agree(tmp_path):
    exe = os.path.join(os.path.dirname(sys.executable), "fractalcrush")
    if not os.path.exists(exe):
        pytest.fail("the console script fractalcrush is not installed beside python")
    script = subprocess.run([exe, "run", "--help"], capture_output=True, text=True)
    module = run("run", "--help")
    assert script.returncode == module.returncode == 0
    assert script.stdout == module.stdout and "--until-triangles" in script.stdout


# -- figure options ------------------------------------------------------------------------------
def test_figures_format_and_dpi(tmp_path):
    from PIL import Image

    def size(path):
        with Image.open(path) as im:
            return im.size

    out = tmp_path / "out"
    args = ("--until-triangles", "3000", "--seed", "1")
    r = run("run", "--out", str(out), *args, "--figures", "13", "--format", "svg", "--quiet")
    assert r.returncode == 0, r.stderr
    names = {p.name for p in out.iterdir()}
    assert "figure13.svg" in names and not {n for n in names if n.startswith("figure12")}
    assert (out / "figure13.svg").read_text().lstrip().startswith("<?xml")
    r = run("run", "--out", str(out), *args, "--figures", "12", "--dpi", "40", "--force")
    assert r.returncode == 0, r.stderr
    assert "figure13.svg" not in {p.name for p in out.iterdir()}  # --force: the old run goes
    small = size(out / "figure12.png")
    r = run("run", "--out", str(out), *args, "--figures", "12", "--dpi", "80", "--force")
    assert r.returncode == 0, r.stderr
    big = size(out / "figure12.png")
    assert big[0] == pytest.approx(2 * small[0], rel=0.02)
    # the summary says how long each stage took, and run.json keeps it
    assert "outputs written in" in r.stdout and "figures" in r.stdout
    timings = json.loads((out / "run.json").read_text())["timings"]
    assert set(timings) == {"compression_s", "checkpoint_s", "history_s", "figures_s"}
    assert timings["compression_s"] > 0 and timings["figures_s"] > 0
    for none in (["--figures", "none"], ["--no-figures"]):
        r = run("run", "--out", str(out), *args, *none, "--force", "--quiet")
        assert r.returncode == 0, r.stderr
        assert not {p.name for p in out.iterdir() if p.name.startswith("figure")}


@pytest.mark.parametrize(
    "bad", [["--figures", "14"], ["--figures", ""], ["--dpi", "5"], ["--format", "jpg"]]
)
def test_bad_figure_options_are_one_line(tmp_path, bad):
    r = run("run", "--out", str(tmp_path / "out"), *bad)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0] and bad[0] in lines[0]
    assert not (tmp_path / "out").exists()


def test_a_vector_format_above_the_vector_limit_says_it_embeds_a_picture(
    tmp_path, monkeypatch, capsys
):
    from fractalcrush import cli, plot

    monkeypatch.setattr(plot.pattern, "VECTOR_LIMIT", 1000)
    out = tmp_path / "out"
    args = ["--until-triangles", "3000", "--quiet", "--format", "pdf", "--figures", "12"]
    assert cli.main(["run", "--out", str(out), *args]) == 0
    err = capsys.readouterr().err
    assert "figure12.pdf shows" in err and "embedded picture" in err
    assert (out / "figure12.pdf").read_bytes()[:5] == b"%PDF-"


def test_a_run_drawn_as_a_picture_releases_its_sample_before_drawing(tmp_path, monkeypatch):
    """Above the vector limit Figure 12 is drawn from a `plot.Picture`, and the sample (its
    arrays) is gone before matplotlib draws anything: the figures add no memory to the
    sample's (benches/large_run.py measures the peak)."""
    import gc
    import weakref

    from fractalcrush import cli, plot
    from fractalcrush.cli import run as run_command
    from fractalcrush.sample import Sample as SampleClass

    monkeypatch.setattr(plot.pattern, "VECTOR_LIMIT", 1000)
    made = []
    attach = SampleClass._attach
    monkeypatch.setattr(
        SampleClass, "_attach", lambda self, e: (made.append(weakref.ref(self)), attach(self, e))
    )
    seen = []
    write = run_command._write_figures

    def checked(drawn, *args, **kw):
        gc.collect()
        seen.append((type(drawn).__name__, [r() is None for r in made]))
        return write(drawn, *args, **kw)

    monkeypatch.setattr(run_command, "_write_figures", checked)
    out = tmp_path / "out"
    assert cli.main(["run", "--out", str(out), "--until-triangles", "3000", "--quiet"]) == 0
    assert seen == [("Picture", [True] * len(made))] and made
    assert (out / "figure12.png").stat().st_size > 0 and (out / "figure13.png").exists()


# -- plot: a run's figures again, without re-running ---------------------------------------
def made_run(factory, name, *args):
    """A finished run of 3000 triangles in a new folder of the module's (`tmp_path_factory`)."""
    out = factory.mktemp(name) / "out"
    r = run("run", "--out", str(out), "--until-triangles", "3000", "--quiet", *args)
    assert r.returncode == 0, r.stderr
    return out


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    return made_run(tmp_path_factory, "finished", "--seed", "5")


def copy_of(folder, into):
    import shutil

    shutil.copytree(folder, into)
    return into


def test_plot_redraws_a_runs_figures_as_the_run_drew_them(tmp_path, finished_run):
    out = copy_of(finished_run, tmp_path / "run")
    for name in ("figure12.png", "figure13.png"):
        (out / name).unlink()
    record = (out / "run.json").read_bytes()
    r = run("plot", str(out))
    assert r.returncode == 0, r.stderr
    assert "drew figure12.png, figure13.png" in r.stdout
    # the same figures as the run's, to the byte: Figure 12 from checkpoint.fcs, Figure 13
    # from history.npz with run.json's K and e0
    for name in ("figure12.png", "figure13.png"):
        assert (out / name).read_bytes() == (finished_run / name).read_bytes(), name
    assert (out / "run.json").read_bytes() == record  # nothing else is touched
    assert not (out / ".fractalcrush.lock").exists()


def test_plot_format_dpi_figures_and_another_folder(tmp_path, finished_run):
    from PIL import Image

    out = copy_of(finished_run, tmp_path / "run")
    other = tmp_path / "elsewhere"
    r = run("plot", str(out), "--figures", "13", "--format", "pdf", "--out", str(other))
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in other.iterdir()) == ["figure13.pdf"]
    assert (other / "figure13.pdf").read_bytes()[:5] == b"%PDF-"
    assert "figure13.pdf" not in {p.name for p in out.iterdir()}
    r = run("plot", str(out), "--figures", "12", "--dpi", "40", "--out", str(other), "--quiet")
    assert r.returncode == 0 and r.stdout == ""
    with Image.open(other / "figure12.png") as im:
        assert im.size == (280, 280)  # 7 inches at 40 dpi


@pytest.mark.parametrize(
    "case,said",
    [
        ("missing", "no such folder"),
        ("file", "is a file, not the folder of a run"),
        ("empty", "holds no run.json: not the output folder of a run"),
        ("no-history", "holds no history.npz, from which Figure 13 is drawn"),
        ("no-checkpoint", "holds no checkpoint.fcs, from which Figure 12 is drawn"),
        ("bad-history", "cannot draw Figure 13"),
        ("none", "--figures none draws nothing"),
    ],
)
def test_plot_of_what_is_not_a_run_is_one_line(tmp_path, finished_run, case, said):
    target = tmp_path / "target"
    extra = []
    if case == "file":
        target.write_text("x")
    elif case == "empty":
        target.mkdir()
    elif case != "missing":
        copy_of(finished_run, target)
        if case == "no-history":
            (target / "history.npz").unlink()
        elif case == "no-checkpoint":
            (target / "checkpoint.fcs").unlink()
        elif case == "bad-history":
            np.savez(target / "history.npz", x=np.arange(2))
        else:
            extra = ["--figures", "none"]
    r = run("plot", str(target), *extra)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fractalcrush"), r.stderr
    assert said in lines[0] and "Traceback" not in r.stderr


def test_resume_of_a_finished_run_redraws_the_figures_asked_for(tmp_path, finished_run):
    out = copy_of(finished_run, tmp_path / "run")
    record = (out / "run.json").read_bytes()
    r = run("resume", str(out), "--figures", "13", "--format", "pdf")
    assert r.returncode == 0, r.stderr
    assert "is finished" in r.stderr and "redrew figure13.pdf" in r.stderr
    assert (out / "figure13.pdf").read_bytes()[:5] == b"%PDF-"
    assert (out / "run.json").read_bytes() == record
    # with no figure option (or --no-figures) it changes nothing, and says how to redraw
    for none in ([], ["--no-figures"]):
        r = run("resume", str(out), *none)
        assert r.returncode == 0
        assert "nothing changed" in r.stderr and f"fractalcrush plot {out}" in r.stderr


def test_running_again_on_a_finished_run_advises_force_not_resume(tmp_path, finished_run):
    out = copy_of(finished_run, tmp_path / "run")
    r = run("run", "--out", str(out), "--until-triangles", "3000", "--seed", "5")
    assert r.returncode == 2
    line = r.stderr.strip()
    assert "holds a finished run" in line and "--force" in line
    assert f"fractalcrush resume {out} --until-triangles N" in line
    assert "continue it with" not in line
    # an unfinished run is still advised to resume
    meta = json.loads((out / "run.json").read_text())
    meta["complete"] = False
    (out / "run.json").write_text(json.dumps(meta))
    r = run("run", "--out", str(out), "--until-triangles", "3000", "--seed", "5")
    assert r.returncode == 2 and f"continue it with `fractalcrush resume {out}`" in r.stderr


# -- the small ones ------------------------------------------------------------------------
def test_until_triangles_takes_integer_valued_floats(tmp_path):
    out = tmp_path / "out"
    r = run("run", "--out", str(out), "--until-triangles", "3e3", "--no-figures", "--quiet")
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "run.json").read_text())["stopping"]["until_triangles"] == 3000
    for bad, said in [("5.5e0", "not a whole number"), ("lots", "expected an integer")]:
        r = run("run", "--out", str(tmp_path / "o2"), "--until-triangles", bad)
        assert r.returncode == 2
        line = r.stderr.strip()
        assert "--until-triangles" in line and said in line and len(line.splitlines()) == 1


def test_resume_help_names_no_option_resume_does_not_take():
    r = run("resume", "--help")
    assert r.returncode == 0
    assert "--k" not in r.stdout and "--e0" not in r.stdout
    assert "the run's K and e0" in " ".join(r.stdout.split())
    r = run("run", "--help")
    text = " ".join(r.stdout.split())
    assert "counted from its start" in text and "(--k, --e0)" in text


def test_the_main_job_imports_matplotlib_only_for_what_it_draws(tmp_path):
    code = (
        "import sys\n"
        "from fractalcrush.cli import main\n"
        "figures = sys.argv[2]\n"
        "rc = main(['run', '--out', sys.argv[1], '--until-triangles', '800', '--quiet',\n"
        "           '--figures', figures])\n"
        "assert rc == 0\n"
        "mpl = sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib')\n"
        "print(len(mpl), 'matplotlib.pyplot' in mpl, 'matplotlib._mathtext' in mpl)\n"
    )
    out = {}
    for figures in ("none", "12,13"):
        r = subprocess.run(
            [sys.executable, "-c", code, str(tmp_path / figures), figures],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert r.returncode == 0, r.stderr
        out[figures] = r.stdout.split()
    assert out["none"] == ["0", "False", "False"]  # no matplotlib at all
    count, pyplot, _ = out["12,13"]
    assert int(count) > 0 and pyplot == "False"  # the figures need no pyplot


def test_the_main_job_bench_runs_both_sides_and_prints_medians():
    bench = os.path.join(os.path.dirname(__file__), "..", "benches", "main_job.py")
    options = ["--runs", "1", "--before", "HEAD", "--", "--until-triangles", "800"]
    r = subprocess.run([sys.executable, bench, *options], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith("python -m fractalcrush run --until-triangles 800")
    for side in ("before", "now"):
        (line,) = [ln for ln in lines if ln.strip().startswith(f"{side}:")]
        for key in ("wall_s", "cpu_s", "compression_s", "figures_s"):
            assert key in line
    assert "ratio: wall" in lines[-1]


def test_the_main_job_bench_times_each_step():
    bench = os.path.join(os.path.dirname(__file__), "..", "benches", "main_job.py")
    r = subprocess.run(
        [sys.executable, bench, "--steps", "--runs", "1"], capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    named = [line.split(":")[0].strip() for line in r.stdout.splitlines()[1:]]
    assert named == ["import_matplotlib", "compression", "figure12", "figure13"]


def test_a_figure_that_fails_to_draw_is_one_line_and_the_run_not_complete(
    tmp_path, capsys, monkeypatch
):
    """Figure 13 is drawn after Figure 12: its failure is one line, exit status 2, and run.json
    says the run is not complete; Figure 12 is written, and no temporary file is left."""
    from fractalcrush import cli, plot

    def broken(*args, **kw):
        raise ValueError("the history is\nbroken")

    monkeypatch.setattr(plot, "figure13", broken)
    rc = cli.main(["run", "--out", str(tmp_path / "out"), "--until-triangles", "800"])
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["fractalcrush: error: the history is broken"] and rc == 2
    assert json.loads((tmp_path / "out" / "run.json").read_text())["complete"] is False
    assert (tmp_path / "out" / "figure12.png").is_file()
    assert not list((tmp_path / "out").glob(".figure13*"))  # no temporary file left
