"""An independent exact oracle for the three-dimensional model, sharing no code with the engine.

Geometry is in integers: a tetrahedron is four integer points ``[x0, x1, x2, x3]`` in units of
``1 / unit`` of a cube's side (``unit`` a power of two, so that every midpoint down to the depth
wanted is an integer point). From that alone:

- `kuhn_block` and `bisect`: the issue's rule, newest-vertex (Maubach) bisection of Kuhn
  tetrahedra, in plain Python. A tetrahedron with tag ``k`` is split at the midpoint ``z`` of
  ``x0–xk`` into ``[x0, …, x(k−1), z, x(k+1), …, x3]`` and ``[x1, …, xk, z, x(k+1), …, x3]``,
  both tagged ``k − 1`` (3 after 1). A cube holds the six Kuhn tetrahedra along its main
  diagonal, tag 3 (so that the first cut halves the diagonal, the longest edge).
- `coordination`: for every tetrahedron, the contacts with the others — pairs of coplanar faces
  whose triangles overlap with positive area, found by hashing each face's plane (primitive
  integer normal and offset) and testing the candidates of a plane by exact separating axes —
  plus one for each face on a side of the block (walls), or the faces across the sides
  (periodic: a face on ``x = X`` is moved onto ``x = 0`` and meets the faces there).
- `tiles_block`: positive volumes summing exactly to the block's, and random points (off every
  face) each strictly inside exactly one tetrahedron.
- `integer_vertices`: the engine's float64 vertices scaled to integers, with the check that the
  scaling is exact.

Every step is numpy-vectorised, so that 10^4 tetrahedra take a fraction of a second.
"""

from __future__ import annotations

from itertools import permutations

import numpy as np

Point = tuple[int, int, int]
Tet = tuple[Point, Point, Point, Point]

#: Largest integer coordinate the vectorised tests accept: cross products of differences stay
#: below 2^42 and the separating-axis projections below 2^63.
MAX_COORDINATE = 1 << 20


# -- the bisection (the rule) ----------------------------------------------------------
def kuhn_cube(corner: Point, side: int, signs: Point = (1, 1, 1)) -> list[Tet]:
    """The six Kuhn tetrahedra of the cube ``corner + [0, side]^3`` along its main diagonal
    of direction `signs` (default ``(1, 1, 1)``; ``(1, -1, 1)`` runs from the corner's
    ``y = side`` end): one per order of the three axes, ``x0`` the diagonal's start and each
    next vertex one step of `side` along the next axis, so that ``x0–x3`` is the diagonal.
    Order: ``itertools.permutations((0, 1, 2))``."""
    out = []
    start = [c + (0 if sg > 0 else side) for c, sg in zip(corner, signs, strict=True)]
    for axes in permutations(range(3)):
        p = list(start)
        vs = [tuple(p)]
        for ax in axes:
            p[ax] += side * signs[ax]
            vs.append(tuple(p))
        out.append(tuple(vs))
    return out


def kuhn_block(
    grid: tuple[int, int, int], unit: int, signs: Point = (1, 1, 1), reflected: bool = False
) -> list[Tet]:
    """The initial grid: ``i × j × k`` cubes of side `unit`, six Kuhn tetrahedra each (tag 3),
    the block's corner at the origin; the cubes' diagonals of direction `signs`, or, if
    `reflected`, each cube the mirror image of its neighbours (cube ``(a, b, c)`` along
    ``signs · ((−1)^a, (−1)^b, (−1)^c)``): what three bisections of a Kuhn tetrahedron make
    of its eight half-size cubes, and so what a block derived from a master by bisection is."""
    i, j, k = grid
    out = []
    for a in range(i):
        for b in range(j):
            for c in range(k):
                flip = (-1) ** a, (-1) ** b, (-1) ** c
                sg = tuple(x * f for x, f in zip(signs, flip, strict=True)) if reflected else signs
                out.extend(kuhn_cube((a * unit, b * unit, c * unit), unit, sg))  # type: ignore[arg-type]
    return out


def next_tag(tag: int) -> int:
    """The tag of both children of a tetrahedron tagged `tag`: ``k − 1``, or 3 after 1."""
    return tag - 1 if tag > 1 else 3


def bisect(t: Tet, tag: int) -> tuple[Tet, Tet]:
    """The two children of `t` with tag `tag`, by the issue's rule (both have `next_tag`)."""
    x0, xk = t[0], t[tag]
    if any((p + q) % 2 for p, q in zip(x0, xk, strict=True)):
        raise ValueError(f"the midpoint of {x0}–{xk} is not an integer point: unit too small")
    z = tuple((p + q) // 2 for p, q in zip(x0, xk, strict=True))
    c0 = t[:tag] + (z,) + t[tag + 1 :]
    c1 = t[1 : tag + 1] + (z,) + t[tag + 1 :]
    return c0, c1  # type: ignore[return-value]


def tag_of_order(r: int) -> int:
    """Tag of a descendant ``r`` bisections below a Kuhn tetrahedron (tag 3): 3, 2, 1, 3, …"""
    return 3 - r % 3


class Bisection:
    """A sample of tetrahedra kept by this module's own bisection: ``tets`` maps each leaf (its
    ordered vertices) to its size order r."""

    def __init__(
        self,
        grid: tuple[int, int, int],
        unit: int,
        signs: Point = (1, 1, 1),
        reflected: bool = False,
    ):
        self.grid = grid
        self.unit = unit
        self.tets: dict[Tet, int] = dict.fromkeys(kuhn_block(grid, unit, signs, reflected), 0)

    @property
    def extent(self) -> tuple[int, int, int]:
        return tuple(n * self.unit for n in self.grid)  # type: ignore[return-value]

    def split(self, t: Tet) -> tuple[Tet, Tet]:
        r = self.tets.pop(t)
        c0, c1 = bisect(t, tag_of_order(r))
        self.tets[c0] = self.tets[c1] = r + 1
        return c0, c1

    def random_splits(self, n: int, seed: int) -> None:
        """Split `n` leaves, each drawn uniformly from the leaves of the moment."""
        rng = np.random.default_rng(seed)
        leaves = list(self.tets)
        for _ in range(n):
            k = int(rng.integers(len(leaves)))
            leaves[k], leaves[-1] = leaves[-1], leaves[k]
            leaves.extend(self.split(leaves.pop()))

    def array(self) -> np.ndarray:
        """Vertices of every leaf, int64 ``(n, 4, 3)``, in the order of `tets`."""
        return np.array(list(self.tets), dtype=np.int64).reshape(-1, 4, 3)


# -- from the engine's floats ----------------------------------------------------------------
def integer_vertices(v: np.ndarray, cube_side: float) -> tuple[np.ndarray, int]:
    """``(V, unit)``: float vertices `v` (any shape ending in 3) in integers of ``cube_side /
    unit``, `unit` the smallest power of two that makes every coordinate an integer. Raises
    AssertionError if no power of two up to 2^40 does (the coordinates are not dyadic)."""
    x = np.asarray(v, dtype=np.float64) / cube_side
    for p in range(41):
        y = np.ldexp(x, p)
        if np.array_equal(y, np.round(y)):
            return y.astype(np.int64), 1 << p
    raise AssertionError("vertices are not dyadic multiples of the cube's side")


# -- exact geometry ------------------------------------------------------------------------
def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )


def volumes6(v: np.ndarray) -> np.ndarray:
    """Six times the signed volume of each tetrahedron of int64 `v` ``(n, 4, 3)``, exactly."""
    e = v[:, 1:] - v[:, :1]
    return (e[:, 0] * _cross(e[:, 1], e[:, 2])).sum(axis=1)


def tiles_block(v: np.ndarray, extent, points: int = 200, seed: int = 0) -> None:
    """Assert that the tetrahedra `v` (int64 ``(n, 4, 3)``) tile the box ``[0, extent]``: every
    volume positive and inside the box, the volumes summing to the box's exactly, and each of
    `points` random points that lies on no face strictly inside exactly one tetrahedron."""
    ext = np.asarray(extent, dtype=np.int64)
    vol = np.abs(volumes6(v))
    assert (vol > 0).all(), "a tetrahedron of zero volume"
    assert (v >= 0).all() and (v <= ext).all(), "a vertex outside the block"
    assert int(vol.sum()) == 6 * int(np.prod(ext)), "volumes do not sum to the block's"
    rng = np.random.default_rng(seed)
    # points on a grid Q times finer than the vertices', mostly off the faces; those on a face
    # are skipped (they may be in two). Python integers: Q times the coordinates, cubed.
    q = 1009
    lo, hi = q * v.min(axis=1), q * v.max(axis=1)
    pts = rng.integers(1, q * ext, size=(points, 3))
    inside_once = 0
    for p in pts:
        cand = np.flatnonzero(((lo <= p) & (p <= hi)).all(axis=1))
        t = q * v[cand].astype(object)
        p = p.astype(object)
        full = volumes6(t)
        signs = []
        for k in range(4):
            u = t.copy()
            u[:, k] = p
            signs.append(np.sign(volumes6(u)) * np.sign(full))
        s = np.stack(signs, axis=1)
        if (s == 0).any(axis=1)[(s >= 0).all(axis=1)].any():
            continue  # on a face (or edge) of a tetrahedron that holds it
        hits = int(((s > 0).all(axis=1)).sum())
        assert hits == 1, f"point {p} / {q} lies in {hits} tetrahedra"
        inside_once += 1
    assert inside_once >= points // 2, "too few points off the faces to say anything"


def _faces(v: np.ndarray):
    """Faces of every tetrahedron: vertices ``(4n, 3, 3)``, owner ``(4n,)`` and the opposite
    vertex ``(4n, 3)``."""
    n = len(v)
    idx = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])
    faces = v[:, idx].reshape(4 * n, 3, 3)
    owner = np.repeat(np.arange(n), 4)
    apex = v.reshape(4 * n, 3).copy()
    return faces, owner, apex


def _planes(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Primitive integer normal (first non-zero component positive) and offset of each face."""
    nrm = _cross(faces[:, 1] - faces[:, 0], faces[:, 2] - faces[:, 0])
    g = np.gcd.reduce(np.abs(nrm), axis=1)
    assert (g > 0).all(), "a degenerate face"
    nrm = nrm // g[:, None]
    first = np.where(nrm[:, 0] != 0, nrm[:, 0], np.where(nrm[:, 1] != 0, nrm[:, 1], nrm[:, 2]))
    nrm = nrm * np.sign(first)[:, None]
    off = np.einsum("ij,ij->i", nrm, faces[:, 0])
    return nrm, off


def interiors_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether planar triangles `a` and `b` (int64 ``(m, 3, 2)`` each) overlap with positive
    area: no separating axis among the six edge normals, where touching (projections meeting
    at one point) separates."""
    ok = np.ones(len(a), dtype=bool)
    for tri in (a, b):
        for e in range(3):
            d = tri[:, (e + 1) % 3] - tri[:, e]
            axis = np.stack([-d[:, 1], d[:, 0]], axis=1)
            pa = np.einsum("mk,mvk->mv", axis, a)
            pb = np.einsum("mk,mvk->mv", axis, b)
            ok &= (pa.max(axis=1) > pb.min(axis=1)) & (pb.max(axis=1) > pa.min(axis=1))
    return ok


#: Sides of the block that count one each with walls: (axis, at the far side?).
WALL_SIDES = ((0, False), (0, True), (1, False), (1, True), (2, False), (2, True))


def contacts(v: np.ndarray, extent, boundary: str = "walls"):
    """``(pairs, walls)``: every contact between tetrahedra `v` (int64 ``(n, 4, 3)``) — an
    ``(m, 2)`` array of the owners of two coplanar faces overlapping with positive area, each
    unordered pair once, a pair met across two faces listed twice — and, per tetrahedron, the
    number of its faces on a side of the block (walls) or 0 (periodic, where those faces meet
    the faces across the side instead)."""
    if boundary not in ("walls", "periodic"):
        raise ValueError(f"boundary must be 'walls' or 'periodic', got {boundary!r}")
    assert int(np.abs(v).max()) < MAX_COORDINATE, "coordinates too large for int64 tests"
    ext = np.asarray(extent, dtype=np.int64)
    faces, owner, apex = _faces(v)
    nrm, off = _planes(faces)
    walls = np.zeros(len(v), dtype=np.int64)
    for axis, far in WALL_SIDES:
        unit = np.zeros(3, dtype=np.int64)
        unit[axis] = 1
        on = (nrm == unit).all(axis=1) & (off == (ext[axis] if far else 0))
        if boundary == "walls":
            np.add.at(walls, owner[on], 1)
        elif far:
            # across the side: the face (and its tetrahedron's apex) moved onto the near side
            faces[on, :, axis] -= ext[axis]
            apex[on, axis] -= ext[axis]
            off[on] = 0
    # each face in the plane of its two largest normal components (exact: the dropped one is
    # non-zero), grouped by plane and swept along u for candidates
    drop = np.argmax(np.abs(nrm), axis=1)
    keep = np.array([[1, 2], [0, 2], [0, 1]])[drop]
    tri = np.take_along_axis(faces, keep[:, None, :].repeat(3, axis=1), axis=2)
    plane_id = np.unique(np.column_stack([nrm, off]), axis=0, return_inverse=True)[1].ravel()
    umin, umax = tri[:, :, 0].min(axis=1), tri[:, :, 0].max(axis=1)
    vmin, vmax = tri[:, :, 1].min(axis=1), tri[:, :, 1].max(axis=1)
    shift = int(umin.min())
    span = int(umax.max()) - shift + 2
    key = plane_id * span + (umin - shift)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    end = np.searchsorted(ks, (plane_id * span + (umax - shift))[order], side="left")
    start = np.arange(len(order)) + 1
    many = np.maximum(end - start, 0)
    first = np.repeat(np.arange(len(order)), many)
    second = np.repeat(start - np.cumsum(many) + many, many) + np.arange(int(many.sum()))
    i, j = order[first], order[second]
    near = (vmin[i] < vmax[j]) & (vmin[j] < vmax[i]) & (owner[i] != owner[j])
    i, j = i[near], j[near]
    hit = interiors_overlap(tri[i], tri[j])
    i, j = i[hit], j[hit]
    # two faces that overlap must have their tetrahedra on opposite sides, or those overlap
    side_i = np.einsum("ij,ij->i", nrm[i], apex[i]) - off[i]
    side_j = np.einsum("ij,ij->i", nrm[j], apex[j]) - off[j]
    assert (np.sign(side_i) * np.sign(side_j) < 0).all(), "overlapping tetrahedra"
    return np.column_stack([owner[i], owner[j]]), walls


def coordination(v: np.ndarray, extent, boundary: str = "walls") -> np.ndarray:
    """Co-ordination number of each tetrahedron of `v`: its contacts (a neighbour met across
    two faces counts twice) plus its faces on a side of the block with walls."""
    pairs, walls = contacts(v, extent, boundary)
    n = len(v)
    return np.bincount(pairs.ravel(), minlength=n) + walls


def neighbour_lists(v: np.ndarray, extent, boundary: str = "walls") -> list[list[int]]:
    """For each tetrahedron, the sorted indices of those it touches, once per contact."""
    return lists_of(contacts(v, extent, boundary)[0], len(v))


def lists_of(pairs: np.ndarray, n: int) -> list[list[int]]:
    """The contacts `pairs` of `contacts` as each of `n` tetrahedra's sorted list."""
    out: list[list[int]] = [[] for _ in range(n)]
    for a, b in pairs.tolist():
        out[a].append(b)
        out[b].append(a)
    return [sorted(x) for x in out]
