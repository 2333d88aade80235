//! The chronological arrays of the paper's section "Representation of triangles", shared by
//! both dimensions: the paper's triangles and the Kuhn tetrahedra of [`crate::kuhn`] are the
//! same records of `P`, `C0`, `C1`, `Z`, `F`. What differs between them (the "Derivation of
//! the initial grid", the geometry of a split, co-ordination) is above, behind
//! [`crate::grid`]: a grid's derivation builds the tree through the `derive_*` methods and
//! gives it the [`Metric`] of its sizes, and the tree calls no module of either dimension.
//!
//! Element 0 is the master triangle, string "0". Splitting element `t` appends its two children,
//! digit 0 (the +135° rotation) then digit 1 (−135°), so every child has a higher index than its
//! parent and `C1[t] = C0[t] + 1`. The search routines rely on the first property.
//!
//! The tree stores the co-ordination number of every in-sample leaf but does not compute it:
//! the search ([`crate::search`]) is a query over the tree, and the grid ([`crate::plane`],
//! [`crate::kuhn`]), above both, keeps the stored numbers current. The tree knows nothing of
//! stress.

use std::sync::atomic::{AtomicU32, Ordering};

use crate::error::{push_grow, try_grow, Error, Result};

/// `F[]` values (paper: SPLIT, IN_SAMPLE, BOUNDARY, DISCARDED).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Flag {
    Split = 0,
    InSample = 1,
    /// Outside the sample, un-split, touching its top or right side along an edge of positive
    /// length: counted as a neighbour by the search.
    Boundary = 2,
    /// Outside the sample and not touching its top or right side; also an initial triangle
    /// made a void ([`Tree::make_voids`]): no search counts it, no pass breaks it.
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

/// Edges of a triangle `(R; A, B)` (R the right angle, A and B counter-clockwise): the
/// hypotenuse `AB` and the legs `RA`, `RB`. An edge is read from its first-named vertex
/// (`A` of `AB`, `R` of `RA` and `RB`).
pub const EDGE_H: u8 = 0;
pub const EDGE_LA: u8 = 1;
pub const EDGE_LB: u8 = 2;

/// The sides of the sample: `x = 0`, `x = i`, `y = 0`, `y = j` (lattice units). A side and
/// its opposite differ in the lowest bit.
pub const SIDE_LEFT: u8 = 0;
pub const SIDE_RIGHT: u8 = 1;
pub const SIDE_BASE: u8 = 2;
pub const SIDE_TOP: u8 = 3;

/// An edge of an initial in-sample triangle that lies on a side of the sample: which side,
/// which unit segment of it (`[segment, segment + 1]` along the side, lattice units), which
/// edge of the triangle ([`EDGE_H`], [`EDGE_LA`], [`EDGE_LB`]) and whether the edge's first
/// vertex is at the segment's lower end. Found with the grid's exact integer coordinates, as
/// the flags are; the wrap-around boundary ([`crate::wrap`]) starts its walks from these.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SideEdge {
    pub element: u32,
    pub side: u8,
    pub segment: u32,
    pub edge: u8,
    pub low_start: bool,
}

/// Index of the master triangle. A `C0`/`C1` entry of 0 on a leaf means "no child": the master
/// is never anyone's child.
pub const MASTER: u32 = 0;

/// Largest grid side accepted by [`crate::plane::derive_grid`].
pub const MAX_GRID_SIDE: u32 = 4096;

/// Largest string length (digits, the master's "0" included). `u16` keeps per-element depth in
/// two bytes; a string this long would describe a grain 2^-32000 times the initial size.
pub const MAX_DIGITS: u32 = u16::MAX as u32;

/// One element of the paper's arrays. The engine keeps the arrays interleaved, one 16-byte
/// record per element, because the search reads `P`, `C0`, `Z` and `F` of the same element
/// together: one cache line per step of the walk instead of four. `C1` is not stored: the
/// children of a split are appended together, so `C1[t] = C0[t] + 1` (paper, "Derivation of the
/// initial grid"). The Python arrays are rebuilt from these records and are unchanged.
///
/// Each record also holds its element's hypotenuse hint ([`Tree::hyp_hint`]) at no cost in
/// bytes: a leaf has no `C0` and a split element no co-ordination, so the hint takes the word
/// the element does not use (`c0` of a leaf, `coordination` of a split element), and the
/// accessors read each word only where it means what its name says.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[repr(C)]
pub(crate) struct Node {
    /// `P[]`: the parent (`P[0] = 0`).
    pub(crate) p: u32,
    /// `C0[]`: the child with last digit 0, for a split element; a leaf's hypotenuse hint.
    pub(crate) c0: u32,
    /// Co-ordination number of an in-sample leaf, kept current by
    /// [`crate::split::Sample::split`] (0 for other leaves); a split element's hypotenuse hint.
    pub(crate) coordination: u32,
    /// Number of digits of the element's string (master = 1). Stored because the fracture
    /// probability needs the size of every triangle in every pass.
    pub(crate) digits: u16,
    /// `Z[]` in bit 0 and `F[]` in bits 1–2.
    pub(crate) zf: u8,
    /// Index of the element's material ([`crate::material`]), inherited from its parent: the
    /// record's last byte, which would otherwise be padding.
    pub(crate) material: u8,
}

// The interleaved record stays one quarter of a cache line, and four 4-byte words
// ([`Shared`] relies on both).
const _: () = assert!(std::mem::size_of::<Node>() == 16 && std::mem::align_of::<Node>() == 4);

impl Node {
    /// A new child of `parent`, in the sample, co-ordination 0 (and no hint yet).
    #[inline]
    fn child(parent: u32, digit: u8, digits: u16, material: u8) -> Node {
        Node {
            p: parent,
            c0: 0,
            coordination: 0,
            digits,
            zf: digit | (IN_SAMPLE << 1),
            material,
        }
    }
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
    pub(crate) fn split(&self) -> bool {
        self.f() == SPLIT
    }
    /// `C0[]`: 0 for a leaf (whose word holds its hint).
    #[inline]
    pub(crate) fn child0(&self) -> u32 {
        if self.split() {
            self.c0
        } else {
            0
        }
    }
    #[inline]
    pub(crate) fn c1(&self) -> u32 {
        if self.split() {
            self.c0 + 1
        } else {
            0
        }
    }
    /// The stored co-ordination: 0 for a split element (whose word holds its hint).
    #[inline]
    pub(crate) fn count(&self) -> u32 {
        if self.split() {
            0
        } else {
            self.coordination
        }
    }
    #[inline]
    pub(crate) fn hint(&self) -> u32 {
        if self.split() {
            self.coordination
        } else {
            self.c0
        }
    }
}

/// A hypotenuse hint meaning that the element's hypotenuse lies on the master's hypotenuse:
/// nothing is across it (the master is never anyone's neighbour).
pub const HINT_FAR: u32 = MASTER;
/// A hypotenuse hint meaning that the element's hypotenuse lies on one of the master's legs,
/// the sample's base or left side (never an element: indices stay below `u32::MAX`).
pub const HINT_SIDE: u32 = u32::MAX;

/// How an element's size follows from its size order `r`, and the master's and the initial
/// elements' sizes: given by the dimension's derivation of the grid ([`crate::plane`],
/// [`crate::kuhn`]) when it makes the master, so that the tree evaluates either law without
/// knowing which. The size `d_r` of eq. (9)'s size order `r` is
/// `d0 · 2^(−⌊r/p⌋) · steps[r mod p]` with `p = steps.len()` the splits that halve an
/// element's side (2 for triangles, `d_r = d0 · 2^(−r/2)`; 3 for tetrahedra, `V/V0 = 2^−r`):
/// exact for `r` a multiple of `p`, one rounding else.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Metric {
    /// `d0`, the equal side of the initial elements.
    pub d0: f64,
    /// `h`, the master's equal side.
    pub master_height: f64,
    /// `2^(−q/p)` for `q` in `0..p` (the first is 1).
    pub steps: &'static [f64],
}

impl Metric {
    /// `d(r)`, in the units of [`Metric::d0`].
    #[inline]
    pub fn size(&self, r: i64) -> f64 {
        let p = self.steps.len() as i64;
        let whole = r.div_euclid(p) as i32;
        self.d0 * (2f64).powi(-whole) * self.steps[r.rem_euclid(p) as usize]
    }
}

/// What a new grid is made of: `i × j` squares, the positions (in the order of
/// [`Tree::leaves`] on the new grid) of the initial triangles that are voids, and the material
/// index of each initial triangle by position (empty: all material 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Scene<'a> {
    pub grid: (u32, u32),
    /// Layers `k` of a three-dimensional block of `i × j × k` cubes ([`crate::kuhn`]); 0 for
    /// the paper's plane grid.
    pub layers: u32,
    pub voids: &'a [u32],
    pub materials: &'a [u8],
}

impl Scene<'_> {
    /// The `i × j` grid with no voids and one material.
    pub fn grid(i: u32, j: u32) -> Scene<'static> {
        Scene {
            grid: (i, j),
            layers: 0,
            voids: &[],
            materials: &[],
        }
    }
}

/// Ask the processor to bring the cache line holding `x` into cache (a hint: no effect on
/// results, and nothing on targets without the instruction).
#[inline]
pub(crate) fn prefetch<T>(x: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: prefetching is a hint that never faults, and the pointer is valid.
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        _mm_prefetch::<_MM_HINT_T0>((x as *const T).cast::<i8>());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = x;
}

/// What the walks down the tree read of an element: `F[]`, the string's length and `C0[]`. The
/// tree itself, and [`Shared`], through which threads walk disjoint subtrees at once.
pub trait Arrays: Sync {
    fn flag(&self, t: u32) -> u8;
    fn depth(&self, t: u32) -> u32;
    fn child0(&self, t: u32) -> u32;
}

impl Arrays for Tree {
    #[inline]
    fn flag(&self, t: u32) -> u8 {
        Tree::flag(self, t)
    }
    #[inline]
    fn depth(&self, t: u32) -> u32 {
        Tree::depth(self, t)
    }
    #[inline]
    fn child0(&self, t: u32) -> u32 {
        Tree::child0(self, t)
    }
}

/// Bytes of a buffer above which [`advise_huge_pages`] asks for huge pages.
const HUGE_PAGES_BYTES: usize = 1 << 26;

/// Ask the kernel to back the capacity of `v` with huge pages (2 MB on x86-64) where it can
/// (Linux's transparent huge pages, `madvise` mode, the common default): a walk that reads
/// records at random over gigabytes then misses the address translation cache on few of
/// them instead of on nearly every one. Only for a large buffer not yet touched (its pages
/// are made huge as they are first written); a hint, with no effect on any result, and
/// nothing elsewhere.
pub(crate) fn advise_huge_pages<T>(v: &Vec<T>) {
    let bytes = v.capacity() * std::mem::size_of::<T>();
    #[cfg(target_os = "linux")]
    if bytes >= HUGE_PAGES_BYTES {
        // madvise wants a page-aligned start: the whole pages inside the buffer.
        let page = 4096usize;
        let start = v.as_ptr() as usize;
        let first = start.next_multiple_of(page);
        let end = (start + bytes) & !(page - 1);
        if end > first {
            // SAFETY: the range lies inside `v`'s allocation; MADV_HUGEPAGE changes how the
            // kernel backs those pages, never their contents or whether they are mapped.
            unsafe {
                libc::madvise(first as *mut libc::c_void, end - first, libc::MADV_HUGEPAGE);
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = bytes;
}

/// Splits between a prefetch of the element that a replay splits and its split
/// ([`Tree::replay`]): enough for the memory to answer, few enough that the
/// record is still in cache.
const REPLAY_AHEAD: usize = 16;

/// The records of a tree as atomic words (four per record, in the order of the record's
/// fields), so that threads walking disjoint subtrees can each store the co-ordination numbers
/// and hints of their own elements while reading the structure of any: every access is an
/// atomic load or store (relaxed: plain moves on common processors), so none is a data race.
/// The structure (`P`, `C0` of split elements, the lengths and flags) is only read.
pub struct Shared<'a> {
    words: &'a [AtomicU32],
}

impl<'a> Shared<'a> {
    /// The records of `tree` (borrowed exclusively while the view lives).
    pub fn new(tree: &'a mut Tree) -> Shared<'a> {
        let len = tree.nodes.len() * 4;
        // SAFETY: `Node` is `repr(C)`, 16 bytes (checked at compile time), alignment 4, made of
        // a u32, a u32, a u32 and four bytes: four 4-byte words. `AtomicU32` has the size,
        // alignment and bit validity of `u32`, and every bit pattern is a valid word. The
        // exclusive borrow of the records lasts as long as the view, so nothing else reads or
        // writes them meanwhile.
        let words =
            unsafe { std::slice::from_raw_parts(tree.nodes.as_mut_ptr().cast::<AtomicU32>(), len) };
        Shared { words }
    }

    #[inline]
    fn last_word(&self, t: u32) -> [u8; 4] {
        self.words[4 * t as usize + 3]
            .load(Ordering::Relaxed)
            .to_ne_bytes()
    }

    /// Store a leaf's co-ordination number and hint ([`Tree::hyp_hint`]).
    #[inline]
    pub fn set_leaf(&self, t: u32, coordination: u32, hint: u32) {
        self.words[4 * t as usize + 1].store(hint, Ordering::Relaxed);
        self.words[4 * t as usize + 2].store(coordination, Ordering::Relaxed);
    }

    /// Store a split element's hint.
    #[inline]
    pub fn set_split_hint(&self, t: u32, hint: u32) {
        self.words[4 * t as usize + 2].store(hint, Ordering::Relaxed);
    }
}

impl Arrays for Shared<'_> {
    #[inline]
    fn flag(&self, t: u32) -> u8 {
        (self.last_word(t)[2] >> 1) & 3
    }
    #[inline]
    fn depth(&self, t: u32) -> u32 {
        let w = self.last_word(t);
        u32::from(u16::from_ne_bytes([w[0], w[1]]))
    }
    #[inline]
    fn child0(&self, t: u32) -> u32 {
        if self.flag(t) == SPLIT {
            self.words[4 * t as usize + 1].load(Ordering::Relaxed)
        } else {
            0
        }
    }
}

/// A sample: the paper's arrays plus the stored co-ordination number of every in-sample leaf.
#[derive(Debug, Clone)]
pub struct Tree {
    nodes: Vec<Node>,
    grid: (u32, u32),
    /// Layers `k` of a block of cubes (0 in the plane).
    layers: u32,
    /// 2 for the paper's triangles, 3 for Kuhn tetrahedra ([`crate::kuhn`]).
    dimension: u8,
    /// The sizes of the elements, given by the grid's derivation.
    metric: Metric,
    /// Smallest `n` with `i + j <= 2^n` (in 3-D `i + j + k <= 2^n`); the grid takes `2n`
    /// passes (`3n` in 3-D).
    n: u32,
    /// Digits of the strings of the initial elements: `2n + 1` (`3n + 1` in 3-D).
    base: u32,
    /// Un-split elements outside the sample after the initial grid (BOUNDARY + DISCARDED).
    outside: u32,
    /// Elements of the initial grid: every later element was appended by a split.
    initial: u32,
    /// In-sample elements of the initial grid as derived, before any was made a void.
    initial_count: u64,
    n_in_sample: u64,
    /// Upper bounds on the co-ordination and string length of any in-sample leaf (running
    /// maxima: they never decrease), so a pass can size its table of probabilities.
    max_coordination: u32,
    max_digits: u16,
    /// Edges of the initial in-sample triangles on the sample's sides, by element (2(i + j)
    /// of them: one per unit segment of each side).
    side_edges: Vec<SideEdge>,
    /// Initial triangles that are voids: (position among the initial in-sample triangles,
    /// element), in increasing order.
    voids: Vec<(u32, u32)>,
}

impl Tree {
    /// Initial in-sample elements of this grid's derivation, voids included (`2 i j`
    /// triangles or `6 i j k` tetrahedra, [`crate::grid::initial_count`]): counted as the
    /// derivation flagged them.
    pub fn initial_count(&self) -> u64 {
        self.initial_count
    }

    /// Replay a split sequence on this new grid (`splits[k]` is the element whose split
    /// appended elements `initial + 2k` and `initial + 2k + 1`), with co-ordination numbers
    /// still 0. Each entry must name an in-sample leaf that exists when it is replayed, so no
    /// sequence can make a cycle, a duplicate or a child outside the sample; anything else is
    /// an [`Error::InvalidState`] naming the split. The grid is derived by its dimension
    /// ([`crate::grid::derive_grid`]): the replay is the same for both.
    pub fn replay(self, splits: &[u32]) -> Result<Tree> {
        let mut tree = self;
        if tree.nodes.len() != tree.initial as usize {
            return Err(Error::WrongState {
                why: "a split sequence is replayed on a new grid only".into(),
            });
        }
        let total = u64::from(tree.initial) + 2 * splits.len() as u64;
        if total > u64::from(u32::MAX) {
            return Err(Error::state(
                "split_sequence",
                format!("{} splits exceed 32-bit element indices", splits.len()),
            ));
        }
        try_grow(&mut tree.nodes, 2 * splits.len())?;
        advise_huge_pages(&tree.nodes);
        // What `append_children` and `mark_split` do for each split, in one place: the
        // capacity is reserved and the indices fit (above), so nothing is checked twice.
        let refuse =
            |k: usize, why: String| Err(Error::state("split_sequence", format!("split {k} {why}")));
        let mut max_digits = tree.max_digits;
        for (k, &t) in splits.iter().enumerate() {
            // The elements split are all over the records: ask for one a few splits ahead,
            // so that its cache miss overlaps this split's work instead of stalling it.
            if let Some(&ahead) = splits.get(k + REPLAY_AHEAD) {
                tree.prefetch(ahead);
            }
            let first = tree.nodes.len() as u32;
            let node = match tree.nodes.get_mut(t as usize) {
                Some(node) if node.f() == IN_SAMPLE => node,
                _ => {
                    return refuse(
                        k,
                        format!("names element {t}, which is not an in-sample leaf then"),
                    )
                }
            };
            if u32::from(node.digits) >= MAX_DIGITS {
                return refuse(
                    k,
                    format!("would make a string longer than {MAX_DIGITS} digits"),
                );
            }
            let (digits, material) = (node.digits + 1, node.material);
            // a leaf's hint becomes the split element's (the word the count used)
            node.coordination = node.c0;
            node.c0 = first;
            node.set_f(SPLIT);
            max_digits = max_digits.max(digits);
            for digit in 0..2u8 {
                tree.nodes.push(Node::child(t, digit, digits, material));
            }
        }
        tree.max_digits = max_digits;
        tree.n_in_sample += splits.len() as u64; // each split: one triangle out, two in
        Ok(tree)
    }

    /// Give a new grid its scene's materials (each initial element's, by position) and voids
    /// ([`Tree::make_voids`]), the same in both dimensions.
    pub fn furnish(&mut self, scene: &Scene<'_>) -> Result<()> {
        self.set_materials(scene.materials)?;
        self.make_voids(scene.voids)
    }

    /// Give initial triangle `p` (in the order of [`Tree::leaves`] on the new grid, voids not
    /// yet made) material `materials[p]`; their descendants inherit it. Empty: all 0.
    fn set_materials(&mut self, materials: &[u8]) -> Result<()> {
        if materials.is_empty() {
            return Ok(());
        }
        let leaves = self.leaves()?;
        if materials.len() != leaves.len() {
            return Err(Error::parameter(
                "m, a, sigma0",
                format!(
                    "a real number, or a sequence of one value per initial triangle ({}, in \
                     the order of leaves() on a new sample)",
                    leaves.len()
                ),
                format!("{} values", materials.len()),
            ));
        }
        for (&t, &k) in leaves.iter().zip(materials) {
            self.nodes[t as usize].material = k;
        }
        Ok(())
    }

    /// Material index of element `t` ([`crate::material::Materials::get`]).
    #[inline]
    pub fn material(&self, t: u32) -> u8 {
        self.nodes[t as usize].material
    }

    /// Make the initial in-sample triangles at `positions` (in the order of [`Tree::leaves`]
    /// on the new grid; strictly increasing, each below `2 i j`) voids, flagged DISCARDED: the
    /// discussion's third scene, "some of the initial triangles \[that\] explicitly represent
    /// voids". A void is not in the sample: it never breaks, no search counts it (so it adds
    /// to no one's co-ordination), and it has none. It still takes its elements (`z` counts
    /// it), so `N(k)` stays right. Only on a grid not yet split.
    pub fn make_voids(&mut self, positions: &[u32]) -> Result<()> {
        if positions.is_empty() {
            return Ok(());
        }
        if self.nodes.len() != self.initial as usize || !self.voids.is_empty() {
            return Err(Error::WrongState {
                why: "voids are made on a new grid only".into(),
            });
        }
        let leaves = self.leaves()?;
        let n = leaves.len() as u64;
        let increasing = positions.windows(2).all(|w| w[0] < w[1]);
        let last = u64::from(*positions.last().unwrap_or(&0));
        if !increasing || last >= n || positions.len() as u64 >= n {
            return Err(Error::parameter(
                "voids",
                format!(
                    "distinct positions in [0, {n}) (the initial triangles, in the order of \
                     leaves()), fewer than {n}"
                ),
                format!("{} positions up to {last}", positions.len()),
            ));
        }
        try_grow(&mut self.voids, positions.len())?;
        for &p in positions {
            let t = leaves[p as usize];
            self.nodes[t as usize].set_f(DISCARDED);
            self.n_in_sample -= 1;
            self.outside += 1;
            self.voids.push((p, t));
        }
        Ok(())
    }

    /// The initial triangles' elements by position (the order of [`Tree::leaves`] on the new
    /// grid, voids included): the positions that voids and materials are given by.
    pub fn initial_positions(&self) -> Result<Vec<u32>> {
        let mut out = Vec::new();
        try_grow(&mut out, 0)?;
        for t in 0..self.initial {
            let in_grid = matches!(self.flag(t), IN_SAMPLE | SPLIT)
                || self.voids.binary_search_by_key(&t, |v| v.1).is_ok();
            if self.size_order(t) == 0 && in_grid {
                push_grow(&mut out, t, 64)?;
            }
        }
        Ok(out)
    }

    /// The voids: (position among the initial triangles, element), in increasing order.
    pub fn voids(&self) -> &[(u32, u32)] {
        &self.voids
    }

    /// `splits[k]` of [`Tree::replay`] for `k` in `start..start + out.len()`.
    pub fn split_sequence_into(&self, start: usize, out: &mut [u32]) {
        let first = self.initial as usize + 2 * start;
        for (k, slot) in out.iter_mut().enumerate() {
            *slot = self.nodes[first + 2 * k].p;
        }
    }

    /// Size order of the element split by split `k` of the sequence, read from its first
    /// child (whose size order is one more, by construction), which the tree stores in split
    /// order: a walk of the sequence reads the records in turn, not the split elements at
    /// random.
    #[inline]
    pub fn split_size_order(&self, k: usize) -> i64 {
        let child = &self.nodes[self.initial as usize + 2 * k];
        i64::from(child.digits) - 1 - i64::from(self.base)
    }

    /// Number of splits since the initial grid.
    pub fn n_splits(&self) -> usize {
        (self.nodes.len() - self.initial as usize) / 2
    }

    /// Elements of the initial grid.
    pub fn initial_elements(&self) -> u32 {
        self.initial
    }

    /// Append the two children of `t` (digit 0, then 1), in the sample, co-ordination 0.
    pub(crate) fn append_children(&mut self, t: u32) -> Result<(u32, u32)> {
        let len = self.nodes.len() as u64;
        if len + 2 > u64::from(u32::MAX) {
            return Err(Error::CapacityExceeded {
                requested: len + 2,
                limit: u64::from(u32::MAX),
            });
        }
        let first = self.nodes.len() as u32;
        let digits = self.nodes[t as usize].digits + 1;
        let material = self.nodes[t as usize].material;
        for digit in 0..2u8 {
            push_grow(
                &mut self.nodes,
                Node::child(t, digit, digits, material),
                1024,
            )?;
        }
        // a leaf's hint becomes the split element's (the word the count used)
        let node = &mut self.nodes[t as usize];
        node.coordination = node.c0;
        node.c0 = first;
        self.max_digits = self.max_digits.max(digits);
        Ok((first, first + 1))
    }

    /// `t`, whose children were just appended, is no longer in the sample.
    pub(crate) fn mark_split(&mut self, t: u32) {
        let node = &mut self.nodes[t as usize];
        node.set_f(SPLIT);
        self.n_in_sample += 1; // one triangle out, two in
    }

    /// The hypotenuse hint of element `t`: an element on the far side of `t`'s hypotenuse, no
    /// deeper than `t`, from which the paper's affected-triangle routine, walking down the
    /// complement of `t`'s digits (its STEPS 6–11), reaches the element of `t`'s size across
    /// the hypotenuse, or the larger leaf that covers it; [`HINT_FAR`] or [`HINT_SIDE`] when
    /// the hypotenuse lies on the master's hypotenuse or on its legs (the routine finds no
    /// pair). It is exact when set and only goes stale, by pointing at an ancestor of the
    /// answer, when that larger leaf splits later: [`crate::split::Sample::split`] resolves it
    /// from there and keeps it; the tests check every resolution against the routine.
    /// Meaningful while the sample keeps its co-ordination numbers.
    #[inline]
    pub fn hyp_hint(&self, t: u32) -> u32 {
        self.nodes[t as usize].hint()
    }

    #[inline]
    pub(crate) fn set_hyp_hint(&mut self, t: u32, hint: u32) {
        let node = &mut self.nodes[t as usize];
        if node.split() {
            node.coordination = hint;
        } else {
            node.c0 = hint;
        }
    }

    /// Store the co-ordination number of in-sample leaf `t`.
    #[inline]
    pub(crate) fn set_coordination(&mut self, t: u32, c: u32) {
        self.nodes[t as usize].coordination = c;
        self.max_coordination = self.max_coordination.max(c);
    }

    /// No in-sample leaf has a co-ordination above `c` after numbers were stored other than by
    /// [`Tree::set_coordination`].
    pub(crate) fn raise_max_coordination(&mut self, c: u32) {
        self.max_coordination = self.max_coordination.max(c);
    }

    /// Reserve room for the arrays to hold a sample of `k` in-sample triangles without
    /// reallocating: `N(k) = 2(k + z) − 1` elements (paper, "Derivation of the initial grid").
    pub fn reserve_for(&mut self, k: u64) -> Result<()> {
        let need = self.elements_for(k)?;
        let extra = (need as usize).saturating_sub(self.nodes.len());
        // A failed allocation is an error, not an abort of the interpreter.
        try_grow(&mut self.nodes, extra)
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
                flag: Flag::name_of(self.flag(t)),
            });
        }
        Ok(())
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
        i64::from(self.nodes[t as usize].digits) - i64::from(self.base)
    }

    /// Equal side `d = d0 · 2^(−r/2)` of element `t` in the plane, in units where the grid has
    /// unit area; in 3-D `d = d0 · 2^(−r/3)` (`V/V0 = 2^−r`) in cube sides, `d0 = 1`: the
    /// [`Metric`] the grid's derivation gave.
    pub fn size(&self, t: u32) -> f64 {
        self.metric.size(self.size_order(t))
    }

    /// `h`: the master's equal side (its "height" in the paper; `2^n / sqrt(i j)` for a plane
    /// grid of unit area, the side `2^n` of the master's cube in 3-D), by the [`Metric`].
    pub fn master_height(&self) -> f64 {
        self.metric.master_height
    }

    /// `d0 = h / 2^n`: the equal side of the initial elements, by the [`Metric`].
    pub fn d0(&self) -> f64 {
        self.metric.d0
    }

    /// How sizes follow from size orders in this tree's dimension.
    pub fn metric(&self) -> Metric {
        self.metric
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
    /// Layers `k` of a block of cubes (0 for a plane grid).
    pub fn layers(&self) -> u32 {
        self.layers
    }
    /// 2 (triangles) or 3 (Kuhn tetrahedra).
    pub fn dimension(&self) -> u8 {
        self.dimension
    }
    /// Digits of the strings of the initial elements (size order 0).
    pub fn base_digits(&self) -> u32 {
        self.base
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
        i64::from(self.max_digits) - i64::from(self.base)
    }

    /// Ask the processor to bring element `t`'s record into cache (a hint; no effect on
    /// results, and nothing on targets without the instruction).
    #[inline]
    pub fn prefetch(&self, t: u32) {
        if let Some(node) = self.nodes.get(t as usize) {
            prefetch(node);
        }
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
        self.nodes[t as usize].child0()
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
        self.nodes[t as usize].count()
    }

    /// One value per element, in a new vector allocated fallibly.
    fn per_element<T>(&self, f: impl Fn(&Node) -> T) -> Result<Vec<T>> {
        let mut out = Vec::new();
        try_grow(&mut out, self.nodes.len())?;
        out.extend(self.nodes.iter().map(f));
        Ok(out)
    }

    /// `P[]` of every element (a new vector).
    pub fn parents(&self) -> Result<Vec<u32>> {
        self.per_element(|n| n.p)
    }
    /// `C0[]` of every element.
    pub fn children0(&self) -> Result<Vec<u32>> {
        self.per_element(Node::child0)
    }
    /// `C1[]` of every element.
    pub fn children1(&self) -> Result<Vec<u32>> {
        self.per_element(Node::c1)
    }
    /// `Z[]` of every element.
    pub fn last_digits(&self) -> Result<Vec<u8>> {
        self.per_element(Node::z)
    }
    /// `F[]` of every element.
    pub fn flags(&self) -> Result<Vec<u8>> {
        self.per_element(Node::f)
    }
    /// Co-ordination of every element (0 for those not in the sample).
    pub fn coordination(&self) -> Result<Vec<u32>> {
        self.per_element(Node::count)
    }
    /// Material index of every element.
    pub fn materials(&self) -> Result<Vec<u8>> {
        self.per_element(|n| n.material)
    }
    /// Size order r of every element (negative above the initial grid).
    pub fn size_orders(&self) -> Result<Vec<i32>> {
        let base = self.base as i32;
        self.per_element(|n| i32::from(n.digits) - base)
    }
    /// Indices of the in-sample leaves, in creation order.
    pub fn leaves(&self) -> Result<Vec<u32>> {
        let mut out = Vec::new();
        try_grow(&mut out, self.n_in_sample as usize)?;
        out.extend((0..self.nodes.len() as u32).filter(|&t| self.flag(t) == IN_SAMPLE));
        Ok(out)
    }
    /// The triangles of the initial grid (size order 0, in the sample or split since), in
    /// index order: the outline a picture of the sample overlays.
    pub fn initial_triangles(&self) -> Result<Vec<u32>> {
        let base = self.base as u16;
        let mut out = Vec::new();
        try_grow(&mut out, 0)?;
        for (t, node) in self.nodes[..self.initial as usize].iter().enumerate() {
            if node.digits == base && matches!(node.f(), SPLIT | IN_SAMPLE) {
                push_grow(&mut out, t as u32, 64)?;
            }
        }
        Ok(out)
    }
    /// Triangles in the sample per size order r (index r).
    pub fn counts_by_order(&self) -> Vec<u64> {
        let mut counts = vec![0u64; self.max_size_order().max(0) as usize + 1];
        for node in &self.nodes {
            if node.f() == IN_SAMPLE {
                counts[(i64::from(node.digits) - i64::from(self.base)) as usize] += 1;
            }
        }
        while counts.len() > 1 && counts.last() == Some(&0) {
            counts.pop();
        }
        counts
    }

    /// A tree holding only the master element: of a plane grid (`dimension` 2, `layers` 0,
    /// `2n` passes to go, [`crate::plane`]) or of a block of `grid × layers` cubes (3,
    /// [`crate::kuhn`], `3n`), its elements sized by `metric`.
    pub(crate) fn with_master(
        grid: (u32, u32),
        layers: u32,
        dimension: u8,
        n: u32,
        metric: Metric,
    ) -> Result<Tree> {
        let mut master = Node {
            digits: 1,
            ..Node::default()
        };
        master.set_f(IN_SAMPLE);
        let dim = u32::from(dimension);
        let mut tree = Tree {
            nodes: Vec::new(),
            grid,
            layers,
            dimension,
            metric,
            n,
            base: dim * n + 1,
            outside: 0,
            initial: 0,
            initial_count: 0,
            n_in_sample: 0,
            // every face touches a neighbour or a side: C >= 3 in the plane, 4 in space
            max_coordination: dim + 1,
            max_digits: 1,
            side_edges: Vec::new(),
            voids: Vec::new(),
        };
        push_grow(&mut tree.nodes, master, 1024)?;
        Ok(tree)
    }

    /// While deriving a grid: split `t` (no counts kept yet).
    pub(crate) fn derive_split(&mut self, t: u32) -> Result<(u32, u32)> {
        let children = self.append_children(t)?;
        self.nodes[t as usize].set_f(SPLIT);
        Ok(children)
    }

    /// While deriving a grid: give un-split element `t` its flag (IN_SAMPLE, BOUNDARY or
    /// DISCARDED) once, counting it in or outside the sample.
    pub(crate) fn derive_flag(&mut self, t: u32, flag: u8) {
        debug_assert!(flag != SPLIT);
        if flag == IN_SAMPLE {
            self.n_in_sample += 1;
        } else {
            self.outside += 1;
        }
        self.nodes[t as usize].set_f(flag);
    }

    /// While deriving a grid: an element outside the sample found to touch it after all
    /// (DISCARDED becomes BOUNDARY; the counts do not change).
    pub(crate) fn derive_touching(&mut self, t: u32) {
        debug_assert!(self.nodes[t as usize].f() == DISCARDED);
        self.nodes[t as usize].set_f(BOUNDARY);
    }

    /// While deriving a plane grid: an edge of an initial in-sample triangle on a side.
    pub(crate) fn derive_side_edge(&mut self, edge: SideEdge) -> Result<()> {
        push_grow(&mut self.side_edges, edge, 64)
    }

    /// The derivation of the grid is over: every later element is appended by a split.
    pub(crate) fn derive_done(&mut self) {
        self.initial = self.nodes.len() as u32;
        self.initial_count = self.n_in_sample;
        self.max_digits = self.nodes.last().map_or(1, |n| n.digits);
    }

    /// Edges of the initial in-sample triangles that lie on the sample's sides, in element
    /// order.
    pub fn side_edges(&self) -> &[SideEdge] {
        &self.side_edges
    }

    /// Bytes held by the arrays (capacity, not length), for memory reports.
    pub fn heap_bytes(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<Node>()
    }
}
