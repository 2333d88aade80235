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

/// A sample: the paper's arrays plus the stored co-ordination number of every in-sample leaf.
#[derive(Debug, Clone)]
pub struct Tree {
    /// `P[]`: parent of each element (`P[0] = 0`).
    pub(crate) p: Vec<u32>,
    /// `C0[]`, `C1[]`: children with last digit 0 and 1 (0 for a leaf).
    pub(crate) c0: Vec<u32>,
    pub(crate) c1: Vec<u32>,
    /// `Z[]`: last digit of each element's binary string.
    pub(crate) z: Vec<u8>,
    /// `F[]`: one of the [`Flag`] values.
    pub(crate) f: Vec<u8>,
    /// Co-ordination number of each in-sample leaf, kept current by [`Tree::split`]; 0 elsewhere.
    pub(crate) coordination: Vec<u32>,
    /// Number of digits of each element's string (master = 1). Stored because the fracture
    /// probability needs the size of every triangle in every pass.
    pub(crate) digits: Vec<u16>,
    grid: (u32, u32),
    /// Smallest `n` with `i + j <= 2^n`; the grid takes `2n` passes.
    n: u32,
    /// Un-split elements outside the sample after the initial grid (BOUNDARY + DISCARDED).
    outside: u32,
    n_in_sample: u64,
    /// Reused digit buffer of the search, so a query allocates nothing.
    scratch: Vec<u8>,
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
        let mut tree = Tree {
            p: vec![MASTER],
            c0: vec![0],
            c1: vec![0],
            z: vec![0],
            f: vec![IN_SAMPLE],
            coordination: vec![0],
            digits: vec![1],
            grid: (i, j),
            n,
            outside: 0,
            n_in_sample: 0,
            scratch: Vec::new(),
        };
        // Vertices (right angle R, then A, B counter-clockwise) of each element, used only here.
        let mut vertices: Vec<[(i64, i64); 3]> = vec![[(0, 0), (side, 0), (0, side)]];
        let (w, hgt) = (i64::from(i), i64::from(j));
        let overlaps = |v: &[(i64, i64); 3]| triangle_overlaps_rectangle(v, w, hgt);
        for _pass in 0..2 * n {
            let end = tree.p.len();
            for t in 0..end {
                if tree.f[t] == SPLIT || !overlaps(&vertices[t]) {
                    continue;
                }
                let [r, a, b] = vertices[t];
                let m = ((a.0 + b.0) / 2, (a.1 + b.1) / 2);
                debug_assert!((a.0 + b.0) % 2 == 0 && (a.1 + b.1) % 2 == 0);
                // Digit 0 is the +135° child (M; B, R), digit 1 the −135° child (M; R, A).
                vertices.push([m, b, r]);
                vertices.push([m, r, a]);
                tree.append_children(t as u32);
                tree.f[t] = SPLIT;
            }
        }
        for (t, v) in vertices.iter().enumerate() {
            if tree.f[t] == SPLIT {
                continue;
            }
            tree.f[t] = if overlaps(v) {
                tree.n_in_sample += 1;
                IN_SAMPLE
            } else if touches_top_or_right(v, w, hgt) {
                tree.outside += 1;
                BOUNDARY
            } else {
                tree.outside += 1;
                DISCARDED
            };
        }
        for t in 0..tree.p.len() as u32 {
            if tree.f[t as usize] == IN_SAMPLE {
                tree.coordination[t as usize] = tree.search_coordination(t);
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
        let mut tree = Tree::new(grid.0, grid.1)?;
        let n = p.len();
        if [c0.len(), c1.len(), z.len(), f.len(), coordination.len()] != [n; 5] {
            return Err(bad("arrays of different lengths".into()));
        }
        let initial = tree.p.len();
        if n < initial || n > u32::MAX as usize || (n - initial) % 2 != 0 {
            return Err(bad(format!("{n} elements")));
        }
        if p[..initial] != tree.p[..] || z[..initial] != tree.z[..] {
            return Err(bad("the initial grid differs from this grid's".into()));
        }
        let mut digits = std::mem::take(&mut tree.digits);
        digits.resize(n, 0);
        for e in initial..n {
            let (parent, first) = (p[e] as usize, e - (e - initial) % 2);
            let ok = parent < first
                && c0[parent] as usize == first
                && c1[parent] as usize == first + 1
                && z[e] as usize == e - first
                && p[first] == p[first + 1];
            if !ok {
                return Err(bad(format!(
                    "element {e} is not a child appended by a split"
                )));
            }
            if u32::from(digits[parent]) >= MAX_DIGITS {
                return Err(bad(format!(
                    "element {e} is deeper than {MAX_DIGITS} digits"
                )));
            }
            digits[e] = digits[parent] + 1;
        }
        let (mut in_sample, mut outside) = (0u64, 0u32);
        for e in 0..n {
            let leaf = c0[e] == 0 && c1[e] == 0;
            let expected_split = !leaf;
            if expected_split != (f[e] == SPLIT) || f[e] > DISCARDED {
                return Err(bad(format!("flag {} of element {e}", f[e])));
            }
            if e < initial && f[e] != tree.f[e] && !(tree.f[e] == IN_SAMPLE && f[e] == SPLIT) {
                return Err(bad(format!("flag of initial element {e} changed")));
            }
            if e >= initial && f[e] != SPLIT && f[e] != IN_SAMPLE {
                return Err(bad(format!("element {e} outside the sample")));
            }
            match f[e] {
                IN_SAMPLE => in_sample += 1,
                BOUNDARY | DISCARDED => outside += 1,
                _ => {}
            }
            if (f[e] == IN_SAMPLE) != (coordination[e] != 0) {
                return Err(bad(format!("co-ordination of element {e}")));
            }
        }
        if outside != tree.outside {
            return Err(bad(format!("{outside} triangles outside the sample")));
        }
        let mut rebuilt = Tree {
            p,
            c0,
            c1,
            z,
            f,
            coordination,
            digits,
            grid,
            n: tree.n,
            outside,
            n_in_sample: in_sample,
            scratch: Vec::new(),
        };
        // The stored co-ordination must be the search's: a cheap check of every leaf would
        // cost a whole search pass, so check a spread of them.
        let leaves = rebuilt.leaves();
        let step = (leaves.len() / 1024).max(1);
        for &t in leaves.iter().step_by(step) {
            if rebuilt.search_coordination(t) != rebuilt.coordination[t as usize] {
                return Err(bad(format!("stored co-ordination of element {t}")));
            }
        }
        Ok(rebuilt)
    }

    fn append_children(&mut self, t: u32) -> (u32, u32) {
        let first = self.p.len() as u32;
        let digits = self.digits[t as usize] + 1;
        for digit in 0..2u8 {
            self.p.push(t);
            self.c0.push(0);
            self.c1.push(0);
            self.z.push(digit);
            self.f.push(IN_SAMPLE);
            self.coordination.push(0);
            self.digits.push(digits);
        }
        self.c0[t as usize] = first;
        self.c1[t as usize] = first + 1;
        (first, first + 1)
    }

    /// Fracture in-sample leaf `t`: append its two children (digit 0, then 1), give them their
    /// co-ordination numbers by the search, and add one to the co-ordination of the triangle on
    /// `t`'s hypotenuse that is at least as large, if it is in the sample (paper, "Calculating the
    /// probabilities"). Returns the children's indices.
    pub fn split(&mut self, t: u32) -> Result<(u32, u32)> {
        self.check_in_sample(t)?;
        let len = self.p.len() as u64;
        if len + 2 > u64::from(u32::MAX) {
            return Err(Error::CapacityExceeded {
                requested: len + 2,
                limit: u64::from(u32::MAX),
            });
        }
        if u32::from(self.digits[t as usize]) >= MAX_DIGITS {
            return Err(Error::InvalidParameter {
                name: "string length",
                allowed: format!("at most {MAX_DIGITS} digits"),
                got: format!("a split of element {t}, which already has {MAX_DIGITS}"),
            });
        }
        let affected = self.affected_triangle(t);
        let (a, b) = self.append_children(t);
        self.f[t as usize] = SPLIT;
        self.coordination[t as usize] = 0;
        self.coordination[a as usize] = self.search_coordination(a);
        self.coordination[b as usize] = self.search_coordination(b);
        if let Some(x) = affected {
            self.coordination[x as usize] += 1;
        }
        self.n_in_sample += 1;
        Ok((a, b))
    }

    /// Reserve room for the arrays to hold a sample of `k` in-sample triangles without
    /// reallocating: `N(k) = 2(k + z) − 1` elements (paper, "Derivation of the initial grid").
    pub fn reserve_for(&mut self, k: u64) -> Result<()> {
        let need = self.elements_for(k)?;
        let extra = (need as usize).saturating_sub(self.p.len());
        self.p.reserve_exact(extra);
        self.c0.reserve_exact(extra);
        self.c1.reserve_exact(extra);
        self.z.reserve_exact(extra);
        self.f.reserve_exact(extra);
        self.coordination.reserve_exact(extra);
        self.digits.reserve_exact(extra);
        Ok(())
    }

    /// `N(k) = 2(k + z) − 1`: elements needed for `k` in-sample triangles.
    pub fn elements_for(&self, k: u64) -> Result<u64> {
        let need = 2 * (k + u64::from(self.outside)) - 1;
        if need > u64::from(u32::MAX) {
            return Err(Error::CapacityExceeded {
                requested: need,
                limit: u64::from(u32::MAX),
            });
        }
        Ok(need)
    }

    pub(crate) fn check_index(&self, t: u64) -> Result<u32> {
        if t >= self.p.len() as u64 {
            return Err(Error::IndexOutOfRange {
                index: t,
                len: self.p.len() as u64,
            });
        }
        Ok(t as u32)
    }

    pub(crate) fn check_in_sample(&self, t: u32) -> Result<()> {
        self.check_index(u64::from(t))?;
        if self.f[t as usize] != IN_SAMPLE {
            return Err(Error::NotInSample {
                index: t,
                flag: self.f[t as usize],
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
        let mut s = Vec::with_capacity(self.digits[t as usize] as usize);
        let mut i = t;
        while i != MASTER {
            s.push(self.z[i as usize]);
            i = self.p[i as usize];
        }
        s.push(self.z[MASTER as usize]);
        s.reverse();
        s
    }

    /// Number of digits of `t`'s string (the master has 1).
    pub fn depth(&self, t: u32) -> u32 {
        u32::from(self.digits[t as usize])
    }

    /// Size order `r`: splits since the initial grid (negative for the grid's ancestors).
    pub fn size_order(&self, t: u32) -> i64 {
        i64::from(self.digits[t as usize]) - i64::from(2 * self.n + 1)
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
        self.p.len()
    }
    pub fn is_empty(&self) -> bool {
        self.p.is_empty()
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
    pub fn parents(&self) -> &[u32] {
        &self.p
    }
    pub fn children0(&self) -> &[u32] {
        &self.c0
    }
    pub fn children1(&self) -> &[u32] {
        &self.c1
    }
    pub fn last_digits(&self) -> &[u8] {
        &self.z
    }
    pub fn flags(&self) -> &[u8] {
        &self.f
    }
    pub fn coordination(&self) -> &[u32] {
        &self.coordination
    }
    pub fn digit_counts(&self) -> &[u16] {
        &self.digits
    }
    /// Indices of the in-sample leaves, in creation order.
    pub fn leaves(&self) -> Vec<u32> {
        (0..self.f.len() as u32)
            .filter(|&t| self.f[t as usize] == IN_SAMPLE)
            .collect()
    }
    /// Triangles in the sample per size order r (index r).
    pub fn counts_by_order(&self) -> Vec<u64> {
        let mut counts: Vec<u64> = Vec::new();
        for (t, &flag) in self.f.iter().enumerate() {
            if flag == IN_SAMPLE {
                let r = self.size_order(t as u32) as usize;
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
        self.p.capacity() * 4
            + self.c0.capacity() * 4
            + self.c1.capacity() * 4
            + self.z.capacity()
            + self.f.capacity()
            + self.coordination.capacity() * 4
            + self.digits.capacity() * 2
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
