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
    ):
        assert text in r.stdout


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

    monkeypatch.setattr(plot, "VECTOR_LIMIT", 1000)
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
    from fractalcrush.sample import Sample as SampleClass

    monkeypatch.setattr(plot, "VECTOR_LIMIT", 1000)
    made = []
    attach = SampleClass._attach
    monkeypatch.setattr(
        SampleClass, "_attach", lambda self, e: (made.append(weakref.ref(self)), attach(self, e))
    )
    seen = []
    write = cli._write_figures

    def checked(drawn, *args, **kw):
        gc.collect()
        seen.append((type(drawn).__name__, [r() is None for r in made]))
        return write(drawn, *args, **kw)

    monkeypatch.setattr(cli, "_write_figures", checked)
    out = tmp_path / "out"
    assert cli.main(["run", "--out", str(out), "--until-triangles", "3000", "--quiet"]) == 0
    assert seen == [("Picture", [True] * len(made))] and made
    assert (out / "figure12.png").stat().st_size > 0 and (out / "figure13.png").exists()
