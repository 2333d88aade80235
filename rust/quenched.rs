//! Grain strengths drawn once ("quenched"): every in-sample triangle has a fixed threshold
//! `x* = −ln u`, `u` uniform in (0, 1], and breaks when the exponent of eq. (1) reaches it,
//! i.e. at the critical stress
//!
//! ```text
//! σ_c = σ0 · (x* (C − 2)^a / (d/d0)²)^(1/m),   ln σ_c = ln σ0 + (ln x* + a ln(C−2) + r ln 2)/m.
//! ```
//!
//! With several materials ([`crate::material`]) `m`, `a` and `σ0` are the triangle's own; the
//! threshold does not depend on them.
//!
//! A split never lowers anyone's co-ordination (only the affected triangle's rises, raising its
//! `σ_c`), so the compression is exactly a sequence of events in increasing `σ_c`: take the
//! weakest triangle, raise the stress to its `σ_c` if higher, split it; its children bring their
//! own thresholds and break at once if their `σ_c` is already below the stress.
//!
//! **Thresholds.** A triangle's threshold is a function of the seed and of the triangle itself
//! (its binary string), not of the order in which the sample reached it: each initial triangle
//! has a 64-bit key drawn from the seeded ChaCha8 generator (a stream of its own), each child's
//! key is a bijective mix of its parent's key and its digit, and `u` comes from the key. So the
//! same triangle has the same strength in an event-driven run and in a run by increments, which
//! is what lets the two be compared realisation by realisation.
//!
//! **Queue.** Triangles wait in buckets of width [`BUCKET_WIDTH`] in `ln σ_c`; only the lowest
//! buckets are held in an exact binary heap. A rise of co-ordination is not chased: the
//! triangle's entry keeps its old, lower position and is corrected when it is met (its `σ_c` is
//! recomputed from its key and current `C`, and it moves up). `σ_c` only rises, so every entry
//! sits at or below its true place, and the minimum of the heap, once verified, is the true
//! weakest triangle.
//!
//! **Memory.** Nearly every in-sample triangle waits in a bucket, so a bucket entry is the
//! element alone (4 bytes, not the 12 of element and key): a quenched run takes about 38 bytes
//! per triangle at 10^7 rather than 47, of which the tree's records are 32. The key is derived
//! again when the bucket moves into the heap, by a walk up to the nearest ancestor whose key is
//! known and back down with [`child_key`] (so it is the same key, bit for bit, and the run the
//! same run). Two things keep that cheap: a direct-mapped cache of the ancestors' keys met by
//! recent walks (about 1 byte per triangle; consecutive buckets share ancestors, so at 10^7 a
//! walk takes ~7 steps instead of ~25 to the initial triangle), and walks advanced 16 at a
//! time with their next records prefetched, so that their cache misses overlap. Heap entries
//! keep their key: there are few of them, and the children of a split know theirs.

use std::cmp::Ordering;
use std::collections::{BTreeMap, BinaryHeap};

use rand::RngCore;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::error::{push_grow, Result};
use crate::material::Materials;
use crate::outcome::{IncrementOutcome, PassOutcome};
use crate::split::Sample;
use crate::tree::{prefetch, Tree, IN_SAMPLE};
use crate::weibull::Weibull;

/// Width of a bucket in `ln σ_c` (about ln 1.01).
pub const BUCKET_WIDTH: f64 = 0.01;

/// SplitMix64's finaliser: a bijection of 64-bit words with good avalanche.
#[inline]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Key of a child from its parent's key and its digit.
#[inline]
pub fn child_key(parent: u64, digit: u8) -> u64 {
    mix(parent ^ (0x9e37_79b9_7f4a_7c15u64.wrapping_mul(u64::from(digit) + 1)))
}

/// The threshold `x* = −ln u` of a key, with `u = (⌊h / 2^11⌋ + 1) / 2^53` uniform in (0, 1],
/// `h` the key mixed once more (so that parent and child thresholds are unrelated).
#[inline]
pub fn threshold(key: u64) -> f64 {
    let u = ((mix(key ^ 0x6a09_e667_f3bc_c909) >> 11) + 1) as f64 * (1.0 / 9_007_199_254_740_992.0);
    -libm::log(u)
}

/// `ln σ_c` of a triangle of size order `r`, co-ordination `c` (≥ 3 for every in-sample
/// triangle; `max(3)` only guards the logarithm) and threshold `x` (−∞ when `x = 0`, a triangle
/// that breaks at any stress).
#[inline]
pub fn log_critical_stress(weibull: &Weibull, r: i64, c: u32, x: f64) -> f64 {
    let coordination_term = if weibull.a == 0.0 {
        0.0
    } else {
        weibull.a * weibull.log_contacts(c)
    };
    libm::log(weibull.sigma0)
        + (libm::log(x) + coordination_term + r as f64 * std::f64::consts::LN_2) / weibull.m
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Entry {
    log_sigma: f64,
    t: u32,
    key: u64,
}

impl Eq for Entry {}
impl Ord for Entry {
    /// Reversed, so that `BinaryHeap` is a min-heap; ties (vanishingly rare) go to the lower
    /// index, so the order is total and the same on every run.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .log_sigma
            .total_cmp(&self.log_sigma)
            .then_with(|| other.t.cmp(&self.t))
    }
}
impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// One slot of [`KeyCache`]: an element and its key, 12 bytes (the key as two words, so that
/// the slot is 4-aligned and not padded to 16).
#[derive(Debug, Clone, Copy)]
struct Slot {
    element: u32,
    key: [u32; 2],
}

const EMPTY: Slot = Slot {
    element: u32::MAX,
    key: [0; 2],
};

/// In-sample triangles per slot of the key cache: the cache is sized with the sample, at
/// 0.75–1.5 bytes per triangle.
const TRIANGLES_PER_SLOT: u64 = 16;

/// Keys of the ancestors met by recent walks, by element: direct-mapped (a slot keeps the
/// last element hashed to it). An element's key never changes, so a hit is always right and
/// eviction only costs a longer walk. Entries leave the buckets in increasing `σ_c`, and
/// those of neighbouring buckets share ancestors, so a walk from a bucket entry up to the
/// nearest cached ancestor is ~7 steps, not the ~25 to its initial triangle at 10^7
/// triangles (without the cache the loads take ~1.7× as long).
#[derive(Debug, Clone, Default)]
struct KeyCache {
    slots: Vec<Slot>,
    bits: u32,
}

impl KeyCache {
    /// Grow (emptied) to about one slot per [`TRIANGLES_PER_SLOT`] triangles of a sample of
    /// `n` triangles. A failed allocation keeps the smaller cache: it only costs time.
    fn fit(&mut self, n: u64) {
        let want = (n / TRIANGLES_PER_SLOT)
            .next_power_of_two()
            .trailing_zeros()
            .clamp(10, 26);
        if want <= self.bits {
            return;
        }
        let mut slots = Vec::new();
        if slots.try_reserve_exact(1 << want).is_ok() {
            slots.resize(1 << want, EMPTY);
            self.slots = slots;
            self.bits = want;
        }
    }

    fn clear(&mut self) {
        self.slots.fill(EMPTY);
    }

    /// Fibonacci hashing: consecutive elements (siblings) land far apart.
    #[inline]
    fn slot(&self, t: u32) -> usize {
        (t.wrapping_mul(0x9e37_79b1) >> (32 - self.bits)) as usize
    }

    #[inline]
    fn get(&self, t: u32) -> Option<u64> {
        let s = self.slots.get(self.slot(t))?;
        (s.element == t).then(|| u64::from(s.key[0]) | (u64::from(s.key[1]) << 32))
    }

    #[inline]
    fn put(&mut self, t: u32, key: u64) {
        let i = self.slot(t);
        if let Some(s) = self.slots.get_mut(i) {
            *s = Slot {
                element: t,
                key: [key as u32, (key >> 32) as u32],
            };
        }
    }

    #[inline]
    fn prefetch(&self, t: u32) {
        if let Some(s) = self.slots.get(self.slot(t)) {
            prefetch(s);
        }
    }

    fn bytes(&self) -> usize {
        self.slots.capacity() * std::mem::size_of::<Slot>()
    }
}

/// Walks from bucket entries up to an element of known key advance in turn, this many at a
/// time: each step's records were asked for (prefetched) one round earlier, so the cache
/// misses of different walks overlap instead of following one another.
const LANES: usize = 16;

/// Longest walk kept in a lane (digits in a `u64`); a longer one finishes by [`Quenched::key_of`].
const MAX_WALK: usize = 64;

/// One walk: from bucket entry `ts[entry]` up through `path` to `cur`.
#[derive(Clone, Copy)]
struct Lane {
    entry: usize,
    cur: u32,
    len: usize,
    /// Digit of `path[j]` in bit `j`.
    digits: u64,
    path: [u32; MAX_WALK],
}

/// The thresholds and the event queue of a quenched sample.
#[derive(Debug, Clone)]
pub struct Quenched {
    seed_key: u64,
    /// Elements of the initial grid: keys of those are drawn, the others derived.
    initial: u32,
    heap: BinaryHeap<Entry>,
    /// Buckets above the heap's, by index `⌊ln σ_c / BUCKET_WIDTH⌋`: elements only, their
    /// keys are derived again when the bucket is loaded.
    buckets: BTreeMap<i64, Vec<u32>>,
    cache: KeyCache,
    /// Highest bucket index moved into the heap so far.
    loaded: i64,
    /// The stress reached so far (the largest `σ_c` of a split; 0 before any).
    pub stress: f64,
    /// Elements and triangles of the tree the queue describes (a mismatch triggers a rebuild).
    synced: (usize, u64),
}

fn bucket_of(log_sigma: f64) -> i64 {
    if log_sigma.is_nan() || log_sigma == f64::NEG_INFINITY {
        i64::MIN
    } else {
        // `as` saturates: +∞ (a triangle that never breaks) goes to the last bucket
        (log_sigma / BUCKET_WIDTH).floor() as i64
    }
}

impl Quenched {
    /// Thresholds for `tree`'s triangles from `seed`, and a queue holding them all.
    pub fn new(tree: &Tree, materials: &Materials, seed: u64) -> Result<Quenched> {
        Quenched::restore(tree, materials, Quenched::seed_key_for(seed), 0.0)
    }

    /// The seed key of the strengths of `seed`: the first word of stream 1 of its generator
    /// (the strengths have a stream of their own; passes use stream 0).
    pub fn seed_key_for(seed: u64) -> u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(1);
        rng.next_u64()
    }

    /// `(t, ln σ_c)` of the weakest in-sample triangle, verified at its current
    /// co-ordination (None for an empty sample): the next event.
    pub fn weakest(&mut self, tree: &Tree, materials: &Materials) -> Result<Option<(u32, f64)>> {
        self.sync(tree, materials)?;
        Ok(self.peek(tree, materials)?.map(|e| (e.t, e.log_sigma)))
    }

    /// For the checks of a load: `f(s, t, lower)` for every element `t` split since the
    /// initial grid, `s` its place in the split sequence and `lower` a lower bound of the
    /// `ln σ_c` it had when it split (its σ_c at the least co-ordination, 3: a split never
    /// lowers a co-ordination, so it had at least that). A triangle splits only once the
    /// stress reaches its σ_c, so `lower` is at most the stress its increment stepped to.
    /// One step per element: the keys are carried down the tree, as `Quenched::rebuild`
    /// does.
    pub fn split_strengths(
        &self,
        tree: &Tree,
        materials: &Materials,
        mut f: impl FnMut(usize, u32, f64) -> Result<()>,
    ) -> Result<()> {
        let mut stack: Vec<(u32, u64)> = Vec::new();
        for root in 0..self.initial.min(tree.len() as u32) {
            let c0 = tree.child0(root);
            if c0 < self.initial {
                continue; // a leaf of the grid never split, or an ancestor of the grid
            }
            stack.push((root, self.root_key(root)));
            while let Some((t, key)) = stack.pop() {
                if tree.flag(t) == IN_SAMPLE {
                    continue;
                }
                let c0 = tree.child0(t);
                let s = ((c0 - self.initial) / 2) as usize;
                let lower = log_critical_stress(
                    materials.of(tree, t),
                    tree.size_order(t),
                    3,
                    threshold(key),
                );
                f(s, t, lower)?;
                push_grow(&mut stack, (c0 + 1, child_key(key, 1)), 64)?;
                push_grow(&mut stack, (c0, child_key(key, 0)), 64)?;
            }
        }
        Ok(())
    }

    /// Key of any element: drawn for the initial grid's elements, derived below them.
    pub fn key_of(&self, tree: &Tree, t: u32) -> u64 {
        let mut digits = Vec::new();
        let mut i = t;
        while i >= self.initial {
            digits.push(tree.digit(i));
            i = tree.parent(i);
        }
        let mut key = self.root_key(i);
        for &d in digits.iter().rev() {
            key = child_key(key, d);
        }
        key
    }

    /// `x*` of element `t`.
    pub fn threshold_of(&self, tree: &Tree, t: u32) -> f64 {
        threshold(self.key_of(tree, t))
    }

    /// `σ_c` of in-sample triangle `t` at its current co-ordination.
    pub fn critical_stress(&self, tree: &Tree, materials: &Materials, t: u32) -> f64 {
        libm::exp(self.log_sigma(tree, materials, t, self.key_of(tree, t)))
    }

    #[inline]
    fn log_sigma(&self, tree: &Tree, materials: &Materials, t: u32, key: u64) -> f64 {
        log_critical_stress(
            materials.of(tree, t),
            tree.size_order(t),
            tree.coordination_of(t),
            threshold(key),
        )
    }

    /// Queue every in-sample triangle afresh. Keys are derived down the tree from each
    /// initial triangle (a depth-first walk carrying the key), so the cost is one step per
    /// element rather than a walk to the root per triangle. The order of insertion does not
    /// matter: the heap orders by (σ_c, index), a total order.
    fn rebuild(&mut self, tree: &Tree, materials: &Materials) -> Result<()> {
        self.heap.clear();
        self.buckets.clear();
        // A rebuild follows a change of tree the queue did not see: trust no cached key.
        self.cache.clear();
        self.loaded = i64::MIN;
        let mut stack: Vec<(u32, u64)> = Vec::new();
        for root in 0..self.initial.min(tree.len() as u32) {
            let c0 = tree.child0(root);
            let grid_leaf = c0 == 0 || c0 >= self.initial;
            if !grid_leaf || !(tree.flag(root) == IN_SAMPLE || c0 != 0) {
                continue;
            }
            stack.push((root, self.root_key(root)));
            while let Some((t, key)) = stack.pop() {
                if tree.flag(t) == IN_SAMPLE {
                    self.insert(tree, materials, t, key)?;
                } else {
                    let c0 = tree.child0(t);
                    push_grow(&mut stack, (c0 + 1, child_key(key, 1)), 64)?;
                    push_grow(&mut stack, (c0, child_key(key, 0)), 64)?;
                }
            }
        }
        self.synced = (tree.len(), tree.n_in_sample());
        Ok(())
    }

    /// Key of initial triangle `i` (an element of the initial grid).
    fn root_key(&self, i: u32) -> u64 {
        mix(self.seed_key ^ mix(u64::from(i) + 1))
    }

    fn insert(&mut self, tree: &Tree, materials: &Materials, t: u32, key: u64) -> Result<()> {
        let log_sigma = self.log_sigma(tree, materials, t, key);
        let b = bucket_of(log_sigma);
        if b <= self.loaded {
            if self.heap.len() == self.heap.capacity() {
                let extra = (self.heap.len() / 8).max(64);
                self.heap.try_reserve_exact(extra).map_err(|_| {
                    crate::error::Error::OutOfMemory {
                        bytes: (extra * std::mem::size_of::<Entry>()) as u64,
                    }
                })?;
            }
            self.heap.push(Entry { log_sigma, t, key });
        } else {
            push_grow(self.buckets.entry(b).or_default(), t, 16)?;
        }
        Ok(())
    }

    /// Move a bucket's entries into the queue: each entry's key is derived again, by a walk up
    /// to the nearest ancestor whose key is known (an initial triangle, or one in the cache)
    /// and back down with [`child_key`]; the ancestors walked go into the cache. [`LANES`]
    /// walks advance in turn so that their cache misses overlap. The order in which entries
    /// are queued does not matter (the heap's order is total).
    fn load(&mut self, tree: &Tree, materials: &Materials, ts: &[u32]) -> Result<()> {
        self.cache.fit(tree.n_in_sample());
        let start = |entry: usize| {
            let t = ts[entry];
            tree.prefetch(t);
            Lane {
                entry,
                cur: t,
                len: 0,
                digits: 0,
                path: [0; MAX_WALK],
            }
        };
        let mut lanes: Vec<Lane> = (0..ts.len().min(LANES)).map(start).collect();
        let mut next = lanes.len();
        while !lanes.is_empty() {
            let mut l = 0;
            while l < lanes.len() {
                let lane = &mut lanes[l];
                let c = lane.cur;
                let known = if c < self.initial {
                    Some(self.root_key(c))
                } else if lane.len == MAX_WALK {
                    Some(self.key_of(tree, c))
                } else if lane.len > 0 {
                    // (the entry itself is a leaf: never an ancestor, never cached)
                    self.cache.get(c)
                } else {
                    None
                };
                let Some(mut key) = known else {
                    lane.path[lane.len] = c;
                    lane.digits |= u64::from(tree.digit(c)) << lane.len;
                    lane.len += 1;
                    lane.cur = tree.parent(c);
                    tree.prefetch(lane.cur);
                    self.cache.prefetch(lane.cur);
                    l += 1;
                    continue;
                };
                for j in (0..lane.len).rev() {
                    key = child_key(key, ((lane.digits >> j) & 1) as u8);
                    if j > 0 {
                        self.cache.put(lane.path[j], key);
                    }
                }
                let t = ts[lane.entry];
                if next < ts.len() {
                    *lane = start(next);
                    next += 1;
                    l += 1;
                } else {
                    lanes.swap_remove(l);
                }
                // Below the loaded level it goes to the heap; if its C rose it moves up.
                self.insert(tree, materials, t, key)?;
            }
        }
        Ok(())
    }

    /// The weakest triangle, verified against its current co-ordination, left in the heap.
    fn peek(&mut self, tree: &Tree, materials: &Materials) -> Result<Option<Entry>> {
        loop {
            // Bring in every bucket that could hold something below the heap's minimum.
            while let Some((&b, _)) = self.buckets.first_key_value() {
                let below = match self.heap.peek() {
                    None => true,
                    Some(e) => b <= bucket_of(e.log_sigma),
                };
                if !below {
                    break;
                }
                let bucket = self.buckets.remove(&b).unwrap_or_default();
                self.loaded = self.loaded.max(b);
                self.load(tree, materials, &bucket)?;
            }
            let Some(&top) = self.heap.peek() else {
                return Ok(None);
            };
            let now = self.log_sigma(tree, materials, top.t, top.key);
            if now == top.log_sigma {
                return Ok(Some(top));
            }
            // Its co-ordination rose since it was queued: re-queue at its true place.
            self.heap.pop();
            self.insert(tree, materials, top.t, top.key)?;
        }
    }

    fn sync(&mut self, tree: &Tree, materials: &Materials) -> Result<()> {
        if self.synced != (tree.len(), tree.n_in_sample()) {
            self.rebuild(tree, materials)?;
        }
        Ok(())
    }

    fn split(&mut self, sample: &mut Sample, materials: &Materials, e: Entry) -> Result<()> {
        let (a, b) = sample.split(e.t)?.children;
        // The affected triangle's σ_c rose; its entry is corrected when met (see the module).
        self.insert(sample.tree(), materials, a, child_key(e.key, 0))?;
        self.insert(sample.tree(), materials, b, child_key(e.key, 1))
    }

    /// Split, in increasing `σ_c`, every triangle whose `σ_c` is at most `sigma` (children
    /// that are already past it included), raising the running stress to each `σ_c`. Stops
    /// early, with `capped`, before a split that would bring the sample above `max_triangles`.
    pub fn advance(
        &mut self,
        sample: &mut Sample,
        materials: &Materials,
        sigma: f64,
        max_triangles: u64,
    ) -> Result<PassOutcome> {
        self.sync(sample.tree(), materials)?;
        let limit = libm::log(sigma);
        let mut out = PassOutcome {
            candidates: sample.tree().n_in_sample(),
            ..PassOutcome::default()
        };
        while let Some(e) = self.peek(sample.tree(), materials)? {
            if e.log_sigma > limit {
                break;
            }
            if sample.tree().n_in_sample() + 1 > max_triangles {
                out.capped = true;
                break;
            }
            self.heap.pop();
            self.stress = self.stress.max(libm::exp(e.log_sigma));
            out.count(sample.tree().size_order(e.t));
            self.split(sample, materials, e)?;
        }
        self.synced = (sample.tree().len(), sample.tree().n_in_sample());
        Ok(out)
    }

    /// A pass in the paper's manner with these thresholds: every triangle past its threshold
    /// at `sigma` (σ_c ≤ σ) is selected at the start, and all split at the end of the pass, in
    /// index order, whatever the splits do to their co-ordination meanwhile.
    pub fn batch_pass(
        &mut self,
        sample: &mut Sample,
        materials: &Materials,
        sigma: f64,
        max_triangles: u64,
    ) -> Result<PassOutcome> {
        self.sync(sample.tree(), materials)?;
        let limit = libm::log(sigma);
        let mut selected = Vec::new();
        while let Some(e) = self.peek(sample.tree(), materials)? {
            if e.log_sigma > limit {
                break;
            }
            self.heap.pop();
            push_grow(&mut selected, e, 1024)?;
        }
        let mut out = PassOutcome {
            candidates: sample.tree().n_in_sample(),
            ..PassOutcome::default()
        };
        if sample.tree().n_in_sample() + selected.len() as u64 > max_triangles {
            // Back where they were: the heap had room for them a moment ago.
            for e in selected {
                self.heap.push(e);
            }
            out.capped = true;
            return Ok(out);
        }
        selected.sort_unstable_by_key(|e| e.t);
        for &e in &selected {
            out.count(sample.tree().size_order(e.t));
            self.split(sample, materials, e)?;
        }
        if out.fractured > 0 {
            self.stress = self.stress.max(sigma);
        }
        self.synced = (sample.tree().len(), sample.tree().n_in_sample());
        Ok(out)
    }

    /// `σ_c` of the weakest triangle (infinite for an empty sample).
    pub fn next_critical_stress(&mut self, tree: &Tree, materials: &Materials) -> Result<f64> {
        self.sync(tree, materials)?;
        Ok(self
            .peek(tree, materials)?
            .map_or(f64::INFINITY, |e| libm::exp(e.log_sigma)))
    }

    /// Bytes held by the queue (capacity).
    pub fn heap_bytes(&self) -> usize {
        self.heap.capacity() * std::mem::size_of::<Entry>()
            + self.cache.bytes()
            + self
                .buckets
                .values()
                .map(|b| b.capacity() * 4 + 48)
                .sum::<usize>()
    }

    /// The seed key (saved with the sample; everything else is rebuilt from the tree).
    pub fn seed_key(&self) -> u64 {
        self.seed_key
    }

    /// Restore from a saved seed key and running stress: the queue is rebuilt from the tree.
    pub fn restore(
        tree: &Tree,
        materials: &Materials,
        seed_key: u64,
        stress: f64,
    ) -> Result<Quenched> {
        let mut q = Quenched {
            seed_key,
            initial: tree.initial_elements(),
            heap: BinaryHeap::new(),
            buckets: BTreeMap::new(),
            cache: KeyCache::default(),
            loaded: i64::MIN,
            stress,
            synced: (0, 0),
        };
        q.rebuild(tree, materials)?;
        Ok(q)
    }
}

/// One stress increment with quenched thresholds in the paper's manner: batch passes at
/// `sigma` until a pass finds no triangle past its threshold, at most `max_passes`.
pub fn batch_increment(
    q: &mut Quenched,
    sample: &mut Sample,
    materials: &Materials,
    sigma: f64,
    max_passes: u32,
    max_triangles: u64,
) -> Result<IncrementOutcome> {
    let mut out = IncrementOutcome::default();
    loop {
        let pass = q.batch_pass(sample, materials, sigma, max_triangles)?;
        if pass.capped {
            out.capped = true;
            return Ok(out);
        }
        if pass.fractured == 0 {
            return Ok(out);
        }
        out.absorb(&pass.splits, pass.fractured);
        if out.passes >= max_passes {
            out.hit_max_passes = true;
            return Ok(out);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every queued triangle once, and every key the heap holds equal to the key derived down
    /// the triangle's string ([`Quenched::key_of`]).
    fn check(q: &Quenched, tree: &Tree) {
        let mut queued: Vec<u32> = q.heap.iter().map(|e| e.t).collect();
        queued.extend(q.buckets.values().flatten());
        queued.sort_unstable();
        let leaves: Vec<u32> = (0..tree.len() as u32)
            .filter(|&t| tree.flag(t) == IN_SAMPLE)
            .collect();
        assert_eq!(queued, leaves);
        for e in q.heap.iter() {
            assert_eq!(e.key, q.key_of(tree, e.t), "element {}", e.t);
        }
    }

    #[test]
    fn keys_derived_at_loading_are_the_triangles_keys() {
        let materials = Materials::uniform(Weibull::new(5.0, 4.0, 1.0).unwrap());
        let mut sample = Sample::new(5, 5).unwrap();
        let mut q = Quenched::new(sample.tree(), &materials, 7).unwrap();
        let mut sigma = 1.0;
        while sample.tree().n_in_sample() < 40_000 {
            q.advance(&mut sample, &materials, sigma, u64::MAX).unwrap();
            // (the loads fill the key cache; the heap holds what they loaded)
            check(&q, sample.tree());
            sigma *= 1.05;
        }
        assert!(q.cache.slots.iter().any(|s| s.element != u32::MAX));

        // A chain of splits deeper than a lane holds (MAX_WALK): its deepest leaf loaded with
        // the cache empty, then the chain's leaves with the cache holding its ancestors.
        let mut t = sample.tree().len() as u32 - 1;
        for _ in 0..MAX_WALK + 20 {
            t = sample.split(t).unwrap().children.1;
        }
        q.sync(sample.tree(), &materials).unwrap();
        let tree = sample.tree();
        let deep: Vec<u32> = (tree.len() as u32 - 2 * (MAX_WALK as u32 + 20)..tree.len() as u32)
            .filter(|&t| tree.flag(t) == IN_SAMPLE)
            .collect();
        assert!(tree.depth(t) > tree.depth(0) + MAX_WALK as u32);
        q.cache.clear();
        for batch in [&[t][..], &deep, &deep] {
            q.heap.clear();
            q.buckets.clear();
            q.loaded = i64::MAX;
            q.load(tree, &materials, batch).unwrap();
            assert_eq!(q.heap.len(), batch.len());
            for e in q.heap.iter() {
                assert_eq!(e.key, q.key_of(tree, e.t), "element {}", e.t);
            }
        }
    }
}
