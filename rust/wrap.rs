//! Wrap-around boundaries, the first scene the paper's discussion proposes: "both a horizontal
//! and vertical wrap-around could be incorporated so that triangles on the boundary contribute
//! to the co-ordination number of triangles on the opposite sides". The sample becomes a
//! torus: an edge on `x = i` touches the edges on `x = 0` it overlaps after a shift by `i`,
//! and `y = j` those on `y = 0`; no side adds anything, BOUNDARY triangles are not neighbours.
//!
//! Departure from the paper (which gives no algorithm for it), found by walking the arrays,
//! not by comparing coordinates: a search that leaves the sample through a side is mapped onto
//! the triangles it re-enters on the opposite side. Along a side, every edge is a dyadic piece
//! of one unit segment, held first by an initial triangle's leg, and splitting hands it on by
//! the geometry of the split alone (`step`): a leg `RA` is the whole hypotenuse of child 1,
//! a leg `RB` that of child 0, and the hypotenuse `AB` is halved, `MB` to child 0 and `MA` to
//! child 1. So a triangle's edge on a side is the unit segment of its initial ancestor plus
//! one bit (lower or upper half) per halving met on the way down its string, and the
//! triangles across the wrap are found by walking down from the initial triangle on the
//! opposite segment, taking the halves those bits name. The only coordinates used are those of
//! the initial grid ([`crate::tree::SideEdge`], found with the flags in exact integers).
//!
//! Every function here is a query, like [`crate::search`]'s; [`crate::split`] keeps the
//! stored numbers current with them.

use crate::error::{push_grow, try_grow, Error, Result};
use crate::tree::{SideEdge, Tree, EDGE_H, EDGE_LA, EDGE_LB, IN_SAMPLE, SPLIT};

/// Which sides a sample has: the paper's walls, or a torus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Boundary {
    /// The paper's scene: BOUNDARY triangles beyond the top and right sides are neighbours,
    /// and an edge on the base or left side counts one.
    Walls,
    /// Wrap-around: opposite sides are one, and no side adds anything.
    Periodic,
}

impl Boundary {
    pub fn parse(name: &str) -> Result<Boundary> {
        match name {
            "walls" => Ok(Boundary::Walls),
            "periodic" => Ok(Boundary::Periodic),
            other => Err(Error::parameter(
                "boundary",
                "'walls' or 'periodic'",
                format!("{other:?}"),
            )),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Boundary::Walls => "walls",
            Boundary::Periodic => "periodic",
        }
    }
}

/// The edge an element holds on a side: the element, which of its edges, and whether that
/// edge's first vertex (see [`crate::tree::EDGE_H`]) is at the lower coordinate along the side.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Along {
    t: u32,
    edge: u8,
    low: bool,
}

/// One edge of a leaf on a side: the side, its unit segment, the edge as the leaf holds it,
/// and the halvings that narrowed the segment to it (1: the upper half).
#[derive(Debug, Clone, Default)]
struct Track {
    side: u8,
    segment: u32,
    edge: u8,
    low: bool,
    halves: Vec<u8>,
}

/// Reusable buffers of the wrap queries.
#[derive(Debug, Clone, Default)]
pub struct WrapScratch {
    digits: Vec<u8>,
    tracks: [Track; 2],
    descent: Vec<(u32, u8)>,
}

/// The initial triangles along each side, by unit segment: the start of every walk.
#[derive(Debug, Clone)]
pub struct Wrap {
    /// Left, right, base, top (the order of [`crate::tree::SIDE_LEFT`] …).
    sides: [Vec<Along>; 4],
}

/// The edge `(edge, low)` of a split element, handed to its child with digit `d`: `Some((edge,
/// low, half))` if the child holds (part of) it, `half` the half it holds when the edge was
/// a hypotenuse (halved), `None` if the child does not reach it.
#[inline]
fn step(edge: u8, low: bool, d: u8) -> Option<(u8, bool, Option<u8>)> {
    match (edge, d) {
        // child 0 (M; B, R) holds MB as its leg RA, child 1 (M; R, A) holds MA as its leg RB:
        // MB is the upper half when A is the lower end
        (EDGE_H, 0) => Some((EDGE_LA, low, Some(u8::from(low)))),
        (EDGE_H, _) => Some((EDGE_LB, !low, Some(u8::from(!low)))),
        // child 1 (M; R, A): its hypotenuse is the parent's RA, read from the same end
        (EDGE_LA, 1) => Some((EDGE_H, low, None)),
        // child 0 (M; B, R): its hypotenuse is the parent's RB, read from the other end
        (EDGE_LB, 0) => Some((EDGE_H, !low, None)),
        _ => None,
    }
}

/// The child of split element `m` that holds half `half` of its hypotenuse (`low` as in
/// [`Along`]), with the edge it holds it by.
#[inline]
fn half_child(tree: &Tree, m: u32, low: bool, half: u8) -> Along {
    let c0 = tree.child0(m);
    if half == u8::from(low) {
        Along {
            t: c0,
            edge: EDGE_LA,
            low,
        }
    } else {
        Along {
            t: c0 + 1,
            edge: EDGE_LB,
            low: !low,
        }
    }
}

/// The child of split element `m` that holds its leg `edge` whole (as its hypotenuse).
#[inline]
fn leg_child(tree: &Tree, m: u32, edge: u8, low: bool) -> Along {
    let c0 = tree.child0(m);
    if edge == EDGE_LA {
        Along {
            t: c0 + 1,
            edge: EDGE_H,
            low,
        }
    } else {
        Along {
            t: c0,
            edge: EDGE_H,
            low: !low,
        }
    }
}

/// Every leaf of `x`'s subtree (`x` itself if a leaf) that reaches its edge `edge`.
fn along(
    tree: &Tree,
    x: u32,
    edge: u8,
    descent: &mut Vec<(u32, u8)>,
    visit: &mut impl FnMut(u32),
) -> Result<()> {
    descent.clear();
    descent.push((x, edge));
    while let Some((m, e)) = descent.pop() {
        if tree.flag(m) != SPLIT {
            // (a void is the only leaf along a side that is not in the sample)
            if tree.flag(m) == IN_SAMPLE {
                visit(m);
            }
            continue;
        }
        let c0 = tree.child0(m);
        match e {
            EDGE_H => {
                push_grow(descent, (c0, EDGE_LA), 64)?;
                push_grow(descent, (c0 + 1, EDGE_LB), 64)?;
            }
            EDGE_LA => push_grow(descent, (c0 + 1, EDGE_H), 64)?,
            _ => push_grow(descent, (c0, EDGE_H), 64)?,
        }
    }
    Ok(())
}

impl Wrap {
    /// The table of `tree`'s sides, from the initial grid's side edges.
    pub fn new(tree: &Tree) -> Result<Wrap> {
        let (i, j) = tree.grid();
        let mut sides: [Vec<Along>; 4] = Default::default();
        for (side, v) in sides.iter_mut().enumerate() {
            let n = if side < 2 { j } else { i } as usize;
            try_grow(v, n)?;
            v.resize(
                n,
                Along {
                    t: 0,
                    edge: EDGE_H,
                    low: true,
                },
            );
        }
        for &SideEdge {
            element,
            side,
            segment,
            edge,
            low_start,
        } in tree.side_edges()
        {
            sides[side as usize][segment as usize] = Along {
                t: element,
                edge,
                low: low_start,
            };
        }
        debug_assert!(sides.iter().flatten().all(|a| a.t != 0), "a side uncovered");
        Ok(Wrap { sides })
    }

    /// The edges of leaf `t` on the sides (at most two: a triangle has at most one edge on a
    /// vertical line and one on a horizontal), left in `s.tracks[..n]`; returns `n`. One walk
    /// up to the initial ancestor, one back down.
    fn trace(&self, tree: &Tree, t: u32, s: &mut WrapScratch) -> Result<usize> {
        let WrapScratch { digits, tracks, .. } = s;
        digits.clear();
        let initial = tree.initial_elements();
        let mut i = t;
        while i >= initial {
            push_grow(digits, tree.digit(i), 64)?;
            i = tree.parent(i);
        }
        let edges = tree.side_edges();
        let first = edges.partition_point(|e| e.element < i);
        let mut n = 0;
        for e in edges[first..].iter().take_while(|e| e.element == i) {
            let track = &mut tracks[n];
            track.halves.clear();
            try_grow(&mut track.halves, digits.len().div_ceil(2))?;
            let (mut edge, mut low) = (e.edge, e.low_start);
            let mut reaches = true;
            for &d in digits.iter().rev() {
                let Some((next, next_low, half)) = step(edge, low, d) else {
                    reaches = false;
                    break;
                };
                (edge, low) = (next, next_low);
                track.halves.extend(half);
            }
            if reaches {
                (track.side, track.segment, track.edge, track.low) = (e.side, e.segment, edge, low);
                n += 1;
            }
        }
        Ok(n)
    }

    /// Calls `visit` with every in-sample leaf that in-sample leaf `t` touches across the wrap
    /// (once per contact: a leaf met across two of `t`'s edges is visited twice).
    pub fn contacts(
        &self,
        tree: &Tree,
        t: u32,
        s: &mut WrapScratch,
        visit: &mut impl FnMut(u32),
    ) -> Result<()> {
        let n = self.trace(tree, t, s)?;
        let WrapScratch {
            tracks, descent, ..
        } = s;
        for track in &tracks[..n] {
            let mut at = self.sides[usize::from(track.side ^ 1)][track.segment as usize];
            let mut halves = track.halves.iter();
            loop {
                if tree.flag(at.t) != SPLIT {
                    if tree.flag(at.t) == IN_SAMPLE {
                        visit(at.t);
                    }
                    break;
                }
                if at.edge != EDGE_H {
                    at = leg_child(tree, at.t, at.edge, at.low);
                } else if let Some(&half) = halves.next() {
                    at = half_child(tree, at.t, at.low, half);
                } else {
                    // the same piece of the side as t's edge, split: its leaves along it
                    along(tree, at.t, at.edge, descent, visit)?;
                    break;
                }
            }
        }
        Ok(())
    }

    /// The in-sample leaf across the wrap from `t`'s hypotenuse that holds all of it (so is
    /// at least as large), if `t`'s hypotenuse lies on a side: the one triangle across the
    /// wrap whose co-ordination rises by one when `t` splits (the halves of the hypotenuse
    /// then touch it as two triangles).
    pub fn affected(&self, tree: &Tree, t: u32, s: &mut WrapScratch) -> Result<Option<u32>> {
        let n = self.trace(tree, t, s)?;
        let Some(track) = s.tracks[..n].iter().find(|k| k.edge == EDGE_H) else {
            return Ok(None);
        };
        let mut at = self.sides[usize::from(track.side ^ 1)][track.segment as usize];
        let mut halves = track.halves.iter();
        loop {
            if tree.flag(at.t) != SPLIT {
                return Ok((tree.flag(at.t) == IN_SAMPLE).then_some(at.t));
            }
            if at.edge != EDGE_H {
                at = leg_child(tree, at.t, at.edge, at.low);
            } else if let Some(&half) = halves.next() {
                at = half_child(tree, at.t, at.low, half);
            } else {
                // smaller triangles across: each touched one half of t, and touches one child
                return Ok(None);
            }
        }
    }

    /// Calls `add` once per contact across the wrap for each of the two leaves in it (so
    /// `add(t)` as many times as `t` has contacts across the sides), for every leaf at once:
    /// the two sides of each unit segment are walked down together, halving where both hold a
    /// hypotenuse, until one of them reaches a leaf, which touches every leaf of the other
    /// along that piece.
    pub fn fill(&self, tree: &Tree, add: &mut impl FnMut(u32)) -> Result<()> {
        let mut stack: Vec<(Along, Along)> = Vec::new();
        let mut descent = Vec::new();
        for (near, far) in [(1usize, 0usize), (3, 2)] {
            for (&a, &b) in self.sides[near].iter().zip(&self.sides[far]) {
                push_grow(&mut stack, (a, b), 64)?;
                while let Some((a, b)) = stack.pop() {
                    let (a_leaf, b_leaf) = (tree.flag(a.t) != SPLIT, tree.flag(b.t) != SPLIT);
                    if a_leaf || b_leaf {
                        let (leaf, other) = if a_leaf { (a, b) } else { (b, a) };
                        if tree.flag(leaf.t) != IN_SAMPLE {
                            continue; // a void touches nothing
                        }
                        along(tree, other.t, other.edge, &mut descent, &mut |x| {
                            add(x);
                            add(leaf.t);
                        })?;
                    } else if a.edge != EDGE_H {
                        push_grow(&mut stack, (leg_child(tree, a.t, a.edge, a.low), b), 64)?;
                    } else if b.edge != EDGE_H {
                        push_grow(&mut stack, (a, leg_child(tree, b.t, b.edge, b.low)), 64)?;
                    } else {
                        for half in 0..2 {
                            let pair = (
                                half_child(tree, a.t, a.low, half),
                                half_child(tree, b.t, b.low, half),
                            );
                            push_grow(&mut stack, pair, 64)?;
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Bytes held by the table (capacity).
    pub fn heap_bytes(&self) -> usize {
        self.sides
            .iter()
            .map(|v| v.capacity() * std::mem::size_of::<Along>())
            .sum()
    }
}
