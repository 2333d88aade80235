//! The chronological arrays of the paper's section "Representation of triangles" and the
//! "Derivation of the initial grid".
//!
//! Element 0 is the master triangle, string "0". Splitting element `t` appends its two children,
//! digit 0 (the +135° rotation) then digit 1 (−135°), so every child has a higher index than its
//! parent and `C1[t] = C0[t] + 1`. The search routines rely on the first property.

use crate::error::{Error, Result};
use crate::search;

/// `F[]` values (paper: SPLIT, IN_SAMPLE, BOUNDARY, DISCARDED).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Flag {
    Split = 0,
    InSample = 1,
    /// Outside the sample, un-split, touching its top or right side along an edge of positive
    /// length: counted as a neighbour by the search.
    Boundary = 2,
    /// Outside the sample and not touching its top or right side.
    Discarded = 3,
}

pub const SPLIT: u8 = Flag::Split as u8;
pub const IN_SAMPLE: u8 = Flag::InSample as u8;
pub const BOUNDARY: u8 = Flag::Boundary as u8;
pub const DISCARDED: u8 = Flag::Discarded as u8;

impl Flag {
    pub fn name_of(flag: u8) -> &'static str {
        match flag {
            SPLIT => "SPLIT",
            IN_SAMPLE => "IN_SAMPLE",
            BOUNDARY => "BOUNDARY",
            DISCARDED => "DISCARDED",
            _ => "invalid",
        }
    }
}

/// Index of the master triangle. A `C0`/`C1` entry of 0 on a leaf means "no child": the master
/// is never anyone's child.
pub const MASTER: u32 = 0;

/// Largest grid side accepted by [`Tree::new`].
pub const MAX_GRID_SIDE: u32 = 4096;

/// Largest string length (digits, the master's "0" included). `u16` keeps per-element depth in
/// two bytes; a string this long would describe a grain 2^-32000 times the initial size.
pub const MAX_DIGITS: u32 = u16::MAX as u32;

/// One element of the paper's arrays. The engine keeps the arrays interleaved, one 16-byte
/// record per element, because the search reads `P`, `C0`, `Z` and `F` of the same element
/// together: one cache line per step of the walk instead of four. `C1` is not stored: the
/// children of a split are appended together, so `C1[t] = C0[t] + 1` (paper, "Derivation of the
/// initial grid"). The Python arrays are rebuilt from these records and are unchanged.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[repr(C)]
pub(crate) struct Node {
    /// `P[]`: the parent (`P[0] = 0`).
    pub(crate) p: u32,
    /// `C0[]`: the child with last digit 0; 0 for a leaf.
    pub(crate) c0: u32,
    /// Co-ordination number of an in-sample leaf, kept current by [`Tree::split`]; 0 elsewhere.
    pub(crate) coordination: u32,
    /// Number of digits of the element's string (master = 1). Stored because the fracture
    /// probability needs the size of every triangle in every pass.
    pub(crate) digits: u16,
    /// `Z[]` in bit 0 and `F[]` in bits 1–2.
    pub(crate) zf: u8,
    /// Free for the samplers' bookkeeping (a triangle selected in the current pass).
    pub(crate) mark: u8,
}

impl Node {
    #[inline]
    pub(crate) fn z(&self) -> u8 {
        self.zf & 1
    }
    #[inline]
    pub(crate) fn f(&self) -> u8 {
        (self.zf >> 1) & 3
    }
    #[inline]
    pub(crate) fn set_f(&mut self, flag: u8) {
        self.zf = (self.zf & 1) | (flag << 1);
    }
    #[inline]
    pub(crate) fn c1(&self) -> u32 {
        if self.c0 == 0 {
            0
        } else {
            self.c0 + 1
        }
    }
}

/// A sample: the paper's arrays plus the stored co-ordination number of every in-sample leaf.
#[derive(Debug, Clone)]
pub struct Tree {
    pub(crate) nodes: Vec<Node>,
    grid: (u32, u32),
    /// Smallest `n` with `i + j <= 2^n`; the grid takes `2n` passes.
    n: u32,
    /// Un-split elements outside the sample after the initial grid (BOUNDARY + DISCARDED).
    outside: u32,
    n_in_sample: u64,
    /// Upper bounds on the co-ordination and string length of any in-sample leaf (running
    /// maxima: they never decrease), so a pass can size its table of probabilities.
    max_coordination: u32,
    max_digits: u16,
    /// Reused buffers of the search, so a query allocates nothing.
    scratch: Vec<u8>,
    chain: search::Ancestors,
}

impl Tree {
    /// Derive the initial `i × j` grid (paper, "Derivation of the initial grid").
    ///
    /// The master triangle has its right angle at the origin and its equal sides, of length `h`,
    /// along the axes; the sample is the rectangle `[0, h i / 2^n] × [0, h j / 2^n]` in its
    /// corner. `2n` passes split every leaf whose interior overlaps the rectangle's. The flags are
    /// decided with exact integer coordinates in units of `h / 2^n`, in which the rectangle is
    /// `[0, i] × [0, j]` and every vertex created by the `2n` passes is a lattice point.
    pub fn new(i: u32, j: u32) -> Result<Tree> {
        for (name, v) in [("grid columns i", i), ("grid rows j", j)] {
            if !(1..=MAX_GRID_SIDE).contains(&v) {
                return Err(Error::InvalidParameter {
                    name,
                    allowed: format!("an integer in [1, {MAX_GRID_SIDE}]"),
                    got: v.to_string(),
                });
            }
        }
        let mut n = 0u32;
        while (1u64 << n) < u64::from(i + j) {
            n += 1;
        }
        let side = 1i64 << n;
        let mut master = Node {
            digits: 1,
            ..Node::default()
        };
        master.set_f(IN_SAMPLE);
        let mut tree = Tree {
            nodes: vec![master],
            grid: (i, j),
            n,
            outside: 0,
            n_in_sample: 0,
            max_coordination: 3,
            max_digits: 1,
            scratch: Vec::new(),
            chain: search::Ancestors::default(),
        };
        // Vertices (right angle R, then A, B counter-clockwise) of each element, used only here.
        let mut vertices: Vec<[(i64, i64); 3]> = vec![[(0, 0), (side, 0), (0, side)]];
        let (w, hgt) = (i64::from(i), i64::from(j));
        let overlaps = |v: &[(i64, i64); 3]| triangle_overlaps_rectangle(v, w, hgt);
        for _pass in 0..2 * n {
            let end = tree.nodes.len();
            for t in 0..end {
                if tree.nodes[t].f() == SPLIT || !overlaps(&vertices[t]) {
                    continue;
                }
                let [r, a, b] = vertices[t];
                let m = ((a.0 + b.0) / 2, (a.1 + b.1) / 2);
                debug_assert!((a.0 + b.0) % 2 == 0 && (a.1 + b.1) % 2 == 0);
                // Digit 0 is the +135° child (M; B, R), digit 1 the −135° child (M; R, A).
                vertices.push([m, b, r]);
                vertices.push([m, r, a]);
                tree.append_children(t as u32);
                tree.nodes[t].set_f(SPLIT);
            }
        }
        for (t, v) in vertices.iter().enumerate() {
            if tree.nodes[t].f() == SPLIT {
                continue;
            }
            let flag = if overlaps(v) {
                tree.n_in_sample += 1;
                IN_SAMPLE
            } else if touches_top_or_right(v, w, hgt) {
                tree.outside += 1;
                BOUNDARY
            } else {
                tree.outside += 1;
                DISCARDED
            };
            tree.nodes[t].set_f(flag);
        }
        for t in 0..tree.nodes.len() as u32 {
            if tree.flag(t) == IN_SAMPLE {
                tree.nodes[t as usize].coordination = tree.search_coordination(t);
                tree.max_digits = tree.max_digits.max(tree.nodes[t as usize].digits);
            }
        }
        Ok(tree)
    }

    /// Rebuild a tree from saved arrays, checking that they describe a sample this engine
    /// could have made: the initial grid of `i × j` as [`Tree::new`] derives it, then splits of
    /// in-sample leaves only, each appending its two children. Anything else is an error, never
    /// a panic, so a damaged file cannot produce a tree that breaks the search.
    #[allow(clippy::too_many_arguments)]
    pub fn from_parts(
        grid: (u32, u32),
        p: Vec<u32>,
        c0: Vec<u32>,
        c1: Vec<u32>,
        z: Vec<u8>,
        f: Vec<u8>,
        coordination: Vec<u32>,
    ) -> Result<Tree> {
        let bad = |why: String| Error::InvalidParameter {
            name: "saved sample",
            allowed: "arrays of a sample made by this engine".into(),
            got: why,
        };
        let tree = Tree::new(grid.0, grid.1)?;
        let n = p.len();
        if [c0.len(), c1.len(), z.len(), f.len(), coordination.len()] != [n; 5] {
            return Err(bad("arrays of different lengths".into()));
        }
        let initial = tree.nodes.len();
        if n < initial || n > u32::MAX as usize || (n - initial) % 2 != 0 {
            return Err(bad(format!("{n} elements")));
        }
        for e in 0..initial {
            let node = &tree.nodes[e];
            if p[e] != node.p || z[e] != node.z() {
                return Err(bad("the initial grid differs from this grid's".into()));
            }
        }
        let mut nodes = Vec::with_capacity(n);
        let (mut in_sample, mut outside) = (0u64, 0u32);
        for e in 0..n {
            let leaf = c0[e] == 0;
            let children_ok = leaf
                || ((c0[e] as usize) > e
                    && (c0[e] as usize) + 1 < n
                    && c1[e] == c0[e] + 1
                    && p[c0[e] as usize] as usize == e
                    && p[c0[e] as usize + 1] as usize == e);
            if f[e] > DISCARDED || leaf != (f[e] != SPLIT) || !children_ok {
                return Err(bad(format!("flag or children of element {e}")));
            }
            if coordination[e] as usize > n {
                return Err(bad(format!("co-ordination of element {e}")));
            }
            if leaf && c1[e] != 0 {
                return Err(bad(format!("children of leaf {e}")));
            }
            let digits = if e < initial {
                let f0 = tree.nodes[e].f();
                if f[e] != f0 && !(f0 == IN_SAMPLE && f[e] == SPLIT) {
                    return Err(bad(format!("flag of initial element {e} changed")));
                }
                tree.nodes[e].digits
            } else {
                let (parent, first) = (p[e] as usize, e - (e - initial) % 2);
                let ok = parent < first
                    && c0[parent] as usize == first
                    && z[e] as usize == e - first
                    && p[first] == p[first + 1];
                if !ok {
                    return Err(bad(format!(
                        "element {e} is not a child appended by a split"
                    )));
                }
                if f[e] != SPLIT && f[e] != IN_SAMPLE {
                    return Err(bad(format!("element {e} outside the sample")));
                }
                let d: &Node = &nodes[parent];
                if u32::from(d.digits) >= MAX_DIGITS {
                    return Err(bad(format!(
                        "element {e} is deeper than {MAX_DIGITS} digits"
                    )));
                }
                d.digits + 1
            };
            match f[e] {
                IN_SAMPLE => in_sample += 1,
                BOUNDARY | DISCARDED => outside += 1,
                _ => {}
            }
            if (f[e] == IN_SAMPLE) != (coordination[e] != 0) {
                return Err(bad(format!("co-ordination of element {e}")));
            }
            let mut node = Node {
                p: p[e],
                c0: c0[e],
                coordination: coordination[e],
                digits,
                zf: z[e] & 1,
                mark: 0,
            };
            node.set_f(f[e]);
            nodes.push(node);
        }
        if outside != tree.outside {
            return Err(bad(format!("{outside} triangles outside the sample")));
        }
        let mut rebuilt = Tree {
            nodes,
            grid,
            n: tree.n,
            outside,
            n_in_sample: in_sample,
            max_coordination: 3,
            max_digits: 1,
            scratch: Vec::new(),
            chain: search::Ancestors::default(),
        };
        for node in &rebuilt.nodes {
            if node.f() == IN_SAMPLE {
                rebuilt.max_coordination = rebuilt.max_coordination.max(node.coordination);
                rebuilt.max_digits = rebuilt.max_digits.max(node.digits);
            }
        }
        // The stored co-ordination must be the search's: checking every leaf would cost a
        // whole search pass, so check a spread of them.
        let leaves = rebuilt.leaves();
        let step = (leaves.len() / 1024).max(1);
        for &t in leaves.iter().step_by(step) {
            if rebuilt.search_coordination(t) != rebuilt.coordination_of(t) {
                return Err(bad(format!("stored co-ordination of element {t}")));
            }
        }
        Ok(rebuilt)
    }

    fn append_children(&mut self, t: u32) -> (u32, u32) {
        if self.nodes.capacity() - self.nodes.len() < 2 {
            // Grow by an eighth rather than doubling: past a reservation for N(k) the sample
            // usually needs only a few per cent more, and doubling would waste up to half.
            let extra = (self.nodes.len() / 8).max(1024);
            self.nodes.reserve_exact(extra);
        }
        let first = self.nodes.len() as u32;
        let digits = self.nodes[t as usize].digits + 1;
        for digit in 0..2u8 {
            self.nodes.push(Node {
                p: t,
                c0: 0,
                coordination: 0,
                digits,
                zf: digit | (IN_SAMPLE << 1),
                mark: 0,
            });
        }
        self.nodes[t as usize].c0 = first;
        (first, first + 1)
    }

    /// Fracture in-sample leaf `t`: append its two children (digit 0, then 1), give them their
    /// co-ordination numbers by the search, and add one to the co-ordination of the triangle on
    /// `t`'s hypotenuse that is at least as large, if it is in the sample (paper, "Calculating the
    /// probabilities"). Returns the children's indices.
    pub fn split(&mut self, t: u32) -> Result<(u32, u32)> {
        self.split_reporting(t).map(|(a, b, _)| (a, b))
    }

    /// [`Tree::split`], also returning the triangle whose co-ordination rose by one.
    pub fn split_reporting(&mut self, t: u32) -> Result<(u32, u32, Option<u32>)> {
        self.check_in_sample(t)?;
        let len = self.nodes.len() as u64;
        if len + 2 > u64::from(u32::MAX) {
            return Err(Error::CapacityExceeded {
                requested: len + 2,
                limit: u64::from(u32::MAX),
            });
        }
        if u32::from(self.nodes[t as usize].digits) >= MAX_DIGITS {
            return Err(Error::InvalidParameter {
                name: "string length",
                allowed: format!("at most {MAX_DIGITS} digits"),
                got: format!("a split of element {t}, which already has {MAX_DIGITS}"),
            });
        }
        let (mut buf, mut chain) = (
            std::mem::take(&mut self.scratch),
            std::mem::take(&mut self.chain),
        );
        chain.start(self, t);
        let affected = search::affected_from(self, &mut chain, &mut buf);
        let (a, b) = self.append_children(t);
        self.nodes[t as usize].set_f(SPLIT);
        self.nodes[t as usize].coordination = 0;
        for (child, digit) in [(a, 0u8), (b, 1u8)] {
            self.nodes[child as usize].coordination =
                search::coordination_of_child(self, (child, digit), &mut chain, &mut buf);
        }
        (self.scratch, self.chain) = (buf, chain);
        if let Some(x) = affected {
            self.nodes[x as usize].coordination += 1;
            self.max_coordination = self.max_coordination.max(self.coordination_of(x));
        }
        self.max_digits = self.max_digits.max(self.nodes[a as usize].digits);
        self.n_in_sample += 1;
        Ok((a, b, affected))
    }

    /// Reserve room for the arrays to hold a sample of `k` in-sample triangles without
    /// reallocating: `N(k) = 2(k + z) − 1` elements (paper, "Derivation of the initial grid").
    pub fn reserve_for(&mut self, k: u64) -> Result<()> {
        let need = self.elements_for(k)?;
        let extra = (need as usize).saturating_sub(self.nodes.len());
        // A failed allocation is an error, not an abort of the interpreter.
        self.nodes
            .try_reserve_exact(extra)
            .map_err(|_| Error::OutOfMemory {
                bytes: extra as u64 * std::mem::size_of::<Node>() as u64,
            })
    }

    /// `N(k) = 2(k + z) − 1`: elements needed for `k` in-sample triangles.
    pub fn elements_for(&self, k: u64) -> Result<u64> {
        let limit = u64::from(u32::MAX);
        let need = k
            .checked_add(u64::from(self.outside))
            .and_then(|x| x.checked_mul(2))
            .map_or(u64::MAX, |x| x - 1);
        if need > limit {
            return Err(Error::CapacityExceeded {
                requested: need,
                limit,
            });
        }
        Ok(need)
    }

    pub(crate) fn check_index(&self, t: u64) -> Result<u32> {
        if t >= self.nodes.len() as u64 {
            return Err(Error::IndexOutOfRange {
                index: t,
                len: self.nodes.len() as u64,
            });
        }
        Ok(t as u32)
    }

    pub(crate) fn check_in_sample(&self, t: u32) -> Result<()> {
        self.check_index(u64::from(t))?;
        if self.flag(t) != IN_SAMPLE {
            return Err(Error::NotInSample {
                index: t,
                flag: self.flag(t),
            });
        }
        Ok(())
    }

    /// Co-ordination number by the paper's search (Stages 1–3), not the stored value.
    pub fn search_coordination(&mut self, t: u32) -> u32 {
        let mut buf = std::mem::take(&mut self.scratch);
        let c = search::coordination(self, t, &mut buf);
        self.scratch = buf;
        c
    }

    /// Neighbours of in-sample leaf `t` by the paper's search, in the order the search meets
    /// them, and whether `t` has an edge on the base or left side of the sample.
    pub fn neighbours(&mut self, t: u32) -> Result<(Vec<u32>, bool)> {
        self.check_in_sample(t)?;
        let mut buf = std::mem::take(&mut self.scratch);
        let mut found = Vec::new();
        let base_or_left = search::search(self, t, &mut buf, &mut |j| found.push(j));
        self.scratch = buf;
        Ok((found, base_or_left))
    }

    /// The in-sample triangle whose co-ordination rises when `t` splits, if any.
    pub fn affected_triangle(&mut self, t: u32) -> Option<u32> {
        let mut buf = std::mem::take(&mut self.scratch);
        let a = search::affected_triangle(self, t, &mut buf);
        self.scratch = buf;
        a
    }

    /// Binary string of element `t`, first digit (the master's "0") first.
    pub fn binary_string(&self, t: u32) -> Vec<u8> {
        let mut s = Vec::with_capacity(self.depth(t) as usize);
        let mut i = t;
        while i != MASTER {
            s.push(self.digit(i));
            i = self.parent(i);
        }
        s.push(self.digit(MASTER));
        s.reverse();
        s
    }

    /// Number of digits of `t`'s string (the master has 1).
    pub fn depth(&self, t: u32) -> u32 {
        u32::from(self.nodes[t as usize].digits)
    }

    /// Size order `r`: splits since the initial grid (negative for the grid's ancestors).
    pub fn size_order(&self, t: u32) -> i64 {
        i64::from(self.nodes[t as usize].digits) - i64::from(2 * self.n + 1)
    }

    /// Equal side `d = d0 · 2^(−r/2)` of element `t`, in units where the grid has unit area.
    pub fn size(&self, t: u32) -> f64 {
        let r = self.size_order(t);
        // 2^(-r/2) as a power of two times 1 or 1/sqrt(2): exact for even r, one rounding else.
        let half = r.div_euclid(2) as i32;
        let base = self.d0() * (2f64).powi(-half);
        if r.rem_euclid(2) == 1 {
            base * std::f64::consts::FRAC_1_SQRT_2
        } else {
            base
        }
    }

    /// `h = 2^n / sqrt(i j)`: the master triangle's equal side (its "height" in the paper), for a
    /// grid of unit area.
    pub fn master_height(&self) -> f64 {
        (2f64).powi(self.n as i32) / (f64::from(self.grid.0) * f64::from(self.grid.1)).sqrt()
    }

    /// `d0 = h / 2^n`: the equal side of the initial triangles.
    pub fn d0(&self) -> f64 {
        1.0 / (f64::from(self.grid.0) * f64::from(self.grid.1)).sqrt()
    }

    pub fn len(&self) -> usize {
        self.nodes.len()
    }
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }
    pub fn grid(&self) -> (u32, u32) {
        self.grid
    }
    pub fn n(&self) -> u32 {
        self.n
    }
    /// `z` of the paper: un-split triangles outside the sample after the initial grid.
    pub fn outside(&self) -> u32 {
        self.outside
    }
    pub fn n_in_sample(&self) -> u64 {
        self.n_in_sample
    }

    /// No in-sample leaf has a larger co-ordination (a bound, not always attained).
    pub fn max_coordination(&self) -> u32 {
        self.max_coordination
    }
    /// No in-sample leaf has a larger size order (a bound).
    pub fn max_size_order(&self) -> i64 {
        i64::from(self.max_digits) - i64::from(2 * self.n + 1)
    }

    /// Ask the processor to bring element `t`'s record into cache (a hint; no effect on
    /// results, and nothing on targets without the instruction).
    #[inline]
    pub fn prefetch(&self, t: u32) {
        #[cfg(target_arch = "x86_64")]
        if let Some(node) = self.nodes.get(t as usize) {
            // SAFETY: prefetching is a hint that never faults, and the pointer is valid.
            unsafe {
                use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
                _mm_prefetch::<_MM_HINT_T0>((node as *const Node).cast::<i8>());
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = t;
    }

    /// Before the `x`-th of a batch of splits: the walk of a split starts with the triangle and
    /// its parent, two dependent cache misses on a random element, so ask for them ahead (the
    /// record of the split 16 on, and the parent of the split 8 on, whose own record was
    /// requested 8 splits ago).
    #[inline]
    pub fn prefetch_for_splits(&self, batch: &[u32], x: usize) {
        if let Some(&ahead) = batch.get(x + 16) {
            self.prefetch(ahead);
        }
        if let Some(&ahead) = batch.get(x + 8) {
            self.prefetch(self.parent(ahead));
        }
    }

    /// `P[t]`.
    #[inline]
    pub fn parent(&self, t: u32) -> u32 {
        self.nodes[t as usize].p
    }
    /// `C0[t]` (0 for a leaf).
    #[inline]
    pub fn child0(&self, t: u32) -> u32 {
        self.nodes[t as usize].c0
    }
    /// `C1[t] = C0[t] + 1` (0 for a leaf).
    #[inline]
    pub fn child1(&self, t: u32) -> u32 {
        self.nodes[t as usize].c1()
    }
    /// `Z[t]`.
    #[inline]
    pub fn digit(&self, t: u32) -> u8 {
        self.nodes[t as usize].z()
    }
    /// `F[t]`.
    #[inline]
    pub fn flag(&self, t: u32) -> u8 {
        self.nodes[t as usize].f()
    }
    /// Stored co-ordination of `t` (0 unless `t` is an in-sample leaf).
    #[inline]
    pub fn coordination_of(&self, t: u32) -> u32 {
        self.nodes[t as usize].coordination
    }

    /// `P[]` of every element (a new vector).
    pub fn parents(&self) -> Vec<u32> {
        self.nodes.iter().map(|n| n.p).collect()
    }
    /// `C0[]` of every element.
    pub fn children0(&self) -> Vec<u32> {
        self.nodes.iter().map(|n| n.c0).collect()
    }
    /// `C1[]` of every element.
    pub fn children1(&self) -> Vec<u32> {
        self.nodes.iter().map(Node::c1).collect()
    }
    /// `Z[]` of every element.
    pub fn last_digits(&self) -> Vec<u8> {
        self.nodes.iter().map(Node::z).collect()
    }
    /// `F[]` of every element.
    pub fn flags(&self) -> Vec<u8> {
        self.nodes.iter().map(Node::f).collect()
    }
    /// Co-ordination of every element (0 for those not in the sample).
    pub fn coordination(&self) -> Vec<u32> {
        self.nodes.iter().map(|n| n.coordination).collect()
    }
    /// String length of every element.
    pub fn digit_counts(&self) -> Vec<u16> {
        self.nodes.iter().map(|n| n.digits).collect()
    }
    /// Indices of the in-sample leaves, in creation order.
    pub fn leaves(&self) -> Vec<u32> {
        (0..self.nodes.len() as u32)
            .filter(|&t| self.flag(t) == IN_SAMPLE)
            .collect()
    }
    /// Triangles in the sample per size order r (index r).
    pub fn counts_by_order(&self) -> Vec<u64> {
        let mut counts: Vec<u64> = Vec::new();
        for t in 0..self.nodes.len() as u32 {
            if self.flag(t) == IN_SAMPLE {
                let r = self.size_order(t) as usize;
                if counts.len() <= r {
                    counts.resize(r + 1, 0);
                }
                counts[r] += 1;
            }
        }
        counts
    }

    /// Bytes held by the arrays (capacity, not length), for memory reports.
    pub fn heap_bytes(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<Node>()
    }
}

/// Interiors of a triangle and of the rectangle `[0, w] × [0, h]` intersect. Both are convex and
/// every edge of either lies along x, y, x + y or x − y, so they are separated iff their
/// projections on one of those four axes are (touching counts as separated: no common interior).
fn triangle_overlaps_rectangle(v: &[(i64, i64); 3], w: i64, h: i64) -> bool {
    let axes: [fn((i64, i64)) -> i64; 4] = [|p| p.0, |p| p.1, |p| p.0 + p.1, |p| p.0 - p.1];
    let rect = [(0, w), (0, h), (0, w + h), (-h, w)];
    axes.iter().zip(rect).all(|(proj, (lo, hi))| {
        let vals = v.map(proj);
        let (tmin, tmax) = (*vals.iter().min().unwrap(), *vals.iter().max().unwrap());
        tmax > lo && tmin < hi
    })
}

/// A triangle outside the rectangle has an edge sharing a positive length with its top side
/// (y = h, 0 ≤ x ≤ w) or right side (x = w, 0 ≤ y ≤ h).
fn touches_top_or_right(v: &[(i64, i64); 3], w: i64, h: i64) -> bool {
    (0..3).any(|e| {
        let (p, q) = (v[e], v[(e + 1) % 3]);
        let top = p.1 == h && q.1 == h && p.0.max(q.0).min(w) > p.0.min(q.0).max(0);
        let right = p.0 == w && q.0 == w && p.1.max(q.1).min(h) > p.1.min(q.1).max(0);
        top || right
    })
}
