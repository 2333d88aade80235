"""Scene files: `fractalcrush run --scene scene.toml` sets the grid, the boundary, the voids and
any run option; the command line wins; the scene is kept in run.json and its model in the
sample file."""

import json
import os
import subprocess

import pytest
from test_cli import CMD

from fractalcrush import Sample
from fractalcrush.cli import main

SCENE = """
grid = [3, 4]
boundary = "periodic"
voids = [0, 5]
m = 6.0
seed = 3
until_triangles = 600
sampler = "classes"
"""


def test_a_scene_file_sets_the_run(tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    out = tmp_path / "run"
    argv = ["run", "--scene", str(scene), "--a", "3", "--out", str(out), "--no-figures"]
    assert main([*argv, "--quiet"]) == 0
    run = json.loads((out / "run.json").read_text())
    p = run["parameters"]
    assert (p["grid"], p["boundary"], p["voids"], p["m"], p["seed"]) == (
        [3, 4],
        "periodic",
        [0, 5],
        6.0,
        3,
    )
    assert p["a"] == 3.0 and p["sampler"] == "classes"  # the command line wins
    assert run["stopping"]["until_triangles"] == 600
    assert run["scene"]["table"]["voids"] == [0, 5]
    s = Sample.load(out / "checkpoint.fcs")
    assert (s.grid, s.boundary, s.voids) == ((3, 4), "periodic", (0, 5))


def test_a_bad_scene_is_one_line_and_status_2(tmp_path, capsys):
    out = tmp_path / "run"
    for text, said in [
        ("colour = 1\n", "colour"),
        ('boundary = "torus"\n', "boundary"),
        ("grid = [1, 2, 3, 4]\n", "grid"),  # ([i, j, k] is a block of cubes)
        ("m = [\n", "not TOML"),
        ("voids = [50]\n", "voids"),
        ("help = true\n", "sets help, which are not options of run"),
    ]:
        scene = tmp_path / "bad.toml"
        scene.write_text(text)
        assert main(["run", "--scene", str(scene), "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert said in err and len(err.strip().splitlines()) == 1, err


# -- everything checked before anything is written (issue 19) ----------------------------------
@pytest.mark.parametrize(
    "text,said",
    [
        ('grid = "3by4"\n', "grid must look like 5x5, got '3by4' (or 5x5x5 for a block of cubes)"),
        ("until_triangles = 3000.5\n", "until_triangles must be an integer, got 3000.5"),
        ("dpi = 100000\n", "dpi must be in [20, 2400] dots per inch, got 100000"),
        ("dpi = 1\n", "dpi must be in [20, 2400]"),
        ("dpi = -5\n", "dpi must be in [20, 2400]"),
        ("dpi = 150.5\n", "dpi must be an integer in [20, 2400]"),
        ('seed = "abc"\n', "seed must be an integer, got 'abc'"),
        ("max_passes = true\n", "max_passes must be an integer, got True"),
        ('m = "five"\n', "m must be a number"),
        ('format = "gif"\n', "format must be one of ['pdf', 'png', 'svg']"),
        ('figures = "14"\n', "figures expected 12, 13, 12,13 or none"),
        ("until_triangles = -5\n", "key until_triangles: --until-triangles must be in [1,"),
        ("increments = 0\n", "key increments: --increments must be at least 1"),
        ("sigma0 = 1e-300\n", "first stress"),
        ("m = 0\n", "key m: m must be"),
        (
            'grid = [2, 1]\nmaterial_map = ["AB"]\n[materials.A]\nm = 5\n[materials.B]\nm = -1\n',
            "key [materials]: m must be a finite number in (0, 1000], got -1 (initial triangle",
        ),
        ("a = " + "[" * 5000 + "]" * 5000 + "\n", "nest too deeply"),
        ("\ufeffm = [\n", "is not TOML"),
        (b"m = 5\xff\n", "is not UTF-8 text (byte 5"),
    ],
)
def test_a_bad_scene_value_is_one_line_naming_file_and_key_before_writing(tmp_path, text, said):
    """The issue: `grid = "3by4"` was a traceback; until_triangles 3000.5 and dpi 100000, 1 or
    -5 failed after run.json and the checkpoint were written; `invalid literal for int()`."""
    scene = tmp_path / "bad.toml"
    (scene.write_bytes if isinstance(text, bytes) else scene.write_text)(text)
    out = tmp_path / "run"
    r = subprocess.run(
        [*CMD, "run", "--scene", str(scene), "--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 2
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith(f"fractalcrush: error: the scene {scene}") and said in line, line
    assert not out.exists()


def test_a_command_line_mistake_is_not_blamed_on_the_scene(tmp_path, capsys):
    """A scene's one-letter key (a = 4) is not named for an error that only contains the
    letter ("factor must be a finite number ...")."""
    scene = tmp_path / "a.toml"
    scene.write_text("a = 4\nuntil_triangles = 500\n")
    out = tmp_path / "run"
    for bad, said in [
        (["--factor", "0.5"], "fractalcrush: error: factor must be a finite number in (1, 100]"),
        (["--until-stress", "0.1"], "fractalcrush: error: --until-stress 0.1 is below"),
    ]:
        assert main(["run", "--scene", str(scene), "--out", str(out), "--quiet", *bad]) == 2
        assert capsys.readouterr().err.startswith(said)
    scene.write_text("a = -1\n")
    assert main(["run", "--scene", str(scene), "--out", str(out), "--quiet"]) == 2
    assert "the scene" in capsys.readouterr().err and not out.exists()


def test_a_utf8_bom_is_read_as_the_editor_meant(tmp_path):
    scene = tmp_path / "bom.toml"
    scene.write_bytes(b"\xef\xbb\xbfuntil_triangles = 500\nseed = 4\n")
    out = tmp_path / "run"
    assert main(["run", "--scene", str(scene), "--out", str(out), "--quiet", "--no-figures"]) == 0
    run = json.loads((out / "run.json").read_text())
    assert run["seed"] == 4 and run["stopping"]["until_triangles"] == 500


def test_special_files_are_refused_without_blocking(tmp_path, capsys):
    """The issue: a FIFO blocked for ever, /dev/zero read until the memory ran out."""
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * (1 << 20) + "\n")
    for path, said in [
        (fifo, "is not a regular file"),
        ("/dev/zero", "is not a regular file"),
        (tmp_path, "is a folder"),
        (big, "a TOML file of at most 1,048,576 bytes"),
        (tmp_path / "absent.toml", "cannot read the scene"),
    ]:
        out = tmp_path / "run"
        assert main(["run", "--scene", str(path), "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and said in err, err
        assert not out.exists()


def test_figures_dpi_and_format_in_a_scene_are_honoured(tmp_path):
    """The issue: `figures` in a scene was ignored."""
    scene = tmp_path / "scene.toml"
    scene.write_text('until_triangles = 600\nfigures = [13]\nformat = "svg"\ndpi = 50\n')
    out = tmp_path / "run"
    assert main(["run", "--scene", str(scene), "--out", str(out), "--quiet"]) == 0
    assert {p.name for p in out.glob("figure*")} == {"figure13.svg"}
    scene.write_text('until_triangles = 600\nfigures = "none"\n')
    assert main(["run", "--scene", str(scene), "--out", str(out), "--quiet", "--force"]) == 0
    assert not list(out.glob("figure*"))


def test_command_line_values_equal_to_the_defaults_win_over_the_scene(tmp_path):
    """The issue: `--m 5` (the default) lost to the scene's m = 6, and `--figures 12,13`
    to its figures."""
    scene = tmp_path / "scene.toml"
    scene.write_text("until_triangles = 600\nm = 6.0\nseed = 3\nfigures = []\ngrid = [3, 4]\n")
    out = tmp_path / "run"
    argv = ["run", "--scene", str(scene), "--out", str(out), "--quiet"]
    assert main([*argv, "--m", "5", "--seed", "0", "--figures", "12,13", "--grid", "5x5"]) == 0
    run = json.loads((out / "run.json").read_text())
    assert (run["parameters"]["m"], run["seed"], run["parameters"]["grid"]) == (5.0, 0, [5, 5])
    assert {p.name for p in out.glob("figure*")} == {"figure12.png", "figure13.png"}
