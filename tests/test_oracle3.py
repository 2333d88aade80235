"""The 3-D oracle (tests/oracle3.py) tested on its own, before and apart from the engine: its
bisection tiles the block and keeps the three Kuhn shapes, its co-ordination gives the known
counts and agrees with a slow exact count by polygon clipping, and a deliberately broken rule
(the tag cycle, a wall, the overlap test, the wrap) turns these checks red."""

from fractions import Fraction
from itertools import combinations

import numpy as np
import oracle3
import pytest


def _refine_all(s: oracle3.Bisection, levels: int) -> None:
    for _ in range(levels):
        for t in list(s.tets):
            s.split(t)


def check_conforming(grid, levels: int, boundary: str, signs=(1, 1, 1), reflected=False):
    """Uniform refinement of Kuhn tetrahedra is conforming at every level: every face meets
    exactly one face or a side, so C = 4 everywhere; the volumes tile the block; the leaves of
    each level are congruent (one of three shapes, by r mod 3), and after 3 levels they are
    Kuhn tetrahedra of the half-size cubes."""
    s = oracle3.Bisection(grid, 1 << levels, signs, reflected)
    for level in range(levels + 1):
        v = s.array()
        oracle3.tiles_block(v, s.extent, points=40, seed=level)
        c = oracle3.coordination(v, s.extent, boundary)
        assert (c == 4).all(), (level, np.bincount(c))
        edges = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]])
        d = v[:, edges[:, 1]] - v[:, edges[:, 0]]
        shape = np.sort((d**2).sum(axis=2), axis=1)
        assert (shape == shape[0]).all(), f"level {level}: more than one shape"
        if level % 3 == 0:
            side = s.unit >> (level // 3)
            steps = np.abs(np.diff(v, axis=1))
            assert (np.sort(steps, axis=2) == [0, 0, side]).all(), f"level {level}: not Kuhn"
            assert (np.sort(steps.argmax(axis=2), axis=1) == [0, 1, 2]).all()
        _refine_all(s, 1 if level < levels else 0)


@pytest.mark.parametrize("boundary", ["walls", "periodic"])
@pytest.mark.parametrize("grid", [(1, 1, 1), (2, 1, 1), (1, 2, 2)])
def test_uniform_refinement_is_conforming(grid, boundary):
    check_conforming(grid, 6 if grid == (1, 1, 1) else 4, boundary)


@pytest.mark.parametrize("signs", [(1, -1, 1), (-1, -1, 1)])
def test_any_main_diagonal(signs):
    # the cube's Kuhn tetrahedra along another of its four diagonals: mirror images, as good
    check_conforming((2, 1, 1), 3, "walls", signs)
    check_conforming((1, 1, 2), 3, "periodic", signs)


@pytest.mark.parametrize("boundary", ["walls", "periodic"])
def test_a_block_of_mirrored_cubes(boundary):
    # three bisections of a Kuhn tetrahedron make its eight half-size cubes mirror images of
    # their neighbours, not translates: a block derived from a master by bisection is that
    s = oracle3.Bisection((1, 1, 1), 2)
    for _ in range(3):
        for t in list(s.tets):
            s.split(t)
    expected = oracle3.kuhn_block((2, 2, 2), 1, reflected=True)
    assert sorted(map(sorted, s.tets)) == sorted(map(sorted, expected))
    assert sorted(map(sorted, s.tets)) != sorted(map(sorted, oracle3.kuhn_block((2, 2, 2), 1)))
    # and it is conforming too, on odd blocks across the wrap as well
    check_conforming((3, 1, 2), 3, boundary, reflected=True)


def test_one_cube_and_one_split():
    for boundary in ("walls", "periodic"):
        s = oracle3.Bisection((1, 1, 1), 2)
        assert oracle3.coordination(s.array(), s.extent, boundary).tolist() == [4] * 6
    # splitting one halves the diagonal that all six share: its two neighbours across the cut
    # faces (those holding the diagonal) meet both children, the children one another and
    # the two halves of those neighbours' faces
    s = oracle3.Bisection((1, 1, 1), 2)
    first = next(iter(s.tets))
    c0, c1 = s.split(first)
    assert c0 == ((0, 0, 0), (2, 0, 0), (2, 2, 0), (1, 1, 1))
    assert c1 == ((2, 0, 0), (2, 2, 0), (2, 2, 2), (1, 1, 1))
    c = oracle3.coordination(s.array(), s.extent)
    assert sorted(c.tolist()) == [4, 4, 4, 4, 4, 5, 5]
    assert c[list(s.tets).index(c0)] == c[list(s.tets).index(c1)] == 4


def test_a_torus_of_one_cube():
    # every boundary face meets one across the opposite side: 4 contacts each, none a wall,
    # 12 pairs of the six tetrahedra, no two the same
    s = oracle3.Bisection((1, 1, 1), 1)
    pairs, walls = oracle3.contacts(s.array(), s.extent, "periodic")
    assert len(pairs) == 12 and not walls.any()
    assert len({tuple(sorted(p)) for p in pairs.tolist()}) == 12


# -- a slow, exact count by polygon clipping, to test the vectorised one ----------------------
def _clip_area(a, b) -> Fraction:
    """Area of the intersection of triangles a and b (lists of 2-D Fraction points) by
    Sutherland-Hodgman clipping."""

    def orient(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    if orient(*b) < 0:
        b = b[::-1]
    poly = list(a)
    for e in range(3):
        p, q = b[e], b[(e + 1) % 3]
        out = []
        for k in range(len(poly)):
            cur, nxt = poly[k], poly[(k + 1) % len(poly)]
            fc, fn = orient(p, q, cur), orient(p, q, nxt)
            if fc >= 0:
                out.append(cur)
            if (fc >= 0) != (fn >= 0) and fc != fn:
                t = fc / (fc - fn)
                out.append((cur[0] + t * (nxt[0] - cur[0]), cur[1] + t * (nxt[1] - cur[1])))
        poly = out
        if not poly:
            return Fraction(0)
    s = sum(
        poly[k][0] * poly[(k + 1) % len(poly)][1] - poly[(k + 1) % len(poly)][0] * poly[k][1]
        for k in range(len(poly))
    )
    return abs(Fraction(s)) / 2


def _slow_coordination(tets, extent, boundary):
    """Every pair of faces of different tetrahedra, compared in plain Python: the same plane
    (by three determinants), then a positive clipped area."""
    faces = []
    for n, t in enumerate(tets):
        for q in range(4):
            f = [list(t[k]) for k in range(4) if k != q]
            if boundary == "periodic":
                for ax in range(3):
                    if all(p[ax] == extent[ax] for p in f):
                        for p in f:
                            p[ax] = 0
            faces.append((n, f))
    c = [0] * len(tets)
    for ax in range(3):
        for n, f in faces:
            if boundary == "walls" and (
                all(p[ax] == 0 for p in f) or all(p[ax] == extent[ax] for p in f)
            ):
                c[n] += 1

    def det3(a, b, c_):
        return (
            a[0] * (b[1] * c_[2] - b[2] * c_[1])
            - a[1] * (b[0] * c_[2] - b[2] * c_[0])
            + a[2] * (b[0] * c_[1] - b[1] * c_[0])
        )

    for (n, f), (m, g) in combinations(faces, 2):
        if n == m:
            continue
        d = [[g[k][x] - f[0][x] for x in range(3)] for k in range(3)]
        e1 = [f[1][x] - f[0][x] for x in range(3)]
        e2 = [f[2][x] - f[0][x] for x in range(3)]
        if any(det3(e1, e2, d[k]) for k in range(3)):
            continue
        normal = [
            e1[1] * e2[2] - e1[2] * e2[1],
            e1[2] * e2[0] - e1[0] * e2[2],
            e1[0] * e2[1] - e1[1] * e2[0],
        ]
        drop = max(range(3), key=lambda x: abs(normal[x]))
        keep = [x for x in range(3) if x != drop]
        a = [tuple(Fraction(p[x]) for x in keep) for p in f]
        b = [tuple(Fraction(p[x]) for x in keep) for p in g]
        if _clip_area(a, b) > 0:
            c[n] += 1
            c[m] += 1
    return c


@pytest.mark.parametrize(
    ("grid", "boundary", "seed"),
    [((1, 1, 1), "walls", 0), ((2, 1, 1), "periodic", 1), ((1, 1, 2), "walls", 2)],
)
def test_the_fast_count_equals_the_slow_one(grid, boundary, seed):
    s = oracle3.Bisection(grid, 1 << 8)
    s.random_splits(30, seed)
    tets = list(s.tets)
    fast = oracle3.coordination(s.array(), s.extent, boundary)
    assert fast.tolist() == _slow_coordination(tets, s.extent, boundary)


@pytest.mark.parametrize("boundary", ["walls", "periodic"])
def test_many_random_splits(boundary):
    s = oracle3.Bisection((3, 2, 2), 1 << 12)
    s.random_splits(1500, 7)
    v = s.array()
    oracle3.tiles_block(v, s.extent, points=100)
    c = oracle3.coordination(v, s.extent, boundary)
    assert (c >= 4).all()  # every face meets a face or a side
    # the count does not depend on the order the tetrahedra come in
    perm = np.random.default_rng(3).permutation(len(v))
    np.testing.assert_array_equal(oracle3.coordination(v[perm], s.extent, boundary), c[perm])
    # the neighbour lists are symmetric and give the count
    lists = oracle3.neighbour_lists(v, s.extent, boundary)
    walls = oracle3.contacts(v, s.extent, boundary)[1]
    assert [len(x) for x in lists] == (c - walls).tolist()
    for a, x in enumerate(lists):
        for b in x:
            assert x.count(b) == lists[b].count(a)


def test_integer_vertices():
    v = np.array([[0.0, 0.25, 1.5], [3.0, 0.125, 0.0]])
    w, unit = oracle3.integer_vertices(v, 0.5)
    assert unit == 4 and w.tolist() == [[0, 2, 12], [24, 1, 0]]
    with pytest.raises(AssertionError, match="dyadic"):
        oracle3.integer_vertices(np.array([1 / 3]), 1.0)


# -- a broken rule turns the checks red ---------------------------------------------------------
def test_a_wrong_tag_cycle_is_caught(monkeypatch):
    monkeypatch.setattr(oracle3, "tag_of_order", lambda r: 3 - r % 2)
    with pytest.raises(AssertionError):
        check_conforming((1, 1, 1), 4, "walls")


def test_a_wrong_bisection_is_caught(monkeypatch):
    right = oracle3.bisect

    def wrong(t, tag):  # the second child from x0 instead of x1
        c0, c1 = right(t, tag)
        return c0, (t[0],) + c1[1:]

    monkeypatch.setattr(oracle3, "bisect", wrong)
    with pytest.raises(AssertionError):
        check_conforming((1, 1, 1), 3, "walls")


def test_a_dropped_wall_is_caught(monkeypatch):
    monkeypatch.setattr(oracle3, "WALL_SIDES", oracle3.WALL_SIDES[:-1])
    with pytest.raises(AssertionError):
        check_conforming((1, 1, 1), 1, "walls")


@pytest.mark.parametrize("touching", [True, False])
def test_a_wrong_overlap_test_is_caught(monkeypatch, touching):
    right = oracle3.interiors_overlap

    def wrong(a, b):
        if touching:  # a shared edge or vertex taken for an overlap
            return ((a.max(axis=1) >= b.min(axis=1)) & (b.max(axis=1) >= a.min(axis=1))).all(1)
        return right(a, b) & (np.abs(a - b).sum(axis=(1, 2)) == 0)  # only identical faces

    monkeypatch.setattr(oracle3, "interiors_overlap", wrong)
    with pytest.raises(AssertionError):
        s = oracle3.Bisection((1, 1, 1), 2)
        s.split(next(iter(s.tets)))
        c = oracle3.coordination(s.array(), s.extent)
        assert sorted(c.tolist()) == [4, 4, 4, 4, 4, 5, 5]


def test_a_dropped_wrap_is_caught(monkeypatch):
    # faces on the far sides left where they are: they meet nothing across the sides
    monkeypatch.setattr(oracle3, "WALL_SIDES", oracle3.WALL_SIDES[::2])
    with pytest.raises(AssertionError):
        check_conforming((2, 1, 1), 1, "periodic")
