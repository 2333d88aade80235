//! The class sampler: a pass with the same distribution as the paper's, at a cost proportional
//! to the fractures plus the number of classes instead of the number of triangles.
//!
//! eq. (1) depends on a triangle only through its size order `r` and co-ordination `C`. In the
//! paper's pass every triangle of a class with `n` members is selected independently with the
//! same probability `q`, so the number selected is Binomial(n, q) and, given that number, the
//! selected set is uniform among the class's subsets of that size. A pass therefore draws one
//! binomial count per class and picks that many members uniformly without replacement.
//!
//! Members are kept in one list per class. A triangle leaves its class when it splits (it is
//! removed when selected) or when a neighbour's split raises its co-ordination; the second kind
//! leaves a stale entry behind, recognised by the triangle's current `C` and discarded when a
//! pick lands on it (picks are uniform over the entries, so rejecting stale ones leaves them
//! uniform over the live members). Lists are compacted when stale entries pile up.

use std::collections::BTreeMap;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Binomial, Distribution};

use crate::error::Result;
use crate::fracture::{PassOutcome, Weibull};
use crate::tree::{Tree, IN_SAMPLE};

#[derive(Debug, Clone, Default, PartialEq)]
struct Class {
    live: u64,
    entries: Vec<u32>,
}

/// Members of every (size order, co-ordination) class of in-sample triangles.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ClassBuckets {
    /// Ordered map, so that classes are visited in the same order on every machine.
    classes: BTreeMap<(u32, u32), Class>,
    entries: u64,
    live: u64,
    /// (elements, triangles) of the tree the buckets describe; a tree split by other means
    /// (a user's `split`) triggers a rebuild.
    synced: (usize, u64),
}

impl ClassBuckets {
    /// Buckets of every in-sample triangle of `tree`, in index order.
    pub fn new(tree: &Tree) -> ClassBuckets {
        let mut b = ClassBuckets::default();
        b.rebuild(tree);
        b
    }

    fn rebuild(&mut self, tree: &Tree) {
        self.classes.clear();
        self.entries = 0;
        self.live = 0;
        for t in 0..tree.len() as u32 {
            if tree.flag(t) == IN_SAMPLE {
                self.insert(tree, t);
            }
        }
        self.synced = (tree.len(), tree.n_in_sample());
    }

    /// Rebuild from `tree` if it was split by other means since the lists were last used.
    pub fn sync(&mut self, tree: &Tree) {
        if self.synced != (tree.len(), tree.n_in_sample()) {
            self.rebuild(tree);
        }
    }

    fn key(tree: &Tree, t: u32) -> (u32, u32) {
        (tree.size_order(t) as u32, tree.coordination_of(t))
    }

    fn insert(&mut self, tree: &Tree, t: u32) {
        let class = self.classes.entry(Self::key(tree, t)).or_default();
        if class.entries.len() == class.entries.capacity() {
            // Grow by an eighth, not by doubling: these lists hold one entry per triangle and
            // count against the memory budget.
            let extra = (class.entries.len() / 8).max(16);
            class.entries.reserve_exact(extra);
        }
        class.entries.push(t);
        class.live += 1;
        self.entries += 1;
        self.live += 1;
    }

    /// `t`'s co-ordination just rose by one: it leaves class (r, C − 1) (its entry there
    /// goes stale) and joins (r, C).
    fn moved_up(&mut self, tree: &Tree, t: u32) {
        let (r, c) = Self::key(tree, t);
        if let Some(old) = self.classes.get_mut(&(r, c - 1)) {
            old.live -= 1;
        }
        self.live -= 1;
        self.insert(tree, t);
    }

    fn compact(&mut self, tree: &Tree) {
        for (&(_, c), class) in self.classes.iter_mut() {
            class
                .entries
                .retain(|&t| tree.flag(t) == IN_SAMPLE && tree.coordination_of(t) == c);
            class
                .entries
                .shrink_to(class.entries.len() + class.entries.len() / 4);
            debug_assert_eq!(class.entries.len() as u64, class.live);
        }
        self.classes.retain(|_, class| class.live > 0);
        self.entries = self.live;
    }

    /// Number of classes with members.
    pub fn n_classes(&self) -> usize {
        self.classes.values().filter(|c| c.live > 0).count()
    }

    /// Bytes held by the lists (capacity).
    pub fn heap_bytes(&self) -> usize {
        self.classes
            .values()
            .map(|c| c.entries.capacity() * 4 + 64)
            .sum()
    }

    /// The lists, flattened in class order, for saving: (r, C, live, entries).
    pub fn export(&self) -> Vec<(u32, u32, u64, Vec<u32>)> {
        self.classes
            .iter()
            .map(|(&(r, c), class)| (r, c, class.live, class.entries.clone()))
            .collect()
    }

    /// Rebuild from [`ClassBuckets::export`]: checked against the tree, and rebuilt from it in
    /// canonical order if they do not match (which only changes the random choices made).
    pub fn import(tree: &Tree, lists: Vec<(u32, u32, u64, Vec<u32>)>) -> Option<ClassBuckets> {
        let mut b = ClassBuckets::default();
        for (r, c, live, entries) in lists {
            let mut count = 0;
            for &t in &entries {
                if (t as usize) >= tree.len() {
                    return None;
                }
                if tree.flag(t) == IN_SAMPLE && Self::key(tree, t) == (r, c) {
                    count += 1;
                }
            }
            if count != live {
                return None;
            }
            b.entries += entries.len() as u64;
            b.live += live;
            b.classes.insert((r, c), Class { live, entries });
        }
        if b.live != tree.n_in_sample() {
            return None;
        }
        b.synced = (tree.len(), tree.n_in_sample());
        Some(b)
    }
}

/// One pass with the class sampler: a Binomial(n, q) count per class, then that many members
/// chosen uniformly; the chosen triangles split at the end of the pass, in index order, as in
/// the paper's pass. Same distribution of outcomes as [`crate::fracture::paper_pass`].
pub fn classes_pass(
    tree: &mut Tree,
    buckets: &mut ClassBuckets,
    rng: &mut ChaCha8Rng,
    weibull: &Weibull,
    sigma: f64,
    max_triangles: u64,
) -> Result<PassOutcome> {
    buckets.sync(tree);
    let mut outcome = PassOutcome {
        candidates: tree.n_in_sample(),
        ..PassOutcome::default()
    };
    let mut counts = Vec::with_capacity(buckets.classes.len());
    let mut total = 0u64;
    for (&(r, c), class) in buckets.classes.iter() {
        if class.live == 0 {
            counts.push(0);
            continue;
        }
        let q = weibull.fracture_probability(i64::from(r), c, sigma);
        let k = if q >= 1.0 {
            class.live
        } else if q <= 0.0 {
            0
        } else {
            // q is in (0, 1) and live ≥ 1, the binomial's domain.
            Binomial::new(class.live, q)
                .map(|b| b.sample(rng))
                .unwrap_or(0)
        };
        counts.push(k);
        total += k;
    }
    if tree.n_in_sample() + total > max_triangles {
        outcome.capped = true;
        return Ok(outcome);
    }
    let mut selected = Vec::with_capacity(total as usize);
    let mut stale = 0u64;
    for ((&(_, c), class), &k) in buckets.classes.iter_mut().zip(&counts) {
        let mut chosen = 0;
        while chosen < k {
            let pos = rng.random_range(0..class.entries.len());
            let t = class.entries[pos];
            class.entries.swap_remove(pos);
            if tree.flag(t) != IN_SAMPLE || tree.coordination_of(t) != c {
                stale += 1; // left behind when t's co-ordination rose
                continue;
            }
            tree.nodes[t as usize].mark = 1;
            selected.push(t);
            class.live -= 1;
            chosen += 1;
        }
    }
    buckets.entries -= stale + total;
    buckets.live -= total;
    selected.sort_unstable();
    outcome.splits = vec![0; tree.max_size_order().max(0) as usize + 1];
    for (x, &t) in selected.iter().enumerate() {
        tree.prefetch_for_splits(&selected, x);
        outcome.splits[tree.size_order(t) as usize] += 1;
        let (a, b, affected) = tree.split_reporting(t)?;
        tree.nodes[t as usize].mark = 0;
        buckets.insert(tree, a);
        buckets.insert(tree, b);
        if let Some(x) = affected {
            // A triangle selected in this pass has left its list already and splits later.
            if tree.nodes[x as usize].mark == 0 {
                buckets.moved_up(tree, x);
            }
        }
    }
    outcome.fractured = total;
    buckets.synced = (tree.len(), tree.n_in_sample());
    // Compact once stale entries reach a quarter of the live ones: each split leaves at most
    // one, so compaction costs O(1) per split, and the lists stay near 4 bytes per triangle.
    if buckets.entries > buckets.live + buckets.live / 4 + 4096 {
        buckets.compact(tree);
    }
    Ok(outcome)
}
