//! The model in three dimensions: Kuhn tetrahedra in the paper's arrays.
//!
//! A grain is a tetrahedron `[x0, x1, x2, x3]` with a tag `k` in 1..=3, split by newest-vertex
//! (Maubach) bisection: at the midpoint `z` of edge `x0–xk` into digit 0,
//! `[x0, …, x(k−1), z, x(k+1), …, x3]`, and digit 1, `[x1, …, xk, z, x(k+1), …, x3]`, both
//! tagged `k − 1` (3 after 1). The tag follows from the string's length alone (the master has
//! tag 3, [`tag`]), so an element is its binary string in the same chronological arrays
//! (`P`, `C0`, `C1`, `Z`, `F`) as the paper's triangles, and its vertices follow from the
//! string ([`vertices`]), as the paper's STEP 7 does in 2-D.
//!
//! **The initial grid** is derived from a master cell, as the paper derives its grid of 50
//! triangles: the master is the Kuhn tetrahedron `[0, L e1, L(e1 + e2), L(e1 + e2 + e3)]`
//! (`L = 2^n`, the smallest power of two with `i + j + k ≤ L`), the region
//! `L ≥ x ≥ y ≥ z ≥ 0`. The block of `i × j × k` unit cubes sits in it at
//! `[j + k, i + j + k] × [k, j + k] × [0, k]` (the only corner placement that fits, the 3-D
//! counterpart of the rectangle in the right angle of the master triangle). `3n` passes split
//! every leaf whose interior overlaps the block's; three bisections of a Kuhn tetrahedron give
//! eight half-size Kuhn tetrahedra, so after `3n` passes the block is tiled by the six Kuhn
//! tetrahedra of each unit cube, each cube cut along one of its main diagonals, the mirror
//! image of its neighbours in the faces they share (so they meet face to face; a cube's
//! opposite faces are cut alike, so neighbours across the periodic sides meet too). Leaves
//! outside the block are BOUNDARY when they share a face of positive area with it, DISCARDED
//! otherwise. Why a master and not six roots per cube: one tree with one root keeps every
//! array, the save format and the size orders exactly as in 2-D. Coordinates are in units of
//! the cube's side, the block's corner at the origin; the decisions are exact integers.
//!
//! **Co-ordination** is found from the tree, never by comparing coordinates. The uniform
//! refinements of the Freudenthal triangulation by this bisection are conforming at every
//! level (Maubach 1995; every bisection here is of the element's unique longest edge, so it
//! commutes with the reflections between neighbouring cubes and with the translations the
//! periodic boundary uses). So each
//! face of an element has, across it, the element of the same level that shares the whole
//! face, or the larger leaf that covers it, or nothing (the master's outside). Which face of
//! which child inherits which face of the parent follows from the bisection rule alone (the
//! label tables below), and the element across is carried with the correspondence of the two
//! faces' vertices ([`Across`]): the neighbour across a child's face is the sibling (the new
//! face), or the child of the parent's neighbour that holds the same face. A leaf's
//! co-ordination is then the in-sample leaves of that element's subtree that reach the face
//! ([`count`]), plus one for each face on a side of the block (walls: a BOUNDARY leaf or the
//! master's outside across it), or, for the periodic boundary, the leaves across the
//! opposite side (the initial grid's faces on the sides are paired once, by their exact
//! coordinates, as the paper's flags are decided). A split halves two of its element's faces
//! (those holding the bisected edge): the leaves across them that are at least as large touch
//! one more tetrahedron, and nothing else changes outside the children.

use crate::error::{push_grow, try_grow, Error, Result};
use crate::tree::{Arrays, Metric, Tree, BOUNDARY, DISCARDED, IN_SAMPLE, MASTER, SPLIT};
use crate::wrap::Boundary;

/// Largest side of a block of cubes (`i`, `j` and `k` each).
pub const MAX_BLOCK_SIDE: u32 = 256;

/// Across a face of the master: outside everything (a side of the block, for walls).
pub const OUT: u32 = u32::MAX;

/// Tag `k` of an element whose string has `digits` digits (the master, 1 digit, has 3).
#[inline]
pub fn tag(digits: u32) -> usize {
    3 - ((digits - 1) % 3) as usize
}

/// The midpoint `z` of the bisected edge, as a vertex label (0–3 are the parent's vertices).
const Z: u8 = 4;

/// `LABELS[k − 1][c][q]`: the parent's vertex (or [`Z`]) at position `q` of child `c` of a
/// tetrahedron with tag `k`.
const LABELS: [[[u8; 4]; 2]; 3] = {
    let mut out = [[[0u8; 4]; 2]; 3];
    let mut k = 1;
    while k <= 3 {
        let mut q = 0;
        while q < 4 {
            // digit 0: x_k replaced by z; digit 1: x1..xk shifted down, z at k
            out[k - 1][0][q] = if q == k { Z } else { q as u8 };
            out[k - 1][1][q] = if q < k {
                q as u8 + 1
            } else if q == k {
                Z
            } else {
                q as u8
            };
            q += 1;
        }
        k += 1;
    }
    out
};

/// What child `c`'s face opposite position `f` is, for a parent with tag `k`: the parent's face
/// it lies in (opposite the parent's vertex `F`, whole or half), or [`INTERIOR`], the new face
/// shared with the sibling.
const INTERIOR: u8 = 4;
#[inline]
const fn parent_face(k: usize, c: usize, f: usize) -> u8 {
    let label = LABELS[k - 1][c][f];
    // the child's vertex that is not the parent's: x_k for digit 0, x_0 for digit 1
    let (missing, own_end) = if c == 0 { (k as u8, 0) } else { (0, k as u8) };
    if label == Z {
        missing // opposite z: the parent's face opposite the vertex the child lacks, whole
    } else if label == own_end {
        INTERIOR
    } else {
        label // half of the parent's face opposite that vertex
    }
}

/// The element across one face of an element, and how the two faces' vertices correspond:
/// `map` packs, two bits each, the position in `e` of this element's vertex at each position,
/// and at the face's own position (its opposite vertex) the position of `e`'s opposite vertex.
/// The map means something only when `e` is at the same level; a larger leaf across, or
/// [`OUT`], has map 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Across {
    pub e: u32,
    pub map: u8,
}

impl Across {
    pub const OUT: Across = Across { e: OUT, map: 0 };
    /// The position in `e` of this element's vertex at position `q`.
    #[inline]
    pub fn image(self, q: usize) -> usize {
        usize::from((self.map >> (2 * q)) & 3)
    }
}

const fn pack(p: [u8; 4]) -> u8 {
    p[0] | (p[1] << 2) | (p[2] << 4) | (p[3] << 6)
}

const fn position(labels: [u8; 4], label: u8) -> i32 {
    let mut q = 0;
    while q < 4 {
        if labels[q] == label {
            return q as i32;
        }
        q += 1;
    }
    -1
}

/// Child `c`'s face opposite `f` (parent tag `k`), its parent-level labels sent through `map`
/// (a correspondence of the parent with its neighbour, [`Across`]; [`Z`] to [`Z`]): the child of
/// the neighbour that holds all three (other than `skip`), and the new correspondence, packed
/// as `child << 8 | map`; `u16::MAX` when no child holds them.
const fn locate(k: usize, c: usize, f: usize, map: u8, skip: i32) -> u16 {
    let own = LABELS[k - 1][c];
    let mut c2 = 0;
    while c2 < 2 {
        let theirs = LABELS[k - 1][c2];
        let mut out = [0u8; 4];
        let mut ok = c2 as i32 != skip;
        let mut used = [false; 4];
        let mut q = 0;
        while q < 4 {
            if q != f {
                let label = own[q];
                let image = if label == Z {
                    Z
                } else {
                    (map >> (2 * label)) & 3
                };
                let p = position(theirs, image);
                if p < 0 {
                    ok = false;
                } else {
                    out[q] = p as u8;
                    used[p as usize] = true;
                }
            }
            q += 1;
        }
        if ok {
            let mut p = 0;
            while p < 4 {
                if !used[p] {
                    out[f] = p as u8;
                }
                p += 1;
            }
            return ((c2 as u16) << 8) | pack(out) as u16;
        }
        c2 += 1;
    }
    u16::MAX
}

/// `DESCEND[k − 1][c][f][map]`: [`locate`] for every correspondence byte; and
/// `SIBLING[k − 1][c]`: child `c`'s new face (its position) with its correspondence with the
/// sibling's, packed as [`locate`] does. Derived once at compile time from the bisection rule
/// (the tests re-derive them from exact geometry).
type Descend = [[[[u16; 256]; 4]; 2]; 3];
type Sibling = [[(u8, u16); 2]; 3];
static TABLES: (Descend, Sibling) = {
    let identity = pack([0, 1, 2, 3]);
    let mut descend = [[[[u16::MAX; 256]; 4]; 2]; 3];
    let mut sibling = [[(0u8, 0u16); 2]; 3];
    let mut k = 1;
    while k <= 3 {
        let mut c = 0;
        while c < 2 {
            let mut f = 0;
            while f < 4 {
                if parent_face(k, c, f) == INTERIOR {
                    sibling[k - 1][c] = (f as u8, locate(k, c, f, identity, c as i32));
                }
                let mut m = 0;
                while m < 256 {
                    descend[k - 1][c][f][m] = locate(k, c, f, m as u8, -1);
                    m += 1;
                }
                f += 1;
            }
            c += 1;
        }
        k += 1;
    }
    (descend, sibling)
};
static DESCEND: &Descend = &TABLES.0;
static SIBLING: &Sibling = &TABLES.1;

/// What is across face `f` of child `c` (appended at `c0 + c`) of an element of `depth`
/// digits whose own faces have `parent` across: the sibling (the new face), or the child of
/// the parent's neighbour of the same level holding the face, or the larger leaf (or
/// [`OUT`]) that the parent meets there.
#[inline]
pub fn child_across<A: Arrays + ?Sized>(
    tree: &A,
    depth: u32,
    c: usize,
    f: usize,
    parent: &[Across; 4],
    c0: u32,
) -> Across {
    let k = tag(depth);
    let pf = parent_face(k, c, f);
    if pf == INTERIOR {
        let packed = SIBLING[k - 1][c].1;
        return Across {
            e: c0 + u32::from(packed >> 8),
            map: packed as u8,
        };
    }
    let a = parent[pf as usize];
    descend(tree, depth, c, f, a)
}

/// From `a`, across the parent's face (parent of `depth` digits) holding child `c`'s face `f`,
/// to what is across that face of the child.
#[inline]
fn descend<A: Arrays + ?Sized>(tree: &A, depth: u32, c: usize, f: usize, a: Across) -> Across {
    if a.e == OUT {
        return Across::OUT;
    }
    if tree.flag(a.e) != SPLIT || tree.depth(a.e) != depth {
        return Across { e: a.e, map: 0 }; // a larger leaf covers the face
    }
    let packed = DESCEND[tag(depth) - 1][c][f][a.map as usize];
    debug_assert!(packed != u16::MAX, "faces at the same level meet whole");
    Across {
        e: tree.child0(a.e) + u32::from(packed >> 8),
        map: packed as u8,
    }
}

/// The four faces of each child of an element (`depth` digits, children at `c0`, `c0 + 1`).
#[inline]
pub fn children_across<A: Arrays + ?Sized>(
    tree: &A,
    depth: u32,
    parent: &[Across; 4],
    c0: u32,
) -> [[Across; 4]; 2] {
    let mut out = [[Across::OUT; 4]; 2];
    for (c, faces) in out.iter_mut().enumerate() {
        for (f, slot) in faces.iter_mut().enumerate() {
            *slot = child_across(tree, depth, c, f, parent, c0);
        }
    }
    out
}

/// Where the leaves of a split element that reach its face `g` are: the face of the child
/// (or of both children) that holds it.
#[inline]
fn faces_below(k: usize, g: usize) -> [(usize, usize); 2] {
    const NONE: (usize, usize) = (2, 0);
    if g == 0 {
        [(1, k), NONE] // opposite x0: digit 1's face opposite z
    } else if g == k {
        [(0, k), NONE] // opposite xk: digit 0's face opposite z
    } else {
        [(0, g), (1, if g < k { g - 1 } else { g })]
    }
}

/// Contacts across face `f` of an in-sample leaf whose face has `x` across: the IN_SAMPLE
/// leaves (and, with `walls`, a BOUNDARY leaf or the master's outside, a side of the block)
/// that share a piece of it; with `each` called on every in-sample one.
#[inline]
pub fn count<A: Arrays + ?Sized>(
    tree: &A,
    x: Across,
    f: usize,
    walls: bool,
    descent: &mut Vec<(u32, u8)>,
    each: &mut impl FnMut(u32),
) -> u32 {
    if x.e == OUT {
        return u32::from(walls);
    }
    let flag = tree.flag(x.e);
    if flag != SPLIT {
        if flag == IN_SAMPLE {
            each(x.e);
        }
        return u32::from(flag == IN_SAMPLE || (walls && flag == BOUNDARY));
    }
    descent.clear();
    descent.push((x.e, x.image(f) as u8));
    let mut n = 0;
    while let Some((m, g)) = descent.pop() {
        let flag = tree.flag(m);
        if flag != SPLIT {
            // a leaf inside the block: below an element in the sample, never BOUNDARY
            if flag == IN_SAMPLE {
                each(m);
                n += 1;
            }
            continue;
        }
        let c0 = tree.child0(m);
        for (c, h) in faces_below(tag(tree.depth(m)), usize::from(g)) {
            if c < 2 {
                descent.push((c0 + c as u32, h as u8));
            }
        }
    }
    n
}

/// Smallest `n` with `i + j + k ≤ 2^n`.
fn master_exponent(i: u32, j: u32, k: u32) -> u32 {
    let mut n = 0;
    while (1u64 << n) < u64::from(i) + u64::from(j) + u64::from(k) {
        n += 1;
    }
    n
}

/// Integer vertices of a tetrahedron.
type Tet = [[i64; 3]; 4];

/// The two children of `v` (tag `k`), in the units of `v` (the midpoint must be exact).
fn bisect(v: &Tet, k: usize) -> [Tet; 2] {
    let z = [0, 1, 2].map(|a| {
        debug_assert!((v[0][a] + v[k][a]) % 2 == 0);
        (v[0][a] + v[k][a]) / 2
    });
    let mut c0 = *v;
    c0[k] = z;
    let mut c1 = *v;
    c1[..k].copy_from_slice(&v[1..=k]);
    c1[k] = z;
    [c0, c1]
}

fn sub(a: [i64; 3], b: [i64; 3]) -> [i64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn cross(a: [i64; 3], b: [i64; 3]) -> [i64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn dot(a: [i64; 3], b: [i64; 3]) -> i64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Interiors of tetrahedron `v` and of the box `[0, hi]` intersect: no separating axis among
/// the box's normals, the tetrahedron's face normals and the cross products of their edges
/// (exact for convex polytopes; touching counts as separated).
fn overlaps_box(v: &Tet, hi: [i64; 3]) -> bool {
    let unit = [[1, 0, 0], [0, 1, 0], [0, 0, 1]];
    let edges = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)].map(|(a, b)| sub(v[b], v[a]));
    let mut axes: Vec<[i64; 3]> = unit.to_vec();
    for f in 0..4 {
        let o: Vec<usize> = (0..4).filter(|&q| q != f).collect();
        axes.push(cross(sub(v[o[1]], v[o[0]]), sub(v[o[2]], v[o[0]])));
    }
    for u in unit {
        for e in edges {
            axes.push(cross(u, e));
        }
    }
    let corners: Vec<[i64; 3]> = (0..8)
        .map(|b| [0, 1, 2].map(|a| if b >> a & 1 == 1 { hi[a] } else { 0 }))
        .collect();
    axes.iter().filter(|n| **n != [0, 0, 0]).all(|&n| {
        let (tl, th) = v
            .iter()
            .map(|&p| dot(p, n))
            .fold((i64::MAX, i64::MIN), |(l, h), x| (l.min(x), h.max(x)));
        let (bl, bh) = corners
            .iter()
            .map(|&p| dot(p, n))
            .fold((i64::MAX, i64::MIN), |(l, h), x| (l.min(x), h.max(x)));
        th > bl && tl < bh
    })
}

/// The master's vertices in units of half a cube side, the block's corner at the origin.
fn master_vertices(j: u32, k: u32, n: u32) -> Tet {
    let l = 2i64 << n;
    let (j, k) = (i64::from(j), i64::from(k));
    let o = [2 * (j + k), 2 * k, 0];
    [[0, 0, 0], [l, 0, 0], [l, l, 0], [l, l, l]].map(|p| sub(p, o))
}

/// `2^(−q/3)` for `q` = 0, 1, 2: a tetrahedron's side after `q` of the three bisections that
/// halve it.
const THIRD_STEPS: [f64; 3] = [1.0, 0.793_700_525_984_099_8, 0.629_960_524_947_436_6];

/// The sizes of a block whose master cube is `2^n` cube sides: lengths in cube sides
/// (`d0 = 1`, the unit of length in 3-D), `h = 2^n`, and `d = d0 · 2^(−r/3)` (`V/V0 = 2^−r`;
/// exact for `r` a multiple of 3).
pub fn metric(n: u32) -> Metric {
    Metric {
        d0: 1.0,
        master_height: (2f64).powi(n as i32),
        steps: &THIRD_STEPS,
    }
}

/// Derive the initial grid of `i × j × k` cubes (see the module): the master, `3n` passes,
/// the flags, co-ordination numbers still 0.
pub fn derive_grid(i: u32, j: u32, k: u32) -> Result<Tree> {
    for v in [i, j, k] {
        if !(1..=MAX_BLOCK_SIDE).contains(&v) {
            return Err(Error::parameter(
                "grid",
                format!("(i, j, k) with each side an integer in [1, {MAX_BLOCK_SIDE}]"),
                format!("({i}, {j}, {k})"),
            ));
        }
    }
    let n = master_exponent(i, j, k);
    let mut tree = Tree::with_master((i, j), k, 3, n, metric(n))?;
    let hi = [2 * i64::from(i), 2 * i64::from(j), 2 * i64::from(k)];
    // Only the leaves of the last pass are kept with their vertices.
    let mut frontier: Vec<(u32, Tet)> = Vec::new();
    push_grow(&mut frontier, (MASTER, master_vertices(j, k, n)), 16)?;
    for _pass in 0..3 * n {
        let mut next = Vec::new();
        try_grow(&mut next, 2 * frontier.len())?;
        for (t, v) in frontier {
            if overlaps_box(&v, hi) {
                let depth = tree.depth(t);
                let (a, b) = tree.derive_split(t)?;
                let [va, vb] = bisect(&v, tag(depth));
                next.push((a, va));
                next.push((b, vb));
            } else {
                tree.derive_flag(t, DISCARDED);
            }
        }
        frontier = next;
    }
    for (t, v) in &frontier {
        let flag = if overlaps_box(v, hi) {
            IN_SAMPLE
        } else {
            DISCARDED
        };
        tree.derive_flag(*t, flag);
    }
    tree.derive_done();
    debug_assert_eq!(
        tree.n_in_sample(),
        6 * u64::from(i) * u64::from(j) * u64::from(k)
    );
    // Outside leaves across a face of an initial tetrahedron touch the block.
    let mut touching = Vec::new();
    walk_initial(&tree, &mut |t, across| {
        if tree.flag(t) == IN_SAMPLE {
            for a in across {
                if a.e != OUT && tree.flag(a.e) == DISCARDED {
                    touching.push(a.e);
                }
            }
        }
    });
    for e in touching {
        if tree.flag(e) == DISCARDED {
            tree.derive_touching(e);
        }
    }
    Ok(tree)
}

/// The walk from the master (its faces [`OUT`]) down to the initial grid: `visit` is given
/// every element of the initial level with what is across its faces.
fn walk_initial(tree: &Tree, visit: &mut impl FnMut(u32, [Across; 4])) {
    let base = tree.base_digits();
    let mut stack = vec![(MASTER, [Across::OUT; 4])];
    while let Some((t, across)) = stack.pop() {
        let depth = tree.depth(t);
        if depth == base {
            visit(t, across);
            continue;
        }
        if tree.flag(t) != SPLIT {
            continue;
        }
        let c0 = tree.child0(t);
        let [a, b] = children_across(tree, depth, &across, c0);
        stack.push((c0 + 1, b));
        stack.push((c0, a));
    }
}

/// The digits of `t`'s string after the master's, from the master down.
fn digits_below_master(tree: &Tree, t: u32) -> Vec<u8> {
    let mut digits = Vec::with_capacity(tree.depth(t) as usize);
    let mut e = t;
    while e != MASTER {
        digits.push(tree.digit(e));
        e = tree.parent(e);
    }
    digits.reverse();
    digits
}

/// The bisection rule followed down a string from the master's vertices `v`, with `mid` the
/// midpoint of two coordinates.
fn follow<T: Copy>(mut v: [[T; 3]; 4], digits: &[u8], mid: impl Fn(T, T) -> T) -> [[T; 3]; 4] {
    for (depth, &d) in (1..).zip(digits) {
        let k = tag(depth);
        let z = [0, 1, 2].map(|a| mid(v[0][a], v[k][a]));
        if d == 1 {
            let old = v;
            v[..k].copy_from_slice(&old[1..=k]);
        }
        v[k] = z;
    }
    v
}

/// Exact vertices of element `t` (`[x0, x1, x2, x3]`, positions as the bisection rule names
/// them) as integers in units of `2^−s` cube sides, with `s`; the block's corner at the
/// origin. `None` when the string is too long for 127-bit integers.
pub fn vertices_exact(tree: &Tree, t: u32) -> Option<([[i128; 3]; 4], u32)> {
    let steps = tree.depth(t) - 1;
    if steps > EXACT_STEPS {
        return None;
    }
    let n = tree.n();
    // After `steps` bisections every vertex is a multiple of 2^n / 2^⌈steps/3⌉ cube sides
    // (three bisections halve a Kuhn tetrahedron); one spare bit.
    let s = (steps.div_ceil(3) + 1).saturating_sub(n).max(1);
    let m = master_vertices(tree.grid().1, tree.layers(), n); // half cube sides
    let v = m.map(|p| p.map(|x| i128::from(x) << (s - 1)));
    let v = follow(v, &digits_below_master(tree, t), |a, b| {
        debug_assert!((a + b) % 2 == 0, "the units are fine enough");
        (a + b) / 2
    });
    Some((v, s))
}

/// Strings longer than this (bisections) are computed in `f64` ([`vertices`]).
pub const EXACT_STEPS: u32 = 300;

/// Vertices `[x0, x1, x2, x3]` of element `t` in cube sides, the block's corner at the origin:
/// exact dyadic numbers (one rounding to `f64`; a string longer than [`EXACT_STEPS`] is
/// followed in `f64`, each step halving earlier rounding errors).
pub fn vertices(tree: &Tree, t: u32) -> [[f64; 3]; 4] {
    if let Some((v, s)) = vertices_exact(tree, t) {
        let unit = (2f64).powi(-(s as i32));
        return v.map(|p| p.map(|x| x as f64 * unit));
    }
    let m = master_vertices(tree.grid().1, tree.layers(), tree.n());
    let v = m.map(|p| p.map(|x| x as f64 / 2.0));
    follow(v, &digits_below_master(tree, t), |a, b| (a + b) / 2.0)
}

/// The three-dimensional part of a sample: what is across the faces of every initial
/// tetrahedron (for a periodic boundary, the faces on the block's sides paired with those on
/// the opposite side), and the split's scratch space.
#[derive(Debug, Clone)]
pub struct Solid {
    /// By element, for the elements of the initial level (index below
    /// [`Tree::initial_elements`]); other entries unused.
    initial: Vec<[Across; 4]>,
    walls: bool,
    path: Vec<(u8, u8)>,
    descent: Vec<(u32, u8)>,
}

impl Solid {
    /// The table of the initial grid of `tree` (a block of cubes) with `boundary`.
    pub fn new(tree: &Tree, boundary: Boundary) -> Result<Solid> {
        let periodic = boundary == Boundary::Periodic;
        let mut initial = Vec::new();
        try_grow(&mut initial, tree.initial_elements() as usize)?;
        initial.resize(tree.initial_elements() as usize, [Across::OUT; 4]);
        walk_initial(tree, &mut |t, across| initial[t as usize] = across);
        if periodic {
            pair_sides(tree, &mut initial)?;
        }
        Ok(Solid {
            initial,
            walls: !periodic,
            path: Vec::new(),
            descent: Vec::new(),
        })
    }

    pub fn walls(&self) -> bool {
        self.walls
    }

    /// The sample's boundary.
    pub fn boundary(&self) -> Boundary {
        if self.walls {
            Boundary::Walls
        } else {
            Boundary::Periodic
        }
    }

    /// The co-ordination number of every element (0 for those not in the sample) computed
    /// now, for a tree whose stored numbers are not kept: a copy that keeps them, filled by
    /// the walk from the initial grid.
    pub fn coordination(&self, tree: &Tree) -> Result<Vec<u32>> {
        let mut tree = tree.clone();
        self.clone().fill(&mut tree)?;
        tree.coordination()
    }

    /// Bytes held (capacity).
    pub fn heap_bytes(&self) -> usize {
        self.initial.capacity() * std::mem::size_of::<[Across; 4]>()
    }

    /// What is across face `f` of element `t` (below the initial grid or on it), by the tree:
    /// up `t`'s ancestors until the face is the new face of a split (the sibling is across)
    /// or a face of the initial grid (the table), then down the other side's subtree along
    /// the same face as far as it goes.
    pub fn across(&mut self, tree: &Tree, t: u32, f: usize) -> Across {
        self.path.clear();
        let mut cur = t;
        let mut face = f;
        let initial = tree.initial_elements();
        let start = loop {
            if cur < initial {
                break self.initial[cur as usize][face];
            }
            let p = tree.parent(cur);
            let c = usize::from(tree.digit(cur));
            let k = tag(tree.depth(p));
            let pf = parent_face(k, c, face);
            if pf == INTERIOR {
                let packed = SIBLING[k - 1][c].1;
                break Across {
                    e: tree.child0(p) + u32::from(packed >> 8),
                    map: packed as u8,
                };
            }
            self.path.push((c as u8, face as u8));
            cur = p;
            face = usize::from(pf);
        };
        let mut a = start;
        let mut depth = tree.depth(cur) - 1;
        for &(c, face) in self.path.iter().rev() {
            depth += 1;
            a = descend(tree, depth, usize::from(c), usize::from(face), a);
            if a.e == OUT || tree.depth(a.e) != depth + 1 {
                return a;
            }
        }
        a
    }

    /// Contacts of in-sample leaf `t` whose faces have `across`, with `each` on every
    /// in-sample neighbour (once per contact).
    pub fn contacts(
        &mut self,
        tree: &Tree,
        across: &[Across; 4],
        each: &mut impl FnMut(u32),
    ) -> u32 {
        let mut c = 0;
        for (f, &x) in across.iter().enumerate() {
            c += count(tree, x, f, self.walls, &mut self.descent, each);
        }
        c
    }

    /// The four faces of element `t`.
    pub fn faces(&mut self, tree: &Tree, t: u32) -> [Across; 4] {
        [0, 1, 2, 3].map(|f| self.across(tree, t, f))
    }

    /// Co-ordination of in-sample leaf `t` found now by the tree (not the stored number), and
    /// its in-sample neighbours, once per contact.
    pub fn neighbours(&mut self, tree: &Tree, t: u32) -> (u32, Vec<u32>) {
        let across = self.faces(tree, t);
        let mut found = Vec::new();
        let c = self.contacts(tree, &across, &mut |e| found.push(e));
        (c, found)
    }

    /// The in-sample leaves whose co-ordination rises when `t` splits: those across the two
    /// faces the split halves that are at least as large as `t`.
    pub fn affected(&mut self, tree: &Tree, t: u32) -> [Option<u32>; 2] {
        let across = self.faces(tree, t);
        affected_of(tree, tag(tree.depth(t)), &across)
    }

    /// Split in-sample leaf `t` (checked by the caller) and keep the co-ordination numbers
    /// current: the children's from what is across their faces, +1 for the leaves at least as
    /// large across the two halved faces. Returns the children and those leaves.
    pub fn split(&mut self, tree: &mut Tree, t: u32) -> Result<((u32, u32), Raised)> {
        let depth = tree.depth(t);
        let across = self.faces(tree, t);
        let affected = affected_of(tree, tag(depth), &across);
        let (a, b) = tree.append_children(t)?;
        tree.mark_split(t);
        let children = children_across(&*tree, depth, &across, a);
        for (child, faces) in [a, b].into_iter().zip(children) {
            let c = self.contacts(tree, &faces, &mut |_| {});
            tree.set_coordination(child, c);
        }
        for x in affected.into_iter().flatten() {
            let c = tree.coordination_of(x) + 1;
            tree.set_coordination(x, c);
        }
        Ok(((a, b), affected))
    }

    /// Give every in-sample leaf its co-ordination number: one walk down from the initial
    /// grid, carrying what is across every element's faces.
    pub fn fill(&mut self, tree: &mut Tree) -> Result<()> {
        let mut out: Vec<(u32, u32)> = Vec::new();
        try_grow(&mut out, tree.n_in_sample() as usize)?;
        {
            let tree = &*tree;
            let mut stack: Vec<(u32, [Across; 4])> = Vec::new();
            for t in 0..tree.initial_elements() {
                if tree.depth(t) == tree.base_digits() && matches!(tree.flag(t), IN_SAMPLE | SPLIT)
                {
                    push_grow(&mut stack, (t, self.initial[t as usize]), 1024)?;
                }
            }
            while let Some((t, across)) = stack.pop() {
                match tree.flag(t) {
                    SPLIT => {
                        let c0 = tree.child0(t);
                        let [a, b] = children_across(tree, tree.depth(t), &across, c0);
                        push_grow(&mut stack, (c0 + 1, b), 1024)?;
                        push_grow(&mut stack, (c0, a), 1024)?;
                    }
                    IN_SAMPLE => {
                        let c = self.contacts(tree, &across, &mut |_| {});
                        push_grow(&mut out, (t, c), 1024)?;
                    }
                    _ => {}
                }
            }
        }
        for (t, c) in out {
            tree.set_coordination(t, c);
        }
        Ok(())
    }
}

/// The (up to two) in-sample leaves whose co-ordination a split raises.
pub type Raised = [Option<u32>; 2];

/// The in-sample leaves at least as large as an element (tag `k`) across its two faces that
/// hold the bisected edge (not opposite `x0` or `xk`).
#[inline]
fn affected_of(tree: &Tree, k: usize, across: &[Across; 4]) -> [Option<u32>; 2] {
    let mut out = [None; 2];
    let mut n = 0;
    for (f, a) in across.iter().enumerate() {
        if f != 0 && f != k {
            if a.e != OUT && tree.flag(a.e) == IN_SAMPLE {
                out[n] = Some(a.e);
            }
            n += 1;
        }
    }
    out
}

/// Pair the faces of the initial tetrahedra on the block's sides with those on the opposite
/// side (a translate by the block's side), by their exact coordinates, as the flags are.
fn pair_sides(tree: &Tree, initial: &mut [[Across; 4]]) -> Result<()> {
    use std::collections::HashMap;
    let dims = [tree.grid().0, tree.grid().1, tree.layers()].map(i128::from);
    type Face = [[i128; 3]; 3];
    let key_of = |v: &[[i128; 3]; 4], f: usize, moved: &dyn Fn([i128; 3]) -> [i128; 3]| {
        let mut face: Vec<[i128; 3]> = (0..4).filter(|&q| q != f).map(|q| moved(v[q])).collect();
        face.sort_unstable();
        [face[0], face[1], face[2]]
    };
    let mut faces: HashMap<Face, (u32, usize, [[i128; 3]; 4])> = HashMap::new();
    let mut on_sides = Vec::new();
    for t in 0..tree.initial_elements() {
        // the initial tetrahedra, voids (DISCARDED) included: they are paired too
        let void = tree.voids().iter().any(|v| v.1 == t);
        if tree.depth(t) != tree.base_digits()
            || !(matches!(tree.flag(t), IN_SAMPLE | SPLIT) || void)
        {
            continue;
        }
        let (v, s) = vertices_exact(tree, t).expect("initial strings are short");
        let v = v.map(|p| p.map(|x| x >> s)); // initial vertices are whole cube sides
        for f in 0..4 {
            let key = key_of(&v, f, &|p| p);
            for a in 0..3 {
                let low = key.iter().all(|p| p[a] == 0);
                if low || key.iter().all(|p| p[a] == dims[a]) {
                    on_sides.push((t, f, a, low, v));
                }
            }
            faces.insert(key, (t, f, v));
        }
    }
    for (t, f, a, low, v) in on_sides {
        let shift = if low { dims[a] } else { -dims[a] };
        let moved = move |p: [i128; 3]| {
            let mut q = p;
            q[a] += shift;
            q
        };
        let key = key_of(&v, f, &moved);
        let &(u, g, w) = faces.get(&key).ok_or_else(|| Error::WrongState {
            why: format!("no face across the side for initial tetrahedron {t}"),
        })?;
        let mut map = [0u8; 4];
        for (q, slot) in map.iter_mut().enumerate() {
            *slot = if q == f {
                g as u8
            } else {
                (0..4)
                    .find(|&p| w[p] == moved(v[q]))
                    .expect("a vertex of the face") as u8
            };
        }
        initial[t as usize][f] = Across {
            e: u,
            map: pack(map),
        };
    }
    Ok(())
}
