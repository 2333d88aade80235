//! The yardstick: the same right-isosceles bisection tree as the engine, with the co-ordination
//! numbers kept current the way an engineer would without the paper's search, through a pointer
//! from every element to its equal-or-larger neighbour across each of its three edges. Plain
//! structure-of-arrays, 32-bit indices, no error handling beyond asserts: what the paper's
//! compact arrays and search are measured against, not part of the engine.
//!
//! `across[e][x]` for edge `e` ([`H`], [`LA`], [`LB`]) of element `x` is the element of `x`'s
//! depth across that edge in the uniform refinement of that depth, or, where that element does
//! not exist, the leaf (larger) that covers the place; [`FAR`] beyond the master's hypotenuse,
//! [`SIDE`] on its legs (the sample's base and left sides). The children of a split inherit
//! theirs from the parent by the geometry of the split (digit 0 is `(M; B, R)`, digit 1 is
//! `(M; R, A)`): a child's hypotenuse is a leg of its parent, its legs are the median (shared
//! with its sibling) and half of its parent's hypotenuse; legs meet legs of the other kind. The
//! deeper elements across the split triangle's edges, which pointed at it, are re-pointed at
//! the child that now covers them. A leaf's co-ordination is the IN_SAMPLE and BOUNDARY leaves
//! along its edges plus one for an edge on the base or left side, as the engine counts it.
//!
//! Included by `benches/splits.rs` and, as the check that it counts what the engine counts,
//! by `tests/geometry.rs`.

#![allow(dead_code)]

use _core::tree::{Tree, BOUNDARY, IN_SAMPLE, SPLIT};

/// Edge indices: the hypotenuse and the legs `RA`, `RB`.
pub const H: usize = 0;
pub const LA: usize = 1;
pub const LB: usize = 2;
/// Beyond the master's hypotenuse: nothing.
pub const FAR: u32 = u32::MAX;
/// The master's legs: the sample's base and left sides.
pub const SIDE: u32 = u32::MAX - 1;

/// The children (first `c0`) of a split element whose edge `e` lies on a line that reach it,
/// with their edge on it.
fn along_children(descent: &mut Vec<(u32, u8)>, c0: u32, e: u8) {
    match e as usize {
        // both children have half of the hypotenuse as a leg
        H => descent.extend([(c0, LA as u8), (c0 + 1, LB as u8)]),
        // a leg is the hypotenuse of one child
        LA => descent.push((c0 + 1, H as u8)),
        _ => descent.push((c0, H as u8)),
    }
}

/// The tree and its neighbour pointers, one array per field.
pub struct Pointers {
    /// `C0[]` (0 for a leaf); `C1 = C0 + 1`.
    pub child0: Vec<u32>,
    /// Digits of the element's string.
    pub depth: Vec<u16>,
    /// `F[]`.
    pub flag: Vec<u8>,
    /// Equal-or-larger element across each edge.
    pub across: [Vec<u32>; 3],
    /// Co-ordination of each in-sample leaf (0 elsewhere).
    pub coordination: Vec<u32>,
    /// Scratch stack of the walks along an edge.
    descent: Vec<(u32, u8)>,
}

impl Pointers {
    /// The pointers of an existing tree (the engine's initial grid, or any later tree), by one
    /// walk down from the master, and the co-ordination of its in-sample leaves.
    pub fn new(tree: &Tree) -> Pointers {
        let n = tree.len();
        let mut p = Pointers {
            child0: (0..n as u32).map(|e| tree.child0(e)).collect(),
            depth: (0..n as u32).map(|e| tree.depth(e) as u16).collect(),
            flag: (0..n as u32).map(|e| tree.flag(e)).collect(),
            across: [vec![FAR; n], vec![SIDE; n], vec![SIDE; n]],
            coordination: vec![0; n],
            descent: Vec::new(),
        };
        let mut stack = vec![0u32];
        while let Some(t) = stack.pop() {
            if p.flag[t as usize] == SPLIT {
                let (a, b) = p.inherit(t);
                stack.extend([a, b]);
            }
        }
        for t in 0..n as u32 {
            if p.flag[t as usize] == IN_SAMPLE {
                p.coordination[t as usize] = p.count(t);
            }
        }
        p
    }

    /// Room for `elements` elements in every array.
    pub fn reserve(&mut self, elements: usize) {
        let extra = elements.saturating_sub(self.flag.len());
        self.child0.reserve(extra);
        self.depth.reserve(extra);
        self.flag.reserve(extra);
        for a in &mut self.across {
            a.reserve(extra);
        }
        self.coordination.reserve(extra);
    }

    /// Give the children of split element `t` (already appended) their pointers from `t`'s.
    fn inherit(&mut self, t: u32) -> (u32, u32) {
        let c0 = self.child0[t as usize];
        let d = self.depth[t as usize];
        let child = |x: u32, second: bool| {
            if x < SIDE && self.flag[x as usize] == SPLIT && self.depth[x as usize] == d {
                self.child0[x as usize] + u32::from(second)
            } else {
                x
            }
        };
        let (h, la, lb) = (
            self.across[H][t as usize],
            self.across[LA][t as usize],
            self.across[LB][t as usize],
        );
        // child 0 (M; B, R): H = parent's RB, LA = MB (half of AB), LB = MR (the median)
        let zero = [child(lb, true), child(h, true), c0 + 1];
        // child 1 (M; R, A): H = parent's RA, LA = MR, LB = MA (half of AB)
        let one = [child(la, false), c0, child(h, false)];
        for (a, (z, o)) in self.across.iter_mut().zip(zero.into_iter().zip(one)) {
            a[c0 as usize] = z;
            a[c0 as usize + 1] = o;
        }
        (c0, c0 + 1)
    }

    /// Co-ordination of in-sample leaf `t` from its pointers.
    fn count(&mut self, t: u32) -> u32 {
        let across = [H, LA, LB].map(|e| self.across[e][t as usize]);
        let mut c = u32::from(across.contains(&SIDE));
        // across H is the other element's H; across LA its LB; across LB its LA
        for (x, edge) in across.into_iter().zip([H, LB, LA]) {
            c += self.count_along(x, edge as u8);
        }
        c
    }

    /// IN_SAMPLE and BOUNDARY leaves of `x`'s subtree (or `x`, a leaf) that reach its edge
    /// `edge`.
    fn count_along(&mut self, x: u32, edge: u8) -> u32 {
        if x >= SIDE {
            return 0;
        }
        let mut count = 0;
        self.descent.clear();
        self.descent.push((x, edge));
        while let Some((m, e)) = self.descent.pop() {
            let f = self.flag[m as usize];
            if f != SPLIT {
                count += u32::from(f == IN_SAMPLE || f == BOUNDARY);
                continue;
            }
            along_children(&mut self.descent, self.child0[m as usize], e);
        }
        count
    }

    /// Point every element of `x`'s subtree strictly below `x` that reaches `x`'s edge `edge`
    /// at `to` (they pointed at the leaf that has just split).
    fn repoint_along(&mut self, x: u32, edge: u8, to: u32) {
        self.descent.clear();
        self.descent.push((x, edge));
        while let Some((m, e)) = self.descent.pop() {
            if m != x {
                self.across[e as usize][m as usize] = to;
            }
            if self.flag[m as usize] != SPLIT {
                continue;
            }
            along_children(&mut self.descent, self.child0[m as usize], e);
        }
    }

    /// Split in-sample leaf `t`: append its children (digit 0, then 1), give them pointers and
    /// co-ordination numbers, re-point the smaller elements across `t`'s edges at the child
    /// that covers them, and add one to the equal-or-larger in-sample leaf across `t`'s
    /// hypotenuse. Returns the children.
    pub fn split(&mut self, t: u32) -> (u32, u32) {
        assert_eq!(self.flag[t as usize], IN_SAMPLE, "split of element {t}");
        let c0 = self.flag.len() as u32;
        let d = self.depth[t as usize];
        for _ in 0..2 {
            self.child0.push(0);
            self.depth.push(d + 1);
            self.flag.push(IN_SAMPLE);
            for a in &mut self.across {
                a.push(0);
            }
            self.coordination.push(0);
        }
        self.child0[t as usize] = c0;
        self.flag[t as usize] = SPLIT;
        self.coordination[t as usize] = 0;
        self.inherit(t);
        // The same-size elements across t's edges, if split, have smaller elements along the
        // edge that pointed at t: across H they meet the halves (child 0 of x meets MA, which
        // is child 1's; child 1 of x meets MB, child 0's); across a leg they meet the child
        // whose hypotenuse that leg is (LA is child 1's, LB child 0's).
        let same = |p: &Pointers, x: u32| {
            x < SIDE && p.flag[x as usize] == SPLIT && p.depth[x as usize] == d
        };
        let [h, la, lb] = [H, LA, LB].map(|e| self.across[e][t as usize]);
        if same(self, h) {
            let x0 = self.child0[h as usize];
            self.repoint_along(x0, LA as u8, c0 + 1);
            self.across[LA][x0 as usize] = c0 + 1;
            self.repoint_along(x0 + 1, LB as u8, c0);
            self.across[LB][x0 as usize + 1] = c0;
        }
        if same(self, la) {
            self.repoint_along(la, LB as u8, c0 + 1);
        }
        if same(self, lb) {
            self.repoint_along(lb, LA as u8, c0);
        }
        // The equal-or-larger leaf across the hypotenuse now touches both halves.
        if h < SIDE && self.flag[h as usize] == IN_SAMPLE {
            self.coordination[h as usize] += 1;
        }
        for c in [c0, c0 + 1] {
            self.coordination[c as usize] = self.count(c);
        }
        (c0, c0 + 1)
    }

    /// Bytes per element of the arrays.
    pub const BYTES_PER_ELEMENT: usize = 4 + 2 + 1 + 12 + 4;
}
