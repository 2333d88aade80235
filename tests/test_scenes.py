"""Scene files: `fractalcrush run --scene scene.toml` sets the grid, the boundary, the voids and
any run option; the command line wins; the scene is kept in run.json and its model in the
sample file."""

import json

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
        ("grid = [1, 2, 3]\n", "grid"),
        ("m = [\n", "not TOML"),
        ("voids = [50]\n", "voids"),
    ]:
        scene = tmp_path / "bad.toml"
        scene.write_text(text)
        assert main(["run", "--scene", str(scene), "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert said in err and len(err.strip().splitlines()) == 1, err
