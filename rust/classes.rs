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
//!
//! The sampler keeps all of its bookkeeping itself and writes nothing into the tree.

use std::collections::BTreeMap;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Binomial, Distribution};

use crate::error::{push_grow, try_grow, Error, Result};
use crate::material::Materials;
use crate::outcome::PassOutcome;
use crate::split::Sample;
use crate::tree::{Tree, IN_SAMPLE};

/// A class: (material, size order r, co-ordination C), packed into one word as
/// `material · 2^48 + r · 2^32 + C` (r < 2^16: strings have at most 65,535 digits), so that
/// the map compares one integer and orders classes as the triple does. With one material
/// (index 0) the classes, their order and so the random choices are the (r, C) classes of the
/// paper's scene.
type Key = u64;

#[inline]
fn pack(k: u8, r: u32, c: u32) -> Key {
    (u64::from(k) << 48) | (u64::from(r) << 32) | u64::from(c)
}

#[inline]
fn unpack(key: Key) -> (u8, u32, u32) {
    ((key >> 48) as u8, ((key >> 32) & 0xffff) as u32, key as u32)
}

#[derive(Debug, Clone, Default, PartialEq)]
struct Class {
    live: u64,
    entries: Vec<u32>,
}

/// Members of every (material, size order, co-ordination) class of in-sample triangles.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ClassBuckets {
    /// Ordered map, so that classes are visited in the same order on every machine.
    classes: BTreeMap<Key, Class>,
    entries: u64,
    live: u64,
    /// (elements, triangles) of the tree the buckets describe; a tree split by other means
    /// (a user's `split`) triggers a rebuild.
    synced: (usize, u64),
    /// Two words per pass applied, in order: the triangles it selected, and the generator's
    /// word position once its binomial counts were drawn (saturated at `u64::MAX`). With
    /// the split sequence this replays the picks, and so these lists, without drawing the
    /// counts again ([`crate::replay`]). `None` when restored from a file that kept none.
    pub(crate) log: Option<Vec<u64>>,
}

impl ClassBuckets {
    /// Buckets of every in-sample triangle of `tree`, in index order.
    pub fn new(tree: &Tree) -> Result<ClassBuckets> {
        let mut b = ClassBuckets {
            log: Some(Vec::new()),
            ..ClassBuckets::default()
        };
        b.rebuild(tree)?;
        Ok(b)
    }

    fn rebuild(&mut self, tree: &Tree) -> Result<()> {
        self.classes.clear();
        self.entries = 0;
        self.live = 0;
        for t in 0..tree.len() as u32 {
            if tree.flag(t) == IN_SAMPLE {
                self.insert(tree, t)?;
            }
        }
        self.synced = (tree.len(), tree.n_in_sample());
        Ok(())
    }

    /// Rebuild from `tree` if it was split by other means since the lists were last used.
    pub fn sync(&mut self, tree: &Tree) -> Result<()> {
        if self.synced != (tree.len(), tree.n_in_sample()) {
            self.rebuild(tree)?;
        }
        Ok(())
    }

    fn key(tree: &Tree, t: u32) -> Key {
        pack(
            tree.material(t),
            tree.size_order(t) as u32,
            tree.coordination_of(t),
        )
    }

    fn insert(&mut self, tree: &Tree, t: u32) -> Result<()> {
        let class = self.classes.entry(Self::key(tree, t)).or_default();
        // Grown by an eighth, not by doubling: these lists hold one entry per triangle and
        // count against the memory budget.
        push_grow(&mut class.entries, t, 16)?;
        class.live += 1;
        self.entries += 1;
        self.live += 1;
        Ok(())
    }

    /// As [`ClassBuckets::moved_up`], for a rise of `rise` (a 3-D split may raise one
    /// tetrahedron by two, across both halved faces on a small periodic block).
    fn moved_up_by(&mut self, tree: &Tree, t: u32, rise: u32) -> Result<()> {
        let from = Self::key(tree, t) - Key::from(rise);
        self.classes.entry(from).and_modify(|old| old.live -= 1);
        self.live -= 1;
        self.insert(tree, t)
    }

    /// `t`'s co-ordination just rose by one: it leaves class (r, C − 1) (its entry there
    /// goes stale) and joins (r, C).
    fn moved_up(&mut self, tree: &Tree, t: u32) -> Result<()> {
        let key = Self::key(tree, t);
        // (C ≥ 1 after a rise, so key − 1 is the same material and size order at C − 1)
        if let Some(old) = self.classes.get_mut(&(key - 1)) {
            old.live -= 1;
        }
        self.live -= 1;
        self.insert(tree, t)
    }

    fn compact(&mut self, tree: &Tree) {
        for (&key, class) in self.classes.iter_mut() {
            let c = unpack(key).2;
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

    /// Number of classes kept (with or without live members): the length of the saved
    /// per-class arrays.
    pub fn n_lists(&self) -> usize {
        self.classes.len()
    }

    /// Entries kept in all lists, live and stale: the length of the saved entry array.
    pub fn n_entries(&self) -> u64 {
        self.entries
    }

    /// The per-class part of the saved state, in class order: (material · 2^32 + r, C, live,
    /// entries kept). With one material the first column is r, as before materials.
    pub fn export_classes(&self) -> Vec<[u64; 4]> {
        self.classes
            .iter()
            .map(|(&key, class)| {
                let (k, r, c) = unpack(key);
                [
                    (u64::from(k) << 32) | u64::from(r),
                    u64::from(c),
                    class.live,
                    class.entries.len() as u64,
                ]
            })
            .collect()
    }

    /// Entries `start..start + out.len()` of the lists concatenated in class order.
    pub fn export_entries(&self, start: u64, out: &mut [u32]) {
        let (mut skip, mut filled) = (start as usize, 0);
        for class in self.classes.values() {
            if filled == out.len() {
                break;
            }
            if skip >= class.entries.len() {
                skip -= class.entries.len();
                continue;
            }
            let take = (class.entries.len() - skip).min(out.len() - filled);
            out[filled..filled + take].copy_from_slice(&class.entries[skip..skip + take]);
            (skip, filled) = (0, filled + take);
        }
    }

    /// Rebuild from saved lists: `classes` as [`ClassBuckets::export_classes`] gives them
    /// (material · 2^32 + r, C, live, number of entries), `entries` concatenated. Checked in full against the
    /// tree: classes in strictly increasing order, every entry an element of the tree, each
    /// class's live count equal to its entries that are in-sample triangles of that class, no
    /// triangle live twice, and every in-sample triangle live once. Stale entries (triangles
    /// that split or moved class since) are kept: the order of the lists decides the random
    /// choices, and a resumed run must make the same ones.
    pub fn import(
        tree: &Tree,
        classes: &[[u64; 4]],
        entries: &[u32],
        log: Option<&[u64]>,
    ) -> Result<ClassBuckets> {
        let bad = |why: String| Error::state("class sampler lists", why);
        let total = classes
            .iter()
            .try_fold(0u64, |acc, c| acc.checked_add(c[3]))
            .ok_or_else(|| bad("entry counts overflow".into()))?;
        if total != entries.len() as u64 {
            return Err(bad(format!(
                "the classes hold {total} entries, the entry array {}",
                entries.len()
            )));
        }
        // The entries' checks on every core for a large tree; should they find anything
        // wrong, the serial checks below name the first fault, as they always have.
        let counted = if tree.len() >= crate::split::PARALLEL_FILL_ELEMENTS {
            live_counts_parallel(tree, classes, entries)?
        } else {
            None
        };
        let mut seen: Vec<u64> = Vec::new();
        if counted.is_none() {
            try_grow(&mut seen, tree.len().div_ceil(64))?;
            seen.resize(tree.len().div_ceil(64), 0);
        }
        let mut b = ClassBuckets::default();
        let mut previous: Option<Key> = None;
        let mut offset = 0usize;
        for (i, &[r, c, live, size]) in classes.iter().enumerate() {
            let Some(key) = saved_key(r, c) else {
                return Err(bad(format!("class ({r}, {c}) out of range")));
            };
            if previous.is_some_and(|p| p >= key) {
                return Err(bad(format!(
                    "class {:?} (material, r, C) out of order or repeated",
                    unpack(key)
                )));
            }
            previous = Some(key);
            let list = &entries[offset..offset + size as usize];
            offset += size as usize;
            let mut count = counted.as_ref().map_or(0, |n| n[i]);
            let list_to_check = if counted.is_some() { &[][..] } else { list };
            for (x, &t) in list_to_check.iter().enumerate() {
                // (the entries are all over the records: their cache misses overlap so)
                if let Some(&ahead) = list_to_check.get(x + 16) {
                    tree.prefetch(ahead);
                }
                if (t as usize) >= tree.len() {
                    return Err(bad(format!("entry {t} is not an element of the sample")));
                }
                if tree.flag(t) == IN_SAMPLE && Self::key(tree, t) == key {
                    let (word, bit) = (t as usize / 64, 1u64 << (t % 64));
                    if seen[word] & bit != 0 {
                        return Err(bad(format!("triangle {t} is live twice")));
                    }
                    seen[word] |= bit;
                    count += 1;
                }
            }
            if count != live {
                return Err(bad(format!(
                    "class {:?} (material, r, C) says {live} live members, its list holds {count}",
                    unpack(key)
                )));
            }
            let mut kept = Vec::new();
            try_grow(&mut kept, list.len())?;
            kept.extend_from_slice(list);
            b.entries += size;
            b.live += live;
            b.classes.insert(
                key,
                Class {
                    live,
                    entries: kept,
                },
            );
        }
        if b.live != tree.n_in_sample() {
            return Err(bad(format!(
                "{} live members for {} triangles in the sample",
                b.live,
                tree.n_in_sample()
            )));
        }
        b.synced = (tree.len(), tree.n_in_sample());
        if let Some(log) = log {
            if log.len() % 2 != 0 {
                return Err(Error::state("class_passes", "not two words per pass"));
            }
            let mut kept = Vec::new();
            try_grow(&mut kept, log.len())?;
            kept.extend_from_slice(log);
            b.log = Some(kept);
        }
        Ok(b)
    }

    /// The count per class (in class order) of a pass that selected `run`, in-sample
    /// triangles of the tree these lists describe: what [`classes_pass`] drew, for the
    /// replay of the pass ([`crate::replay`]). Each at most its class's live members.
    pub(crate) fn counts_of(&self, tree: &Tree, run: &[u32]) -> Result<Vec<u64>> {
        let mut by_key: BTreeMap<Key, u64> = BTreeMap::new();
        for &t in run {
            *by_key.entry(Self::key(tree, t)).or_default() += 1;
        }
        let mut counts = Vec::new();
        try_grow(&mut counts, self.classes.len())?;
        for (key, class) in &self.classes {
            let k = by_key.remove(key).unwrap_or(0);
            if k > class.live {
                return Err(Error::state(
                    "class_passes",
                    format!(
                        "a pass selects {k} of the {} in class {:?}",
                        class.live,
                        unpack(*key)
                    ),
                ));
            }
            counts.push(k);
        }
        if let Some(key) = by_key.keys().next() {
            return Err(Error::state(
                "class_passes",
                format!(
                    "a pass selects from class {:?}, which has no list",
                    unpack(*key)
                ),
            ));
        }
        Ok(counts)
    }

    /// The log of the passes: two words per pass applied (the triangles it selected, the
    /// generator's word position once its counts were drawn); empty when none is kept.
    pub fn pass_log(&self) -> &[u64] {
        self.log.as_deref().unwrap_or(&[])
    }
}

/// The classes of every tetrahedron a 3-D split raised (see [`classes_pass`]), out of line:
/// the plane never comes here.
#[inline(never)]
fn moved_up_all(
    buckets: &mut ClassBuckets,
    tree: &Tree,
    split: &crate::split::Split,
    selected: &[u32],
) -> Result<()> {
    for (x, rise) in split.raised() {
        if selected.binary_search(&x).is_err() {
            buckets.moved_up_by(tree, x, rise)?;
        }
    }
    Ok(())
}

/// One pass with the class sampler: a Binomial(n, q) count per class, then that many members
/// chosen uniformly; the chosen triangles split at the end of the pass, in index order, as in
/// the paper's pass. Same distribution of outcomes as [`crate::paper::paper_pass`].
pub fn classes_pass(
    sample: &mut Sample,
    buckets: &mut ClassBuckets,
    rng: &mut ChaCha8Rng,
    materials: &Materials,
    sigma: f64,
    max_triangles: u64,
) -> Result<PassOutcome> {
    let tree = sample.tree();
    buckets.sync(tree)?;
    let mut outcome = PassOutcome {
        candidates: tree.n_in_sample(),
        ..PassOutcome::default()
    };
    let mut counts = Vec::with_capacity(buckets.classes.len());
    let mut total = 0u64;
    for (&key, class) in buckets.classes.iter() {
        let (k, r, c) = unpack(key);
        if class.live == 0 {
            counts.push(0);
            continue;
        }
        let q = materials
            .get(k)
            .fracture_probability(i64::from(r), c, sigma);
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
    let drawn_at = u64::try_from(rng.get_word_pos()).unwrap_or(u64::MAX);
    let outcome = pick_and_split(sample, buckets, rng, &counts, outcome)?;
    if let Some(log) = buckets.log.as_mut() {
        push_grow(log, total, 64)?;
        push_grow(log, drawn_at, 64)?;
    }
    Ok(outcome)
}

/// The second half of a pass: `counts[i]` members of the `i`-th class (in class order)
/// chosen uniformly, then split in index order. Also the replay's pass, with counts read
/// from the split sequence and the generator where the pass had drawn them
/// ([`crate::replay`]). Each count must be at most its class's live members.
pub(crate) fn pick_and_split(
    sample: &mut Sample,
    buckets: &mut ClassBuckets,
    rng: &mut ChaCha8Rng,
    counts: &[u64],
    mut outcome: PassOutcome,
) -> Result<PassOutcome> {
    let tree = sample.tree();
    let total: u64 = counts.iter().sum();
    let mut selected = Vec::new();
    try_grow(&mut selected, total as usize)?;
    let mut stale = 0u64;
    for ((&key, class), &k) in buckets.classes.iter_mut().zip(counts) {
        let c = unpack(key).2;
        let mut chosen = 0;
        while chosen < k {
            let pos = rng.random_range(0..class.entries.len());
            let t = class.entries[pos];
            class.entries.swap_remove(pos);
            if tree.flag(t) != IN_SAMPLE || tree.coordination_of(t) != c {
                stale += 1; // left behind when t's co-ordination rose
                continue;
            }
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
        sample.tree().prefetch_for_splits(&selected, x);
        outcome.splits[sample.tree().size_order(t) as usize] += 1;
        let split = sample.split(t)?;
        let tree = sample.tree();
        buckets.insert(tree, split.children.0)?;
        buckets.insert(tree, split.children.1)?;
        if split.also.is_some() {
            // 3-D: up to two tetrahedra rose, one of them perhaps by two (out of line)
            moved_up_all(buckets, tree, &split, &selected)?;
        } else if let Some(x) = split.affected {
            // A triangle selected in this pass has left its list already and splits later
            // (an affected triangle is in the sample, so one found in `selected` is still to
            // come, never one already split).
            if selected.binary_search(&x).is_err() {
                buckets.moved_up(tree, x)?;
            }
        }
    }
    let tree = sample.tree();
    outcome.fractured = total;
    buckets.synced = (tree.len(), tree.n_in_sample());
    // Compact once stale entries reach a quarter of the live ones: each split leaves at most
    // one, so compaction costs O(1) per split, and the lists stay near 4 bytes per triangle.
    if buckets.entries > buckets.live + buckets.live / 4 + 4096 {
        buckets.compact(tree);
    }
    Ok(outcome)
}

/// The key of a saved class: `r` holds the material above bit 32 and the size order below
/// (under 2^16: a string has at most 65,535 digits), `c` the co-ordination; `None` out of
/// range.
fn saved_key(r: u64, c: u64) -> Option<Key> {
    match (
        u8::try_from(r >> 32),
        u16::try_from(r & 0xffff_ffff),
        u32::try_from(c),
    ) {
        (Ok(k), Ok(r), Ok(c)) => Some(pack(k, u32::from(r), c)),
        _ => None,
    }
}

/// Entries per task of [`live_counts_parallel`].
const IMPORT_CHUNK: usize = 1 << 15;

/// The live members of each saved class (entries that are in-sample triangles of its class),
/// counted on every core ([`crate::split::in_own_pool`]); `None` if anything is wrong that
/// [`ClassBuckets::import`] refuses (an entry outside the tree, a triangle live twice, a class
/// out of range, lists longer than the entries), for its serial checks to name. A class's
/// count does not depend on the order in which its entries are counted.
fn live_counts_parallel(
    tree: &Tree,
    classes: &[[u64; 4]],
    entries: &[u32],
) -> Result<Option<Vec<u64>>> {
    use rayon::prelude::*;
    use std::sync::atomic::{AtomicU64, Ordering};
    let mut tasks: Vec<(usize, Key, &[u32])> = Vec::new();
    let mut offset = 0usize;
    for (i, &[r, c, _, size]) in classes.iter().enumerate() {
        let Some(key) = saved_key(r, c) else {
            return Ok(None);
        };
        let end = usize::try_from(size)
            .ok()
            .and_then(|n| offset.checked_add(n))
            .filter(|&e| e <= entries.len());
        let Some(end) = end else {
            return Ok(None);
        };
        for chunk in entries[offset..end].chunks(IMPORT_CHUNK) {
            push_grow(&mut tasks, (i, key, chunk), 1024)?;
        }
        offset = end;
    }
    let mut seen: Vec<AtomicU64> = Vec::new();
    try_grow(&mut seen, tree.len().div_ceil(64))?;
    seen.resize_with(tree.len().div_ceil(64), || AtomicU64::new(0));
    let count = |&(i, key, list): &(usize, Key, &[u32])| -> Option<(usize, u64)> {
        let mut n = 0u64;
        for (x, &t) in list.iter().enumerate() {
            if let Some(&ahead) = list.get(x + 16) {
                tree.prefetch(ahead);
            }
            if (t as usize) >= tree.len() {
                return None;
            }
            if tree.flag(t) == IN_SAMPLE && ClassBuckets::key(tree, t) == key {
                let bit = 1u64 << (t % 64);
                if seen[t as usize / 64].fetch_or(bit, Ordering::Relaxed) & bit != 0 {
                    return None;
                }
                n += 1;
            }
        }
        Some((i, n))
    };
    let counted: Option<Vec<(usize, u64)>> =
        crate::split::in_own_pool(|| tasks.par_iter().map(count).collect())
            .unwrap_or_else(|| tasks.iter().map(count).collect());
    let Some(counted) = counted else {
        return Ok(None);
    };
    let mut per_class = Vec::new();
    try_grow(&mut per_class, classes.len())?;
    per_class.resize(classes.len(), 0u64);
    for (i, n) in counted {
        per_class[i] += n;
    }
    Ok(Some(per_class))
}
