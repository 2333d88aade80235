"""Per-triangle materials (the discussion's second scene): `m`, `a` and `sigma0` given per
initial triangle or per square, inherited by the descendants, in both samplers and both
formulations; a uniform sequence is the scalar's run bit for bit; saved and checked on
restore; and a scene file's map in the command line."""

import math
import subprocess
import sys

import numpy as np
import pytest

import fractalcrush as fc
from fractalcrush import Sample, _store

MODES = {
    "paper": {},
    "classes": {"sampler": "classes"},
    "events": {"strength": "quenched"},
    "batches": {"strength": "quenched", "stepping": "increments"},
}

#: The mélange of docs/scenes.md: a checkerboard of two materials, per square [x, y].
CHECKER = np.indices((5, 5)).sum(axis=0) % 2
MELANGE = {"m": np.where(CHECKER, 10.0, 5.0), "a": np.where(CHECKER, 1.0, 4.0)}


def _squares(s: Sample) -> np.ndarray:
    """(column, row) of each initial triangle of a new sample, from its exact vertices."""
    centre = s.vertices(s.leaves()).mean(axis=1)
    i, j = s.grid
    return np.floor(centre * math.sqrt(i * j)).astype(int)


def _ancestors(s: Sample) -> np.ndarray:
    """The initial triangle (element below the grid's count) above every element."""
    parents = s.parents.astype(np.int64)
    first = len(parents) - 2 * (s.n_in_sample - (2 * s.grid[0] * s.grid[1] - len(s.voids)))
    anc = np.arange(len(parents))
    while np.any(anc >= first):
        anc = np.where(anc >= first, parents[anc], anc)
    return anc


def _same_run(x: Sample, y: Sample) -> None:
    hx, hy = x.history, y.history
    np.testing.assert_array_equal(hx.stress, hy.stress)
    np.testing.assert_array_equal(hx.n_triangles, hy.n_triangles)
    np.testing.assert_array_equal(hx.splits, hy.splits)
    np.testing.assert_array_equal(x.parents, y.parents)


@pytest.mark.parametrize("mode", MODES)
def test_a_uniform_sequence_is_the_scalar_bit_for_bit(mode):
    scalar = Sample(seed=3, **MODES[mode])
    sequence = Sample(seed=3, m=[5.0] * 50, a=np.full((5, 5), 4.0), **MODES[mode])
    assert sequence.materials == scalar.materials and sequence.m == 5.0
    scalar.compress(until_triangles=8000)
    sequence.compress(until_triangles=8000)
    _same_run(scalar, sequence)


def test_a_square_map_gives_both_triangles_of_a_square_its_value():
    i, j = 4, 3
    m = np.array([[2.0 + x + 5 * y for y in range(j)] for x in range(i)])
    s = Sample(grid=(i, j), m=m)
    sq = _squares(Sample(grid=(i, j)))
    np.testing.assert_array_equal(s.m, 2.0 + sq[:, 0] + 5 * sq[:, 1])
    assert len(s.materials) == i * j and np.all(np.bincount(s.material_map) == 2)
    # a 1-d sequence is by position: the same values given that way are the same scene
    t = Sample(grid=(i, j), m=list(s.m))
    np.testing.assert_array_equal(t.material_map, s.material_map)


@pytest.mark.parametrize("mode", MODES)
def test_descendants_inherit_and_each_mode_runs(mode, tmp_path):
    s = Sample(seed=2, **MELANGE, **MODES[mode])
    s.compress(until_triangles=6000)
    material = s.material
    anc = _ancestors(s)
    leaves = s.leaves()
    np.testing.assert_array_equal(material[leaves], material[anc[leaves]])
    # the initial triangles carry the map, by position
    initial = np.sort(np.unique(anc[leaves]))
    assert set(material[initial]) == {0, 1}
    # saved and continued: the same run as one that never stopped
    s.save(tmp_path / "m.fcs")
    t = Sample.load(tmp_path / "m.fcs")
    assert t.materials == s.materials
    np.testing.assert_array_equal(t.material_map, s.material_map)
    whole = Sample(seed=2, **MELANGE, **MODES[mode])
    whole.compress(until_triangles=12000)
    t.compress(until_triangles=12000)
    _same_run(whole, t)


def _fracture_probability(s: Sample, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """1 − Ps of eq. (1) for every in-sample triangle with its own material, written here
    independently of the engine, and the triangles' materials."""
    leaves = s.leaves()
    k = s.material[leaves]
    mats = np.array(s.materials)
    m, a, s0 = mats[k, 0], mats[k, 1], mats[k, 2]
    r = s.size_orders[leaves].astype(float)
    c = s.coordination[leaves].astype(float)
    x = 2.0**-r * (sigma / s0) ** m / (c - 2.0) ** a
    return -np.expm1(-x), k


@pytest.mark.parametrize("sampler", ["paper", "classes"])
def test_a_pass_breaks_each_material_as_eq1_says(sampler):
    """Over 40 seeds, the fractures per material in one pass against the sum of each
    triangle's 1 − Ps: |z| < 4 for each material (fixed seeds)."""
    observed, expected, variance = np.zeros(2), np.zeros(2), np.zeros(2)
    for seed in range(40):
        s = Sample(seed=seed, sampler=sampler, **MELANGE)
        sigma = s.initial_stress()
        while s.n_in_sample < 1500:
            s.fracture_pass(sigma)
            sigma *= 1.03
        q, k = _fracture_probability(s, sigma)
        before = np.bincount(s.material[s.leaves()], minlength=2)
        s.fracture_pass(sigma)
        after = np.bincount(s.material[s.leaves()], minlength=2)
        observed += after - before  # each split adds one leaf of its material
        expected += np.bincount(k, weights=q, minlength=2)
        variance += np.bincount(k, weights=q * (1 - q), minlength=2)
    z = (observed - expected) / np.sqrt(variance)
    assert np.all(expected > 50), expected
    assert np.all(np.abs(z) < 4), (observed, expected, z)


def test_quenched_critical_stress_uses_the_triangles_material():
    s = Sample(seed=5, strength="quenched", **MELANGE)
    s.compress(until_triangles=3000)
    mats = s.materials
    for t in s.leaves()[::37]:
        m, a, s0 = mats[s.material[t]]
        r, c = int(s.size_orders[t]), int(s.coordination[t])
        expected = s0 * (s.threshold(t) * (c - 2) ** a * 2.0**r) ** (1 / m)
        assert s.critical_stress(t) == pytest.approx(expected, rel=1e-12)


def test_the_first_stress_is_the_weakest_initial_triangles():
    s = Sample(**MELANGE)
    weak = Sample(m=5.0, a=4.0).initial_stress()
    strong = Sample(m=10.0, a=1.0).initial_stress()
    assert s.initial_stress() == weak < strong
    # with every m = 5 triangle a void, the first stress is that of the m = 10 ones
    five = [p for p, v in enumerate(s.m) if v == 5.0]
    assert Sample(voids=five, **MELANGE).initial_stress() == strong


def test_a_zero_everywhere_skips_coordination_and_changes_no_draw():
    """With a = 0 in every material the engine keeps no co-ordination (tests/scenes.rs checks
    the flag); a = 1e-300 keeps it and changes no probability in floating point, so the runs
    agree, and the numbers computed on demand are the search's."""
    m = np.where(CHECKER, 10.0, 5.0)
    fast, kept = Sample(m=m, a=0.0, seed=7), Sample(m=m, a=1e-300, seed=7)
    fast.compress(until_triangles=4000)
    kept.compress(until_triangles=4000)
    np.testing.assert_array_equal(fast.parents, kept.parents)
    np.testing.assert_array_equal(fast.coordination, kept.coordination)
    mixed = Sample(m=5.0, a=np.where(CHECKER, 4.0, 0.0), seed=7)
    mixed.compress(until_triangles=4000)
    leaves = mixed.leaves()
    np.testing.assert_array_equal(mixed.search_coordination(leaves), mixed.coordination[leaves])


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"m": [5.0] * 49}, ValueError, r"m must have one value per initial triangle: 50"),
        ({"a": np.ones((5, 4))}, ValueError, r"a: a map .* shape \(i, j\) = \(5, 5\)"),
        ({"a": [4.0] * 7 + [-1.0] + [4.0] * 42}, ValueError, r"a must be .*initial triangle 7"),
        ({"m": "5"}, TypeError, "m must be a real number"),
        ({"sigma0": [[1, 2], [3]]}, ValueError, "sigma0"),
        ({"m": np.array([True] * 50)}, TypeError, "m must hold real numbers"),
        ({"m": [5.0] * 49 + [True]}, TypeError, "m must hold real numbers, not bools"),
        ({"grid": (0, 5), "m": [5.0] * 50}, ValueError, "grid columns i"),
    ],
)
def test_bad_materials_name_the_parameter(kwargs, error, match):
    with pytest.raises(error, match=match):
        Sample(**kwargs)


def test_at_most_256_materials():
    sigma0 = np.arange(1.0, 261.0)
    with pytest.raises(ValueError, match="at most 256 distinct"):
        Sample(grid=(13, 10), sigma0=sigma0)
    Sample(grid=(13, 10), sigma0=np.minimum(sigma0, 256.0))


def test_hostile_material_arrays_are_refused():
    s = Sample(**MELANGE)
    s.compress(until_triangles=2000)
    state = _store.state_of(s._engine)
    for field, edit in [
        ("material_map", {"material_map": np.full(50, 2, np.uint8)}),
        ("materials", {"materials": np.array([5.0, 4.0])}),
        ("m", {"materials": np.array([5.0, -4.0, 1.0, 10.0, 1.0, 1.0])}),
        ("material_map", {"material_map": np.zeros(0, np.uint8)}),
    ]:
        hostile = {**state, "arrays": {**state["arrays"], **edit}}
        with pytest.raises(fc.SampleFileError, match=field):
            _store.engine_from(hostile)


def test_a_version_3_file_reads_as_one_material(tmp_path, monkeypatch):
    s = Sample(seed=6, sampler="classes")
    s.compress(until_triangles=4000)
    state = _store.state_of(s._engine)
    gone = ("materials", "material_map", *_store._REPLAY)
    old = {k: v for k, v in state["arrays"].items() if k not in gone}
    monkeypatch.setattr(_store, "VERSION", 3)
    _store.write_state(tmp_path / "v3.fcs", {**state, "version": 3, "arrays": old})
    monkeypatch.undo()
    t = Sample.load(tmp_path / "v3.fcs")
    assert t.materials == s.materials
    s.compress(until_triangles=8000)
    t.compress(until_triangles=8000)
    _same_run(s, t)


SCENE = """
grid = [3, 2]
until_triangles = 400
material_map = ["AAB", "ABB"]
[materials.A]
m = 5
[materials.B]
m = 10
a = 1
"""


def test_a_scene_file_map_is_drawn_top_row_first(tmp_path):
    (tmp_path / "scene.toml").write_text(SCENE)
    out = tmp_path / "out"
    subprocess.run(
        [sys.executable, "-m", "fractalcrush", "run", "--scene", str(tmp_path / "scene.toml")]
        + ["--out", str(out), "--quiet", "--figures", "none"],
        check=True,
        capture_output=True,
    )
    s = Sample.load(out / "checkpoint.fcs")
    sq = _squares(Sample(grid=(3, 2)))
    # top row (y = 1) "AAB", base row (y = 0) "ABB"; A has the run's a = 4
    b = np.array([["ABB", "AAB"][y][x] == "B" for x, y in sq])
    np.testing.assert_array_equal(s.m, np.where(b, 10.0, 5.0))
    np.testing.assert_array_equal(s.a, np.where(b, 1.0, 4.0))


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('material_map = ["AAB", "ABB"]\n', r"\[materials\] must name"),
        ("[materials.A]\nm = 5\n", "needs a material_map"),
        ('material_map = ["AA", "AB"]\n[materials.A]\nm = 5\n', "must be 2 strings"),
        ('material_map = ["AAC", "ABB"]\n[materials.A]\n[materials.B]\n', "uses 'C'"),
        ('material_map = ["AAA", "AAA"]\n[materials.A]\nq = 1\n', "sets q; allowed"),
        ('material_map = ["AAA", "AAA"]\n[materials.A]\nm = "x"\n', "m must be a finite number"),
        (
            'material_map = ["AAA", "AAA"]\n[materials.A]\nm = nan\n',
            "material A: m must be a finite",
        ),
        ('[materials.A]\nm = 5\nmaterial_map = ["AAA", "AAA"]\n', "put it above the"),
    ],
)
def test_bad_scene_materials_are_one_line(tmp_path, text, match):
    (tmp_path / "scene.toml").write_text("grid = [3, 2]\n" + text)
    p = subprocess.run(
        [sys.executable, "-m", "fractalcrush", "run", "--scene", str(tmp_path / "scene.toml")]
        + ["--out", str(tmp_path / "out"), "--quiet"],
        capture_output=True,
        text=True,
    )
    assert p.returncode != 0
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert __import__("re").search(match, lines[0]), lines[0]


def test_figures_of_a_melange_name_its_materials():
    from fractalcrush import plot

    s = Sample(seed=1, sigma0=np.where(CHECKER, 2.0, 1.0), **MELANGE)
    h = s.compress(until_triangles=3000)
    fig = plot.figure12(s)
    title = fig.axes[0].get_title()
    assert "2 materials: m = 5, a = 4, σ0 = 1; m = 10, a = 1, σ0 = 2" in title
    # the stress unit of the figures is the least sigma0
    assert f"{h.stress[-1] / 1.0:.3g}" in title
    fig13 = plot.figure13(h)
    summary = " ".join(t.get_text() for ax in fig13.axes for t in ax.texts)
    assert "5 × 5 grid, 2 materials: m = 5, a = 4, σ0 = 1; m = 10, a = 1, σ0 = 2, seed 1" in summary


def test_titles_name_each_set_and_leave_out_the_voids():
    from fractalcrush import plot

    s = Sample(grid=(2, 2), sigma0=[1e-6] + [1.0] * 3 + [2.0] * 4, voids=[0], seed=1)
    h = s.compress(until_triangles=500)
    title = plot.figure12(s).axes[0].get_title()
    # the void's σ0 enters neither the list of materials nor the stress unit
    assert "2 materials: m = 5, a = 4, σ0 = 1; m = 5, a = 4, σ0 = 2" in title
    assert f"{h.stress[-1] / 1.0:.3g}" in title
    one = Sample(grid=(2, 2), sigma0=[1e-6] + [1.0] * 7, voids=[0])
    one.compress(until_triangles=200)
    assert "1 material: m = 5, a = 4," in plot.figure12(one).axes[0].get_title()


def test_a_picture_refuses_arguments_it_cannot_honour():
    from fractalcrush import plot

    s = Sample(**MELANGE)
    s.compress(until_triangles=1000)
    with pytest.raises(ValueError, match="extent: a Picture brings its own"):
        plot.fracture_pattern(plot.Picture.of(s, pixels=50), extent=(0, 0.5, 0, 0.5))


def test_a_saved_map_of_the_wrong_length_is_named():
    s = Sample(**MELANGE)
    state = _store.state_of(s._engine)
    short = {
        **state,
        "arrays": {**state["arrays"], "material_map": state["arrays"]["material_map"][:-1]},
    }
    with pytest.raises(fc.SampleFileError, match="material_map: 49 entries for the 50"):
        _store.engine_from(short)
