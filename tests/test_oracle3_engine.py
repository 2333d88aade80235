"""The 3-D engine (`Sample(grid=(i, j, k))`) against the independent oracle of tests/oracle3.py:
co-ordination numbers and neighbours equal to the exact geometric count after some 10^4 random
splits over grids from 1 × 1 × 1 to 4 × 4 × 4, with walls and on a torus, and after
compressions in every formulation; every leaf's vertices equal to the oracle's own bisection of
the same tree; the leaves tiling the block."""

import json

import numpy as np
import oracle3
import pytest

from fractalcrush import Sample, cli, sections
from fractalcrush.plot import figure12_sections

#: Flag of an in-sample element (F[] of the paper's arrays).
IN_SAMPLE = 1


def _cube_side(s: Sample) -> float:
    """The side of the initial grid's cubes, from the vertices: the leaves tile the block,
    whose corner is at the origin, so their largest coordinates are its extent."""
    extent = s.vertices().max(axis=(0, 1))
    side = extent / np.asarray(s.grid, dtype=float)
    assert side[0] == side[1] == side[2], extent
    return float(side[0])


class Oracle:
    """A sample's leaves in the oracle's integers, and the oracle's own bisection of the
    sample's tree: each element's vertices from its parent's by `oracle3.bisect`, starting
    from the initial tetrahedra (which must be the Kuhn tetrahedra of the block's cubes)."""

    #: Vertices kept in units of 2^-DEPTH of a cube's side: exact for 3 DEPTH bisections.
    DEPTH = 24

    def __init__(self, fresh: Sample):
        self.grid = tuple(fresh.grid)
        self.side = _cube_side(fresh)
        self.boundary = fresh.boundary
        leaves = fresh.leaves().astype(np.int64)
        assert (fresh.size_orders[leaves] == 0).all()
        v, unit = oracle3.integer_vertices(fresh.vertices(), self.side)
        assert unit == 1, "the initial tetrahedra's vertices are not the cubes' corners"
        # the same tetrahedra as the oracle's six per cube, each cube the mirror image of its
        # neighbours as bisection from a master makes them (which diagonal the first cube
        # has follows from the engine's master; the vertex order, derived from it too, is
        # checked by the children below)
        first = int(np.flatnonzero((v.min(axis=1) == 0).all(axis=1))[0])
        signs = tuple(int(x) for x in np.sign(v[first, 3] - v[first, 0]))
        assert (np.abs(v[:, 3] - v[:, 0]) == 1).all(), "x0–x3 is not a cube's diagonal"
        mine = oracle3.kuhn_block(self.grid, 1, signs, reflected=True)
        as_sets = sorted(tuple(sorted(map(tuple, t))) for t in v.tolist())
        assert as_sets == sorted(tuple(sorted(t)) for t in mine)
        scale = 1 << self.DEPTH
        self.tets = {
            int(e): tuple(tuple(scale * x for x in p) for p in t)
            for e, t in zip(leaves, v.tolist(), strict=True)
        }

    def follow(self, s: Sample) -> None:
        """Extend the oracle's bisection over every element `s` has split since (by its
        children arrays), and check the leaves' vertices equal the engine's."""
        c0, c1, r = s.children0, s.children1, s.size_orders
        todo = list(self.tets)
        while todo:
            e = todo.pop()
            if c0[e] == 0:
                continue
            a, b = oracle3.bisect(self.tets[e], oracle3.tag_of_order(int(r[e])))
            for child, t in ((int(c0[e]), a), (int(c1[e]), b)):
                if child not in self.tets:
                    self.tets[child] = t
                    todo.append(child)
        leaves = s.leaves().astype(np.int64)
        w = np.ldexp(s.vertices() / self.side, self.DEPTH)
        assert np.array_equal(w, np.round(w)), "vertices deeper than the oracle keeps"
        mine = np.array([self.tets[int(e)] for e in leaves], dtype=np.float64)
        np.testing.assert_array_equal(w, mine)

    def check(self, s: Sample, neighbours: int = 50, seed: int = 0, tile: bool = True) -> None:
        """Co-ordination of every leaf equal to the oracle's exact count; `neighbours`
        leaves' neighbour lists equal to the oracle's; the leaves tiling the block."""
        self.follow(s)
        leaves = s.leaves().astype(np.int64)
        v, unit = oracle3.integer_vertices(s.vertices(), self.side)
        extent = tuple(n * unit for n in self.grid)
        if tile:
            oracle3.tiles_block(v, extent, points=60, seed=seed)
        pairs, walls = oracle3.contacts(v, extent, self.boundary)
        expected = np.bincount(pairs.ravel(), minlength=len(v)) + walls
        got = s.coordination[leaves]
        bad = np.flatnonzero(got != expected)
        assert not len(bad), (
            f"{len(bad)} of {len(leaves)} leaves differ, e.g. element {leaves[bad[0]]}: "
            f"engine {got[bad[0]]}, oracle {expected[bad[0]]}"
        )
        lists = oracle3.lists_of(pairs, len(v))
        flags = s.flags
        rng = np.random.default_rng(seed)
        for k in rng.choice(len(leaves), size=min(neighbours, len(leaves)), replace=False):
            found = [n for n in s.neighbours(int(leaves[k])) if flags[n] == IN_SAMPLE]
            assert sorted(found) == sorted(int(leaves[x]) for x in lists[k]), int(leaves[k])


GRIDS = [(1, 1, 1), (2, 1, 1), (1, 2, 3), (3, 2, 2), (4, 4, 4)]


@pytest.mark.parametrize("boundary", ["walls", "periodic"])
@pytest.mark.parametrize("grid", GRIDS)
def test_random_splits_against_the_oracle(grid, boundary):
    # 1000 splits per case, 10 cases: 10^4 in all. A third split one of the two newest
    # children (chains of small tetrahedra beside large ones, deep in the neighbour search)
    s = Sample(grid=grid, boundary=boundary)
    assert s.dimension == 3 and s.parameters()["dimension"] == 3 and s.grid == grid
    oracle = Oracle(s)
    oracle.check(s)
    rng = np.random.default_rng(sum(grid) + (boundary == "periodic"))
    newest: tuple[int, int] | None = None
    for k in range(1000):
        if newest is not None and rng.random() < 0.35:
            i = newest[int(rng.integers(2))]
        else:
            leaves = s.leaves()
            i = int(leaves[rng.integers(len(leaves))])
        newest = s.split(i)
        assert newest == (s.children0[i], s.children1[i])
        if k in (30, 300):
            oracle.check(s, seed=k, tile=k == 300)
    oracle.check(s, neighbours=100)


FORMULATIONS = [
    {"strength": "paper", "sampler": "paper"},
    {"strength": "paper", "sampler": "classes"},
    {"strength": "quenched", "sampler": "paper", "stepping": "continuous"},
]


@pytest.mark.parametrize("boundary", ["walls", "periodic"])
@pytest.mark.parametrize("formulation", FORMULATIONS, ids=lambda f: "-".join(f.values()))
def test_compressions_against_the_oracle(formulation, boundary):
    kw = dict(grid=(2, 2, 2), boundary=boundary, seed=3, **formulation)
    oracle = Oracle(Sample(**kw))
    s = Sample(**kw)
    h = s.compress(until_triangles=3000)
    assert s.n_in_sample >= 3000 and h.dimension == 3
    oracle.check(s, neighbours=100)
    # the history counts the same tetrahedra as the tree
    r = s.size_orders[s.leaves().astype(np.int64)]
    counts = h.counts(-1)
    np.testing.assert_array_equal(np.bincount(r, minlength=len(counts)), counts)


def test_sections_of_a_compression():
    s = Sample(grid=(3, 2, 2), seed=1)
    s.compress(until_triangles=3000)
    side = _cube_side(s)
    extent = np.asarray(s.grid) * side
    for axis in range(3):
        cut = sections.slice_sample(s, axis)
        others = np.prod([extent[a] for a in range(3) if a != axis])
        # the polygons cover the block's cross-section once, one per tetrahedron straddling it
        np.testing.assert_allclose(cut.areas.sum(), others, rtol=1e-12)
        v = s.vertices()[:, :, axis]
        straddle = (v.min(axis=1) < cut.position) & (v.max(axis=1) > cut.position)
        assert len(cut.indices) == straddle.sum() > 0
        ff = sections.section_dimension(cut)
        assert ff.embedding == 2 and ff.grains == "tetrahedra"
    fig = figure12_sections(s)
    assert len(fig.axes) == 4  # three sections and one colour bar
    assert "3 × 2 × 2 grid" in fig.get_suptitle()
    with pytest.raises(ValueError, match="fraction must be in"):
        sections.slice_sample(s, "x", 1.0)


def test_run_draws_the_sections(tmp_path):
    from PIL import Image

    out = tmp_path / "out"
    args = ["run", "--grid", "2x2x2", "--until-triangles", "2000", "--out", str(out), "--quiet"]
    assert cli.main([*args, "--figures", "12", "--dpi", "50"]) == 0
    run = json.loads((out / "run.json").read_text())
    assert run["parameters"]["grid"] == [2, 2, 2] and run["parameters"]["dimension"] == 3
    assert run["derived"]["k"] == 5e-5  # eq. (10)'s default for tetrahedra: the plane's grains
    with Image.open(out / "figure12.png") as im:
        width, height = im.size
    assert width > 2.5 * height  # three sections side by side
    scene = tmp_path / "scene.toml"
    scene.write_text("grid = [2, 1, 1]\nuntil_triangles = 500\n")
    out2 = tmp_path / "out2"
    assert (
        cli.main(["run", "--scene", str(scene), "--out", str(out2), "--quiet", "--no-figures"]) == 0
    )
    assert json.loads((out2 / "run.json").read_text())["parameters"]["grid"] == [2, 1, 1]
    with pytest.raises(SystemExit):
        cli.main(["run", "--grid", "2x2x2x2", "--out", str(tmp_path / "bad")])


def test_the_summary_counts_tetrahedra(tmp_path, capsys):
    out = tmp_path / "out"
    assert (
        cli.main(
            ["run", "--grid", "1x1x1", "--until-triangles", "60", "--out", str(out), "--no-figures"]
        )
        == 0
    )
    said = capsys.readouterr().out
    assert " tetrahedra after " in said and " triangles after " not in said
    assert cli.main(["resume", str(out), "--no-figures"]) == 0
    assert " tetrahedra after " in capsys.readouterr().err  # "... is finished (...)"
