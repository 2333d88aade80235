//! The paper's plane: right isosceles triangles, bisected across the hypotenuse, in the
//! arrays of [`crate::tree`]; its side of the seam between the dimensions ([`crate::grid`]).
//!
//! What is the plane's alone sits here: the derivation of the initial `i × j` grid from the
//! master triangle (paper, "Derivation of the initial grid") and the sizes of its triangles
//! ([`metric`]); and [`Plane`], which keeps the co-ordination numbers current: the split of
//! one triangle (its children's contacts along their edges and the affected triangle of
//! "Calculating the probabilities"), the paper's search and affected-triangle routine as
//! queries, and the walk that gives every leaf its number on a load. The queries themselves
//! are [`crate::search`]'s (the paper's Stages 1–3 and the hint walks) and, for a periodic
//! boundary, [`crate::wrap`]'s.

use crate::error::{push_grow, try_grow, Error, Result};
use crate::pool::{in_own_pool, PARALLEL_FILL_ELEMENTS};
use crate::search::{self, Scratch};
use crate::tree::{
    Arrays, Metric, Shared, SideEdge, Tree, BOUNDARY, DISCARDED, EDGE_H, EDGE_LA, EDGE_LB,
    IN_SAMPLE, MAX_GRID_SIDE, SIDE_BASE, SIDE_LEFT, SIDE_RIGHT, SIDE_TOP, SPLIT,
};
use crate::wrap::{Boundary, Wrap, WrapScratch};

/// `2^(−q/2)` for `q` = 0, 1: the size `d_r = d0 · 2^(−r/2)` of eq. (9)'s size order `r`
/// ([`Metric`]).
const HALF_STEPS: [f64; 2] = [1.0, std::f64::consts::FRAC_1_SQRT_2];

/// The sizes of an `i × j` grid of unit area with its master `2^n` initial legs long:
/// `d0 = 1 / sqrt(i j)`, `h = 2^n / sqrt(i j)`, `d = d0 · 2^(−r/2)`.
pub fn metric(i: u32, j: u32, n: u32) -> Metric {
    let area = (f64::from(i) * f64::from(j)).sqrt();
    Metric {
        d0: 1.0 / area,
        master_height: (2f64).powi(n as i32) / area,
        steps: &HALF_STEPS,
    }
}

/// Derive the initial `i × j` grid (paper, "Derivation of the initial grid"), with every
/// co-ordination number still 0 ([`Plane::fill`] fills them in).
///
/// The master triangle has its right angle at the origin and its equal sides, of length `h`,
/// along the axes; the sample is the rectangle `[0, h i / 2^n] × [0, h j / 2^n]` in its
/// corner. `2n` passes split every leaf whose interior overlaps the rectangle's. The flags are
/// decided with exact integer coordinates in units of `h / 2^n`, in which the rectangle is
/// `[0, i] × [0, j]` and every vertex created by the `2n` passes is a lattice point. Every
/// allocation is fallible: a grid too large for the memory is an error, not an abort.
pub fn derive_grid(i: u32, j: u32) -> Result<Tree> {
    for (name, v) in [("grid columns i", i), ("grid rows j", j)] {
        if !(1..=MAX_GRID_SIDE).contains(&v) {
            return Err(Error::parameter(
                name,
                format!("an integer in [1, {MAX_GRID_SIDE}]"),
                v,
            ));
        }
    }
    let mut n = 0u32;
    while (1u64 << n) < u64::from(i + j) {
        n += 1;
    }
    let side = 1i32 << n;
    let mut tree = Tree::with_master((i, j), 0, 2, n, metric(i, j, n))?;
    // Vertices (right angle R, then A, B counter-clockwise) of each element, used only
    // here; sides are at most 2^13, so 32-bit coordinates are exact.
    let mut vertices: Vec<[(i32, i32); 3]> = Vec::new();
    push_grow(&mut vertices, [(0, 0), (side, 0), (0, side)], 1024)?;
    let (w, hgt) = (i as i32, j as i32);
    let overlaps = |v: &[(i32, i32); 3]| triangle_overlaps_rectangle(v, w, hgt);
    for _pass in 0..2 * n {
        let end = tree.len();
        for t in 0..end {
            if tree.flag(t as u32) == SPLIT || !overlaps(&vertices[t]) {
                continue;
            }
            let [r, a, b] = vertices[t];
            let m = ((a.0 + b.0) / 2, (a.1 + b.1) / 2);
            debug_assert!((a.0 + b.0) % 2 == 0 && (a.1 + b.1) % 2 == 0);
            // Digit 0 is the +135° child (M; B, R), digit 1 the −135° child (M; R, A).
            push_grow(&mut vertices, [m, b, r], 1024)?;
            push_grow(&mut vertices, [m, r, a], 1024)?;
            tree.derive_split(t as u32)?;
        }
    }
    for (t, v) in vertices.iter().enumerate() {
        if tree.flag(t as u32) == SPLIT {
            continue;
        }
        let flag = if overlaps(v) {
            IN_SAMPLE
        } else if touches_top_or_right(v, w, hgt) {
            BOUNDARY
        } else {
            DISCARDED
        };
        tree.derive_flag(t as u32, flag);
        if flag == IN_SAMPLE {
            for side_edge in edges_on_sides(t as u32, v, w, hgt) {
                tree.derive_side_edge(side_edge)?;
            }
        }
    }
    tree.derive_done();
    Ok(tree)
}

/// Interiors of a triangle and of the rectangle `[0, w] × [0, h]` intersect. Both are convex and
/// every edge of either lies along x, y, x + y or x − y, so they are separated iff their
/// projections on one of those four axes are (touching counts as separated: no common interior).
fn triangle_overlaps_rectangle(v: &[(i32, i32); 3], w: i32, h: i32) -> bool {
    let axes: [fn((i32, i32)) -> i32; 4] = [|p| p.0, |p| p.1, |p| p.0 + p.1, |p| p.0 - p.1];
    let rect = [(0, w), (0, h), (0, w + h), (-h, w)];
    axes.iter().zip(rect).all(|(proj, (lo, hi))| {
        let vals = v.map(proj);
        let (tmin, tmax) = (*vals.iter().min().unwrap(), *vals.iter().max().unwrap());
        tmax > lo && tmin < hi
    })
}

/// A triangle outside the rectangle has an edge sharing a positive length with its top side
/// (y = h, 0 ≤ x ≤ w) or right side (x = w, 0 ≤ y ≤ h).
fn touches_top_or_right(v: &[(i32, i32); 3], w: i32, h: i32) -> bool {
    (0..3).any(|e| {
        let (p, q) = (v[e], v[(e + 1) % 3]);
        let top = p.1 == h && q.1 == h && p.0.max(q.0).min(w) > p.0.min(q.0).max(0);
        let right = p.0 == w && q.0 == w && p.1.max(q.1).min(h) > p.1.min(q.1).max(0);
        top || right
    })
}

/// The edges of initial triangle `t` (vertices `v` = R, A, B in lattice units) that lie on a
/// side of the rectangle `[0, w] × [0, h]`: at most two (one vertical leg, one horizontal).
fn edges_on_sides(
    t: u32,
    v: &[(i32, i32); 3],
    w: i32,
    h: i32,
) -> impl Iterator<Item = SideEdge> + '_ {
    let [r, a, b] = *v;
    [(EDGE_H, a, b), (EDGE_LA, r, a), (EDGE_LB, r, b)]
        .into_iter()
        .filter_map(move |(edge, p, q)| {
            let (side, along) = if p.0 == q.0 && (p.0 == 0 || p.0 == w) {
                (if p.0 == 0 { SIDE_LEFT } else { SIDE_RIGHT }, (p.1, q.1))
            } else if p.1 == q.1 && (p.1 == 0 || p.1 == h) {
                (if p.1 == 0 { SIDE_BASE } else { SIDE_TOP }, (p.0, q.0))
            } else {
                return None;
            };
            debug_assert_eq!((along.0 - along.1).abs(), 1, "initial legs are one unit");
            Some(SideEdge {
                element: t,
                side,
                segment: along.0.min(along.1) as u32,
                edge,
                low_start: along.0 < along.1,
            })
        })
}

/// The plane's part of a sample: the search's scratch space and, for a periodic boundary,
/// the wrap-around table. It keeps the co-ordination numbers of a [`Tree`] of triangles
/// current ([`Plane::split`]) and answers the paper's queries over it.
#[derive(Debug, Clone)]
pub struct Plane {
    scratch: Scratch,
    /// The wrap-around table, for a periodic boundary only (walls need none).
    wrap: Option<Wrap>,
    wrap_scratch: WrapScratch,
}

impl Plane {
    /// The plane's part of a sample of `tree` (a plane grid) with `boundary`.
    pub fn new(tree: &Tree, boundary: Boundary) -> Result<Plane> {
        let wrap = match boundary {
            Boundary::Walls => None,
            Boundary::Periodic => Some(Wrap::new(tree)?),
        };
        Ok(Plane {
            scratch: Scratch::default(),
            wrap,
            wrap_scratch: WrapScratch::default(),
        })
    }

    /// The sample's boundary.
    pub fn boundary(&self) -> Boundary {
        if self.wrap.is_some() {
            Boundary::Periodic
        } else {
            Boundary::Walls
        }
    }

    /// Give every in-sample leaf its co-ordination number, by one walk down the tree
    /// ([`search::Contacts`], which the tests check against the paper's search leaf by
    /// leaf); on a torus the in-sample contacts, then those across the wrap ([`Wrap::fill`]).
    pub fn fill(&self, tree: &mut Tree) -> Result<()> {
        fill_parallel(tree, self.wrap.is_none())?;
        if let Some(wrap) = &self.wrap {
            let mut across = Vec::new();
            let mut failed = Ok(());
            wrap.fill(tree, &mut |t| {
                if failed.is_ok() {
                    failed = push_grow(&mut across, t, 1024);
                }
            })?;
            failed?;
            for t in across {
                let c = tree.coordination_of(t) + 1;
                tree.set_coordination(t, c);
            }
        }
        Ok(())
    }

    /// The co-ordination number of every element (0 for those not in the sample) computed
    /// now by one walk down the tree, for a tree whose stored numbers are not kept.
    pub fn coordination(&self, tree: &Tree) -> Result<Vec<u32>> {
        let mut out = Vec::new();
        try_grow(&mut out, tree.len())?;
        out.resize(tree.len(), 0);
        let walk = match self.wrap {
            Some(_) => search::Contacts::inside(),
            None => search::Contacts::default(),
        };
        blocks(tree, walk, &mut |t, c, _| {
            if tree.flag(t) == IN_SAMPLE {
                out[t as usize] = c
            }
        })?;
        if let Some(wrap) = &self.wrap {
            wrap.fill(tree, &mut |t| out[t as usize] += 1)?;
        }
        Ok(out)
    }

    /// Fracture in-sample leaf `t` (checked by the caller): append its two children (digit 0,
    /// then 1), give them their co-ordination numbers, and add one to the co-ordination of
    /// the triangle on `t`'s hypotenuse that is at least as large, if it is in the sample
    /// (paper, "Calculating the probabilities"); returns the children and that triangle. The
    /// answers are the paper's search's and its affected-triangle routine's (the tests check
    /// them after random splits, and debug builds at every split), found without them: what
    /// is across `t`'s edges comes from the hypotenuse hints (`Plane::neighbourhood`), and
    /// each child counts the leaves along its edges ([`search::count_across`], the walk a
    /// load uses), so a split reads `t`'s ancestors only as far as a hint is out of date.
    #[inline]
    pub fn split(&mut self, tree: &mut Tree, t: u32) -> Result<((u32, u32), Option<u32>)> {
        let walls = self.wrap.is_none();
        // The affected triangle: across t's hypotenuse, at least as large, in the sample; on a
        // torus, when t's hypotenuse lies on a side, the one across the wrap holding all of it.
        let (across, affected) = self.neighbourhood(tree, t);
        let affected = match (affected, &self.wrap) {
            (None, Some(wrap)) => wrap.affected(tree, t, &mut self.wrap_scratch)?,
            _ => affected,
        };
        let (a, b) = tree.append_children(t)?;
        tree.mark_split(t);
        tree.set_hyp_hint(t, across[0]);
        let children = search::children_across(&*tree, t, across);
        for (child, across) in [a, b].into_iter().zip(children) {
            tree.set_hyp_hint(child, across[0]);
            let mut c = search::count_across(&*tree, across, walls, &mut self.scratch.descent);
            if let Some(wrap) = &self.wrap {
                wrap.contacts(tree, child, &mut self.wrap_scratch, &mut |_| c += 1)?;
            }
            debug_assert_eq!(c, {
                let (found, base_or_left) = search_neighbours(tree, child, &self.wrap);
                found + u32::from(walls && base_or_left)
            });
            tree.set_coordination(child, c);
        }
        // The affected triangle's co-ordination rises by one (it now touches both halves of
        // the split triangle's hypotenuse).
        if let Some(x) = affected {
            let c = tree.coordination_of(x) + 1;
            tree.set_coordination(x, c);
        }
        Ok(((a, b), affected))
    }

    /// What is across the edges (H, LA, LB) of in-sample leaf `t`, each the element of `t`'s
    /// size there or the larger leaf that covers the place (or a sentinel for the master's
    /// sides), and the affected triangle of its split by the tree alone (the in-sample leaf
    /// across the hypotenuse, if any). The hypotenuse is `t`'s hint resolved to its size
    /// ([`Tree::hyp_hint`]); the leg that is the median of the parent has the sibling; the leg
    /// that is half of the parent's hypotenuse has the parent's hint, resolved one digit
    /// further (their strings scan alike up to the divergence point of the affected-triangle
    /// routine, so the complement of `t`'s digits leads down from either). No search: a walk
    /// of `t`'s ancestors only as far as a hint is out of date.
    #[inline]
    fn neighbourhood(&mut self, tree: &Tree, t: u32) -> ([u32; 3], Option<u32>) {
        let chain = &mut self.scratch.chain;
        chain.start(tree, t);
        let (h, affected) = search::affected_by_hint(tree, chain);
        let depth = tree.depth(t);
        let outer = search::resolve_hint(tree, chain, tree.hyp_hint(tree.parent(t)), depth);
        let across = if tree.digit(t) == 0 {
            // (M; B, R) of the parent: LA = MB, half of its hypotenuse; LB = MR, the median
            [h, outer, t + 1]
        } else {
            // (M; R, A): LA = MR, the median; LB = MA
            [h, t - 1, outer]
        };
        (across, affected)
    }

    /// Co-ordination number of in-sample leaf `t` (checked by the caller) by the paper's
    /// search (Stages 1–3), not the stored value (on a torus: the in-sample neighbours and
    /// the contacts across the wrap).
    pub fn search_coordination(&mut self, tree: &Tree, t: u32) -> Result<u32> {
        if self.wrap.is_some() {
            return Ok(self.neighbours(tree, t)?.0.len() as u32);
        }
        Ok(search::coordination(tree, t, &mut self.scratch.digits))
    }

    /// Neighbours of in-sample leaf `t` (checked by the caller) by the paper's search, in the
    /// order the search meets them, and whether `t` has an edge on the base or left side of
    /// the sample (which counts one). On a torus: the in-sample neighbours, then those across
    /// the wrap, once per contact (a neighbour met across two edges is listed twice), and no
    /// side counts (`false`).
    pub fn neighbours(&mut self, tree: &Tree, t: u32) -> Result<(Vec<u32>, bool)> {
        let mut found = Vec::new();
        let base_or_left = search::search(tree, t, &mut self.scratch.digits, &mut |j| {
            if self.wrap.is_none() || tree.flag(j) == IN_SAMPLE {
                found.push(j)
            }
        });
        let Some(wrap) = &self.wrap else {
            return Ok((found, base_or_left));
        };
        let mut across = Vec::new();
        wrap.contacts(tree, t, &mut self.wrap_scratch, &mut |j| across.push(j))?;
        try_grow(&mut found, across.len())?;
        found.extend(across);
        Ok((found, false))
    }

    /// The in-sample triangle whose co-ordination rises when `t` (checked by the caller)
    /// splits, by the paper's own affected-triangle routine (the split uses the shared-walk
    /// version); on a torus, the one across the wrap when `t`'s hypotenuse lies on a side.
    pub fn affected_triangle(&mut self, tree: &Tree, t: u32) -> Result<Option<u32>> {
        let inside = search::affected_triangle(tree, t, &mut self.scratch.digits);
        match (&self.wrap, inside) {
            (Some(wrap), None) => wrap.affected(tree, t, &mut self.wrap_scratch),
            _ => Ok(inside),
        }
    }

    /// Bytes held by the scratch space and the wrap-around table (capacity).
    pub fn heap_bytes(&self) -> usize {
        self.scratch.digits.capacity() + self.wrap.as_ref().map_or(0, Wrap::heap_bytes)
    }
}

/// The paper's search for in-sample leaf `t` (with, on a torus, the contacts across the wrap
/// and in-sample neighbours only): the number of neighbours and whether `t` lies on the base
/// or left side. The debug builds check every split's counts against it.
fn search_neighbours(tree: &Tree, t: u32, wrap: &Option<Wrap>) -> (u32, bool) {
    let mut digits = Vec::new();
    let mut found = 0u32;
    let base_or_left = search::search(tree, t, &mut digits, &mut |j| {
        found += u32::from(wrap.is_none() || tree.flag(j) == IN_SAMPLE)
    });
    if let Some(wrap) = wrap {
        let mut ws = WrapScratch::default();
        wrap.contacts(tree, t, &mut ws, &mut |_| found += 1)
            .expect("contacts of an in-sample leaf");
    }
    (found, base_or_left)
}

/// Leaves answered per block by [`blocks`]: their numbers wait in a buffer of this
/// size (12 bytes each) before they are stored.
const FILL_BLOCK: usize = 1 << 16;

/// Subtrees the walk of [`fill_parallel`] is shared out in (rayon's threads take them in
/// turn, so a few large ones and many small ones keep both cores busy).
const FILL_TASKS: usize = 4096;

/// [`search::Contacts`]'s walk, the top of the tree serially (breadth first, until the
/// frontier holds [`FILL_TASKS`] subtrees or only leaves), then the subtrees of the frontier
/// in parallel, each thread storing its own elements' numbers and hints through
/// [`Shared`]. Every element's numbers depend on the tree alone, not on the
/// order of the walk: the result is the serial walk's (a test compares them).
fn fill_parallel(tree: &mut Tree, walls: bool) -> Result<()> {
    use rayon::prelude::*;
    let mut level = Vec::new();
    push_grow(&mut level, search::Contacts::ROOT, 1)?;
    while level.len() < FILL_TASKS && level.iter().any(|&(t, _)| tree.flag(t) == SPLIT) {
        let mut next = Vec::new();
        try_grow(&mut next, 2 * level.len())?;
        for &(t, across) in &level {
            if tree.flag(t) != SPLIT {
                next.push((t, across));
                continue;
            }
            if t != crate::tree::MASTER {
                tree.set_hyp_hint(t, across[0]);
            }
            let c0 = tree.child0(t);
            let [zero, one] = search::children_across(&*tree, t, across);
            next.extend([(c0, zero), (c0 + 1, one)]);
        }
        level = next;
    }
    let elements = tree.len();
    let shared = Shared::new(tree);
    let subtree = |&(t, across): &(u32, [u32; 3])| {
        let mut walk = search::Contacts::subtree(t, across, walls);
        let mut block = Vec::with_capacity(1024);
        let mut max = 0;
        loop {
            block.clear();
            let more = walk.next_block(&shared, &mut block, 1024);
            for &(e, c, hint) in &block {
                if shared.flag(e) == SPLIT {
                    shared.set_split_hint(e, hint);
                } else {
                    shared.set_leaf(e, c, hint);
                    max = max.max(c);
                }
            }
            if !more {
                return max;
            }
        }
    };
    // A small tree is walked on this thread alone, a large one on a pool of its own
    // ([`in_own_pool`]; on this thread should its threads not start).
    let parallel = || in_own_pool(|| level.par_iter().map(subtree).max());
    let max = if elements < PARALLEL_FILL_ELEMENTS {
        level.iter().map(subtree).max()
    } else {
        parallel().unwrap_or_else(|| level.iter().map(subtree).max())
    }
    .unwrap_or(0);
    tree.raise_max_coordination(max);
    Ok(())
}

/// Every in-sample leaf's number and every split element's and in-sample leaf's hypotenuse
/// hint by `walk`, handed to `set` block by block.
fn blocks(
    tree: &Tree,
    mut walk: search::Contacts,
    set: &mut impl FnMut(u32, u32, u32),
) -> Result<()> {
    let mut block = Vec::new();
    try_grow(&mut block, FILL_BLOCK)?;
    loop {
        block.clear();
        let more = walk.next_block(tree, &mut block, FILL_BLOCK);
        for &(t, c, hint) in &block {
            set(t, c, hint);
        }
        if !more {
            return Ok(());
        }
    }
}
