"""An independent geometric oracle for the tests: exact vertices from binary strings by midpoint
splitting (Python integers, any depth), and neighbours as edges sharing a positive length on a
common line. It shares no code with the engine."""

from __future__ import annotations

from collections import defaultdict
from fractions import Fraction


def vertices_from_string(s: str, bits: int) -> tuple[tuple[int, int], ...]:
    """(R, A, B) counter-clockwise, in units of h / 2^bits: master R = (0, 0), A = (h, 0),
    B = (0, h); digit 0 → (M; B, R), digit 1 → (M; R, A), M the midpoint of AB."""
    h = 1 << bits
    r, a, b = (0, 0), (h, 0), (0, h)
    for d in s[1:]:
        assert (a[0] + b[0]) % 2 == 0 and (a[1] + b[1]) % 2 == 0, "bits too few"
        m = ((a[0] + b[0]) // 2, (a[1] + b[1]) // 2)
        r, a, b = (m, b, r) if d == "0" else (m, r, a)
    return r, a, b


def _line(p, q):
    if p[1] == q[1]:
        return (0, p[1]), sorted((p[0], q[0]))
    if p[0] == q[0]:
        return (1, p[0]), sorted((p[1], q[1]))
    if p[0] - p[1] == q[0] - q[1]:
        return (2, p[0] - p[1]), sorted((p[0], q[0]))
    assert p[0] + p[1] == q[0] + q[1]
    return (3, p[0] + p[1]), sorted((p[0], q[0]))


def geometric_neighbours(strings: dict[int, str], in_sample: set[int], bits: int):
    """For each in-sample element, the set of elements (of `strings`) sharing a positive length
    of edge with it, and the set of in-sample elements with an edge on y = 0 or x = 0."""
    lines = defaultdict(list)
    for e, s in strings.items():
        v = vertices_from_string(s, bits)
        for k in range(3):
            key, (lo, hi) = _line(v[k], v[(k + 1) % 3])
            lines[key].append((lo, hi, e))
    nbrs: dict[int, set[int]] = {e: set() for e in in_sample}
    base_left = set()
    for key, edges in lines.items():
        edges.sort()
        for x, (_lo, hi, e) in enumerate(edges):
            if key[0] in (0, 1) and key[1] == 0 and e in in_sample:
                base_left.add(e)
            for lo2, _hi2, e2 in edges[x + 1 :]:
                if lo2 >= hi:
                    break
                for u, w in ((e, e2), (e2, e)):
                    if u in in_sample:
                        nbrs[u].add(w)
    return nbrs, base_left


def area(s: str, h: Fraction) -> Fraction:
    """Exact area of the triangle with string s when the master's equal side is h."""
    return h * h / 2 / (2 ** (len(s) - 1))


def torus_contacts(strings: dict[int, str], bits: int, width: int, height: int):
    """For each element of `strings` (the in-sample leaves), its contacts on the torus: one
    entry per pair of edges sharing a positive length, edges on x = width moved onto x = 0 and
    y = height onto y = 0 (units of h / 2^bits), sorted."""
    lines = defaultdict(list)
    for e, s in strings.items():
        v = vertices_from_string(s, bits)
        for k in range(3):
            key, (lo, hi) = _line(v[k], v[(k + 1) % 3])
            if key == (0, height) or key == (1, width):
                key = (key[0], 0)
            lines[key].append((lo, hi, e))
    contacts: dict[int, list[int]] = {e: [] for e in strings}
    for edges in lines.values():
        edges.sort()
        for x, (_lo, hi, e) in enumerate(edges):
            for lo2, _hi2, e2 in edges[x + 1 :]:
                if lo2 >= hi:
                    break
                contacts[e].append(e2)
                contacts[e2].append(e)
    return {e: sorted(c) for e, c in contacts.items()}
