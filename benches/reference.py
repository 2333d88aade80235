"""A straightforward pure-Python compression of Robertson, Bolton & McDowell (1997), the
benchmark baseline that the fast engine is compared with. It does not import fractalcrush.

Triangles are stored by their vertices (exact Python integers in units of h/2^K), every
in-sample triangle keeps an explicit set of its neighbours, and adjacency is decided
geometrically: two triangles are neighbours when an edge of one and an edge of the other are
collinear and overlap over a positive length.

    python benches/reference.py --until-triangles 20000 [--seed 0] [--grid 5x5] [--check]

Prints the result of `run` as JSON; `--check` then recomputes every co-ordination number by
brute force over all leaves (`check`) and fails loudly on any discrepancy.

Conventions (those of the fast engine, so that the two can be compared):
  * the master triangle has its right angle at (0, 0) and its equal sides, of length h, along
    the axes; for an i x j grid, n is the smallest integer with i + j <= 2^n,
    h = 2^n / sqrt(i j) and the sample is [0, h i / 2^n] x [0, h j / 2^n] (unit area);
  * a triangle is (R; A, B), R the right angle, R, A, B counter-clockwise; it splits into
    child0 = (M; B, R) and child1 = (M; R, A), M the midpoint of AB;
  * eq. (1): Ps = exp(-(d/d0)^2 sigma^m / (C - 2)^a) with (d/d0)^2 = 2^-r, r the number of
    splits since the initial grid; sigma starts at (ln(1/0.98))^(1/m) and is multiplied by
    1.01 after each increment;
  * an increment is a series of passes at one stress: one uniform draw u per in-sample triangle
    (in creation order), those with u > Ps are selected and split at the end of the pass; the
    passes stop after a pass in which fewer than 2 % of the triangles present at its start
    fractured;
  * the run stops before the first increment that would start with at least `until_triangles`
    triangles in the sample (whole increments only, as the engine's `compress` does).
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
import time

K = 200  # vertices are integers in units of h / 2^K: exact for up to K - 2n levels of splitting
TOLERANCE = 0.02
FACTOR = 1.01
INITIAL_SURVIVAL = 0.98


class Tri:
    """A leaf (or former leaf) triangle (R; A, B) with its neighbour set if in the sample."""

    __slots__ = ("r", "a", "b", "depth", "edges", "box", "in_sample", "nbrs", "flag", "alive")

    def __init__(self, r, a, b, depth):
        self.r, self.a, self.b, self.depth = r, a, b, depth
        self.edges = ((r, a), (a, b), (b, r))
        xs, ys = (r[0], a[0], b[0]), (r[1], a[1], b[1])
        self.box = (min(xs), min(ys), max(xs), max(ys))
        self.in_sample = False
        self.nbrs = None  # set of neighbouring Tri (in-sample or boundary), in-sample only
        self.flag = 0  # 1 if an edge lies on the base (y = 0) or the left side (x = 0)
        self.alive = True

    def coordination(self):
        return len(self.nbrs) + self.flag


class RefSample:
    """The sample: in-sample leaves (creation order), boundary leaves, other outside leaves."""

    def __init__(self, grid=(5, 5)):
        i, j = grid
        if i < 1 or j < 1:
            raise ValueError("grid sides must be >= 1")
        n = 0
        while i + j > 2**n:
            n += 1
        if 2 * n >= K:
            raise ValueError("grid too large for K")
        self.grid, self.n, self.two_n = (i, j), n, 2 * n
        self.right = i * 2 ** (K - n)
        self.top = j * 2 ** (K - n)
        self.leaves = []
        self.boundary = []
        self.outside = []
        self._build_grid()

    # -- initial grid ---------------------------------------------------------------------------

    def _build_grid(self):
        side = 2**K
        leaves = [Tri((0, 0), (side, 0), (0, side), 0)]
        for _ in range(self.two_n):
            nxt = []
            for t in leaves:
                if interior_overlaps_rect(t, 0, 0, self.right, self.top):
                    nxt.extend(split_geometry(t))
                else:
                    nxt.append(t)
            leaves = nxt
        top_side = ((0, self.top), (self.right, self.top))
        right_side = ((self.right, 0), (self.right, self.top))
        for t in leaves:
            if self.inside(t):
                t.in_sample = True
                t.nbrs = set()
                t.flag = on_base_or_left(t)
                self.leaves.append(t)
            elif interior_overlaps_rect(t, 0, 0, self.right, self.top):
                raise AssertionError("a leaf straddles the sample boundary after 2n passes")
            elif any(edges_overlap(p, q, *s) for p, q in t.edges for s in (top_side, right_side)):
                self.boundary.append(t)
            else:
                self.outside.append(t)
        i, j = self.grid
        assert len(self.leaves) == 2 * i * j, (len(self.leaves), 2 * i * j)
        cands = self.leaves + self.boundary
        for t in self.leaves:
            for u in cands:
                if u is not t and share_edge(t, u):
                    t.nbrs.add(u)
        for t in self.leaves:
            assert t.coordination() == 3, "initial co-ordination is not 3"

    def inside(self, t):
        x0, y0, x1, y1 = t.box
        return x0 >= 0 and y0 >= 0 and x1 <= self.right and y1 <= self.top

    # -- splitting ------------------------------------------------------------------------------

    def split(self, t):
        """Split in-sample leaf t; update the neighbour sets geometrically. Returns children."""
        c0, c1 = split_geometry(t)
        for c in (c0, c1):
            c.in_sample = True
            c.nbrs = set()
            c.flag = on_base_or_left(c)
        for nb in t.nbrs:
            if nb.in_sample:
                nb.nbrs.discard(t)
            for c in (c0, c1):
                if share_edge(c, nb):
                    c.nbrs.add(nb)
                    if nb.in_sample:
                        nb.nbrs.add(c)
        if share_edge(c0, c1):
            c0.nbrs.add(c1)
            c1.nbrs.add(c0)
        assert c0.coordination() >= 3 and c1.coordination() >= 3
        t.alive = False
        t.nbrs = None
        return c0, c1


# -- exact geometry -----------------------------------------------------------------------------


def split_geometry(t):
    (ax, ay), (bx, by) = t.a, t.b
    sx, sy = ax + bx, ay + by
    if sx & 1 or sy & 1:
        raise ArithmeticError(f"split deeper than K = {K} allows")
    m = (sx >> 1, sy >> 1)
    d = t.depth + 1
    return Tri(m, t.b, t.r, d), Tri(m, t.r, t.a, d)


def edges_overlap(p1, p2, q1, q2):
    """Segments p1p2 and q1q2 are collinear and share a positive length."""
    dx, dy = p2[0] - p1[0], p2[1] - p1[1]
    ux, uy = q1[0] - p1[0], q1[1] - p1[1]
    if dx * uy - dy * ux:
        return False
    vx, vy = q2[0] - p1[0], q2[1] - p1[1]
    if dx * vy - dy * vx:
        return False
    length2 = dx * dx + dy * dy
    s1, s2 = dx * ux + dy * uy, dx * vx + dy * vy
    if s1 > s2:
        s1, s2 = s2, s1
    return max(0, s1) < min(length2, s2)


def share_edge(t, u):
    for p1, p2 in t.edges:
        for q1, q2 in u.edges:
            if edges_overlap(p1, p2, q1, q2):
                return True
    return False


def on_base_or_left(t):
    for p, q in t.edges:
        if (p[1] == 0 and q[1] == 0) or (p[0] == 0 and q[0] == 0):
            return 1
    return 0


def interior_overlaps_rect(t, x0, y0, x1, y1):
    """The open triangle meets the open rectangle (separating-axis test, exact)."""
    bx0, by0, bx1, by1 = t.box
    if bx1 <= x0 or bx0 >= x1 or by1 <= y0 or by0 >= y1:
        return False
    corners = ((x0, y0), (x1, y0), (x1, y1), (x0, y1))
    for p, q in t.edges:  # counter-clockwise: the interior is to the left of each edge
        ex, ey = q[0] - p[0], q[1] - p[1]
        if all(ex * (c[1] - p[1]) - ey * (c[0] - p[0]) <= 0 for c in corners):
            return False
    return True


def area2(t):
    (rx, ry), (ax, ay), (bx, by) = t.r, t.a, t.b
    return (ax - rx) * (by - ry) - (ay - ry) * (bx - rx)


# -- compression --------------------------------------------------------------------------------


def compress(sample, m=5.0, a=4.0, seed=0, until_triangles=130_000):
    """Compress `sample` as the paper does; returns (increments, passes, final_stress, secs)."""
    rng = random.Random(seed)
    sigma = (-math.log1p(INITIAL_SURVIVAL - 1.0)) ** (1.0 / m)
    increments = passes = 0
    final_stress = None
    two_n = sample.two_n
    t0 = time.perf_counter()
    while len(sample.leaves) < until_triangles:
        increments += 1
        sm = sigma**m
        while True:
            leaves = sample.leaves
            n0 = len(leaves)
            ps_of = {}
            selected = []
            for t in leaves:
                key = (t.depth, len(t.nbrs) + t.flag)
                ps = ps_of.get(key)
                if ps is None:
                    r, c = key[0] - two_n, key[1]
                    ps = ps_of[key] = math.exp(-(2.0**-r) * sm / (c - 2) ** a)
                if rng.random() > ps:
                    selected.append(t)
            passes += 1
            new = []
            for t in selected:
                new.extend(sample.split(t))
            if selected:
                sample.leaves = [t for t in leaves if t.alive] + new
            if len(selected) < TOLERANCE * n0:
                break
        final_stress = sigma
        sigma *= FACTOR
    secs = time.perf_counter() - t0
    return increments, passes, final_stress, secs


def summary(sample, increments, passes, final_stress, secs):
    counts = []
    for t in sample.leaves:
        r = t.depth - sample.two_n
        if r >= len(counts):
            counts.extend([0] * (r + 1 - len(counts)))
        counts[r] += 1
    return {
        "n_triangles": len(sample.leaves),
        "increments": increments,
        "passes": passes,
        "final_stress": final_stress,
        "counts_by_size_order": counts,
        "max_coordination": max(t.coordination() for t in sample.leaves),
        "seconds": secs,
    }


def run(grid=(5, 5), m=5.0, a=4.0, seed=0, until_triangles=130_000):
    """Build the initial grid and compress until `until_triangles`; returns a summary dict."""
    sample = RefSample(tuple(grid))
    return summary(sample, *compress(sample, m, a, seed, until_triangles))


# -- self-check ---------------------------------------------------------------------------------


def check(sample):
    """Recompute every in-sample co-ordination by brute force over all leaves; raise on error."""
    leaves = sample.leaves
    boundary_ids = {id(u) for u in sample.boundary}
    every = leaves + sample.boundary + sample.outside
    boxes = [(u, *u.box) for u in every]
    total = 0
    for t in leaves:
        assert t.alive and t.in_sample and sample.inside(t)
        assert area2(t) > 0, "triangle not counter-clockwise"
        total += area2(t)
        tx0, ty0, tx1, ty1 = t.box
        found = set()
        for u, x0, y0, x1, y1 in boxes:
            if x0 > tx1 or x1 < tx0 or y0 > ty1 or y1 < ty0 or u is t:
                continue
            if share_edge(t, u):
                assert u.in_sample or id(u) in boundary_ids, "neighbour outside, not boundary"
                found.add(u)
        flag = on_base_or_left(t)
        if found != t.nbrs or flag != t.flag:
            raise AssertionError(
                f"co-ordination mismatch at R={t.r}: sets {len(t.nbrs)}+{t.flag}, "
                f"brute force {len(found)}+{flag}"
            )
    assert 2 * sample.right * sample.top == total, "leaves do not tile the sample"
    return len(leaves)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--until-triangles", type=int, default=130_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--grid", default="5x5", help="i x j, e.g. 5x5 or 6x10")
    p.add_argument("--m", type=float, default=5.0)
    p.add_argument("--a", type=float, default=4.0)
    p.add_argument("--check", action="store_true", help="brute-force check of the co-ordination")
    args = p.parse_args(argv)
    grid = tuple(int(v) for v in args.grid.lower().split("x"))
    sample = RefSample(grid)
    if args.check:
        check(sample)
    result = compress(sample, args.m, args.a, args.seed, args.until_triangles)
    print(json.dumps(summary(sample, *result)))
    if args.check:
        t0 = time.perf_counter()
        n = check(sample)
        print(f"check passed: {n} triangles ({time.perf_counter() - t0:.1f} s)", file=sys.stderr)


if __name__ == "__main__":
    main()
